# Copyright 2026 The hasel_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
A duplicate plant under load: how often the second plant for a joint is refused.

    python bench/bench_claim.py [--tries 20] [--plant EXECUTABLE]

Each try starts the plant (the installed one, or ``--plant``: the plant
executable of another build) in a namespace of its own, waits for
its joint_states, makes every core busy (one CPU-bound loop per core, at
normal priority), starts a second plant on the same joint and namespace and
waits until it exits or publishes.  A try counts as refused when the second
exits with status 1 and the one-plant-per-actuator error before any
joint_states message of its own (told apart from the first plant's by the
stamp: the first plant's lie on its 1 ms grid).  Prints each try and how
many of them were refused.  Goal (issue 21): all of them.  Runs on a ROS
domain of its own.

Needs the environment of tools/env.sh (source it first) and a rebuilt install.
"""

import argparse
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from hasel_ros.testing.domain import claim_isolated_domain

REPO = Path(__file__).resolve().parent.parent
PLANT = REPO / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / 'plant'

TIMEOUT = 30.0
"""s a try waits for the second plant to exit or publish."""

PERIOD_NS = 1_000_000
"""The plants' sample period (the default 1 kHz), ns."""

BUSY = 'while True:\n    pass\n'
"""One CPU-bound loop."""

ERROR = 'one plant per actuator'
"""What the refused plant's error says, whichever check refused it."""


def busy_cores():
    """Start one CPU-bound loop per core; return the processes."""
    return [subprocess.Popen([sys.executable, '-c', BUSY]) for _ in range(os.cpu_count())]


def stop(process):
    """Stop ``process`` as Ctrl-C would (SIGINT; kill after 10 s); return its output."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.communicate(timeout=10)[0]
    except subprocess.TimeoutExpired:
        process.kill()
        return process.communicate()[0]


def start_plant(plant, namespace):
    """Start the ``plant`` executable in ``namespace``, its output piped."""
    return subprocess.Popen([plant, '--ros-args', '-r', f'__ns:={namespace}'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stamp_ns(raw):
    """Return header.stamp of a serialized JointState (little-endian CDR), ns."""
    seconds, nanoseconds = struct.unpack_from('<iI', raw, 4)
    return seconds * 1_000_000_000 + nanoseconds


def trial(node, plant, namespace):
    """Return (outcome, seconds from the second's start to its exit or first message)."""
    stamps = []
    subscription = node.create_subscription(
        JointState, f'{namespace}/joint_states',
        lambda raw: stamps.append(stamp_ns(raw)),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    first = start_plant(plant, namespace)
    second, busy = None, []
    try:
        deadline = time.monotonic() + TIMEOUT
        while len(stamps) < 10 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
        if len(stamps) < 10:
            return 'the first plant did not publish', 0.0
        origin = stamps[0]
        busy = busy_cores()
        start = time.monotonic()
        second = start_plant(plant, namespace)
        checked = 0
        while time.monotonic() - start < TIMEOUT:
            rclpy.spin_once(node, timeout_sec=0.01)
            if any((stamp - origin) % PERIOD_NS for stamp in stamps[checked:]):
                return 'published', time.monotonic() - start
            checked = len(stamps)
            if second.poll() is not None:
                elapsed = time.monotonic() - start
                output = second.communicate()[0]
                if second.returncode == 1 and ERROR in output:
                    return 'refused', elapsed
                return f'exited {second.returncode}: {output.strip()[-200:]}', elapsed
        return 'still running, silent', TIMEOUT
    finally:
        for process in busy:
            process.kill()
            process.wait()
        for process in (second, first):
            if process is not None:
                stop(process)
        node.destroy_subscription(subscription)


def main():
    """Run the tries and print how many were refused."""
    parser = argparse.ArgumentParser(description='Benchmark the refusal of a duplicate plant.')
    parser.add_argument('--tries', type=int, default=20)
    parser.add_argument('--plant', default=str(PLANT), help='the plant executable')
    args = parser.parse_args()
    _domain, lock = claim_isolated_domain()     # held until the process ends
    rclpy.init()
    node = rclpy.create_node('bench_claim')
    refused = 0
    for index in range(args.tries):
        outcome, seconds = trial(node, args.plant, f'/bench_claim/try{index}')
        refused += outcome == 'refused'
        print(f'try {index + 1:2d}: {outcome} after {seconds:.2f} s', flush=True)
    print(f'refused {refused} of {args.tries} duplicate plants with {os.cpu_count()} cores busy '
          '(goal: all)')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0 if refused == args.tries else 1


if __name__ == '__main__':
    sys.exit(main())
