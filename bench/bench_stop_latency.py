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
How soon the plant's emergency stop reaches the output, in both designs of its loop.

    python bench/bench_stop_latency.py [--stops 20] [--designs thread process]

Runs the installed ``plant`` (fig3_inertial, real time, 1 kHz) with its loop
in a thread of the node's process (loop_process: false) and in a process
of its own (loop_process: true), commands 3000 V, and then, ``--stops``
times, latches ``/emergency_stop`` and releases it once the plant applies
0 V.  Prints, per design, the time from the latch's publication (ROS time
of this process) to the stamp of the first joint_states sample at 0 V: the
transport (DDS, the node's callback and, in the process design, the shared
memory) plus at most one sample (goal: one sample, 1 ms, plus the
transport), and to that sample's arrival here.

Needs the environment of tools/env.sh (source it first).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from hasel_ros.config.paramfile import preset_path
from hasel_ros.nodes.emergency_stop import QOS as EMERGENCY_STOP_QOS
from hasel_ros.testing.domain import claim_isolated_domain

PLANT = Path(__file__).resolve().parent.parent / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / (
    'plant')


def spin_until(node, condition, timeout=20.0):
    """Spin ``node`` until ``condition()``; RuntimeError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f'timed out: {condition.__doc__}')
        rclpy.spin_once(node, timeout_sec=0.001)


def measure(node, design, stops):
    """Return [(to the 0 V stamp, to its arrival) s] of ``stops`` stops of one plant."""
    process = subprocess.Popen(
        [str(PLANT), '--ros-args', '--params-file', str(preset_path('fig3_inertial')),
         '-p', f'loop_process:={str(design == "process").lower()}'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    received = []
    subscription = node.create_subscription(
        JointState, 'joint_states',
        lambda message: received.append((message, node.get_clock().now().nanoseconds)), 1000)
    command = node.create_publisher(Float64, 'voltage_command', 10)
    latch = node.create_publisher(Bool, '/emergency_stop', EMERGENCY_STOP_QOS)
    timer = node.create_timer(0.01, lambda: command.publish(Float64(data=3000.0)))

    def effort(volts):
        """Return whether the plant applies ``volts``."""
        return received and received[-1][0].effort[0] == volts
    latencies = []
    try:
        spin_until(node, lambda: effort(3000.0), 60.0)
        for _ in range(stops):
            received.clear()
            latched = node.get_clock().now().nanoseconds
            latch.publish(Bool(data=True))
            spin_until(node, lambda: effort(0.0))
            message, arrival = next((m, t) for m, t in received if m.effort[0] == 0.0)
            stamp = message.header.stamp.sec * 10 ** 9 + message.header.stamp.nanosec
            latencies.append(((stamp - latched) * 1e-9, (arrival - latched) * 1e-9))
            latch.publish(Bool(data=False))
            spin_until(node, lambda: effort(3000.0))
    finally:
        node.destroy_subscription(subscription)
        node.destroy_publisher(command)
        node.destroy_publisher(latch)
        node.destroy_timer(timer)
        process.send_signal(subprocess.signal.SIGINT)
        process.wait(timeout=30)
    return latencies


def main():
    """Measure each design and print its latencies."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--stops', type=int, default=20)
    parser.add_argument('--designs', nargs='+', choices=('thread', 'process'),
                        default=['thread', 'process'])
    arguments = parser.parse_args()
    _domain, lock = claim_isolated_domain()
    rclpy.init()
    node = rclpy.create_node('bench_stop_latency')
    print(f'{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; {arguments.stops} emergency '
          'stops of a 1 kHz plant at 3000 V (goal: one sample, 1 ms, plus the transport)')
    for design in arguments.designs:
        output, arrival = np.array(measure(node, design, arguments.stops)).T * 1e3
        print(f'{design:>8s}: latch -> first 0 V sample stamp median {np.median(output):.2f} ms, '
              f'worst {output.max():.2f} ms; -> its arrival here median '
              f'{np.median(arrival):.2f} ms, worst {arrival.max():.2f} ms', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    lock.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
