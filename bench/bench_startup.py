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
Start-up of the installed plant: from process start to its first joint_states message.

    python bench/bench_startup.py [--runs 3]

Four cases, ``--runs`` times each, median and range: a bare rclpy node
that publishes a JointState at once (the baseline: Python, rclpy and DDS
discovery, nothing of hasel_ros), the plant with a warm compiled-code cache
(numba's, in the install tree's __pycache__, filled by one run first), and
the plant with a cold one (NUMBA_CACHE_DIR set to a new empty directory per
run, so the integrator compiles; with the ahead-of-time build of
tools/build_kernels.py, which tools/setup.sh makes, neither case loads numba
and the two agree), and the plant with its loop in a process of its own
(``loop_process: true``, warm cache: it spawns an interpreter that imports
the loop).  Goals (issue 10): <= 1.5 s warm, <= 5 s cold; (issue 34) the
loop process <= 1.5x the warm plant.  Runs on
a ROS domain of its own.

Needs the environment of tools/env.sh (source it first) and a built install.
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from hasel_ros.testing.domain import claim_isolated_domain

REPO = Path(__file__).resolve().parent.parent
PLANT = REPO / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / 'plant'

TIMEOUT = 60.0
"""s to wait for the first message."""

BARE = r"""
import rclpy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('bare_start')
publisher = node.create_publisher(JointState, 'joint_states', 10)
node.create_timer(1e-3, lambda: publisher.publish(JointState(name=['hasel'])))
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def first_message(node, command, environment):
    """Return the real seconds from starting ``command`` to its first joint_states message."""
    received = []
    subscription = node.create_subscription(
        JointState, 'joint_states', lambda m: received.append(time.monotonic()),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    start = time.monotonic()
    process = subprocess.Popen(command, env=environment, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        while not received and time.monotonic() - start < TIMEOUT:
            rclpy.spin_once(node, timeout_sec=0.005)
    finally:
        process.send_signal(subprocess.signal.SIGINT)
        process.wait(timeout=20)
        node.destroy_subscription(subscription)
    if not received:
        raise RuntimeError(f'no joint_states within {TIMEOUT:g} s from {command[0]}')
    return received[0] - start


def main():
    """Measure the three cases and print median and range."""
    parser = argparse.ArgumentParser(description='Benchmark the start-up of the plant.')
    parser.add_argument('--runs', type=int, default=3)
    args = parser.parse_args()
    _domain, lock = claim_isolated_domain()     # held until the process ends
    rclpy.init()
    node = rclpy.create_node('bench_startup')
    warm_environment = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    first_message(node, [str(PLANT)], warm_environment)     # fills the cache
    results = {'bare rclpy publisher (baseline)': [], 'plant, warm cache': [],
               'plant, cold cache': [], 'plant, loop process, warm cache': []}
    for _ in range(args.runs):
        results['bare rclpy publisher (baseline)'].append(
            first_message(node, [sys.executable, '-c', BARE], warm_environment))
        results['plant, warm cache'].append(first_message(node, [str(PLANT)],
                                                          warm_environment))
        with tempfile.TemporaryDirectory() as empty:
            results['plant, cold cache'].append(first_message(
                node, [str(PLANT)], dict(warm_environment, NUMBA_CACHE_DIR=empty)))
        results['plant, loop process, warm cache'].append(first_message(
            node, [str(PLANT), '--ros-args', '-p', 'loop_process:=true'], warm_environment))
    baseline = statistics.median(results['bare rclpy publisher (baseline)'])
    print(f'process start to the first joint_states message, {args.runs} runs each')
    print(f'  {"":34s} {"median (s)":>10s} {"range (s)":>13s} {"/ baseline":>10s}')
    for label, times in results.items():
        median = statistics.median(times)
        print(f'  {label:34s} {median:10.3f} {min(times):6.3f}-{max(times):6.3f} '
              f'{median / baseline:10.2f}')
    ratio = (statistics.median(results['plant, loop process, warm cache'])
             / statistics.median(results['plant, warm cache']))
    print(f'goals: warm <= 1.5 s, cold <= 5 s; the loop process {ratio:.2f}x the warm plant '
          '(goal <= 1.5)')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
