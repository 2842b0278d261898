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
Benchmark of the installed plant on simulated time, driven by a node on its /clock.

    python bench/bench_plant_simtime.py [--seconds 8] [--scales 0 50 200]

For each time scale, runs the plant (1 kHz, simulated time) with a driver
process: a node on use_sim_time that, like the command node, publishes
voltage_command from a 1 kHz timer on the ROS clock, its value coding the
clock time it was computed at (1 V per ms, modulo 10 s).  Records
joint_states (raw, the stamp and effort read from the CDR bytes) and /clock,
and prints the achieved scale (simulated s per real s), the commands applied
at the sample of their time or late, and the plant's watchdog trips, on a
ROS domain of its own.  The baseline, in the same run, is the plant at
time_scale 0 with no command node (it then waits for none).  Goal (issue 10): >= 200x real time at
time_scale 0, no watchdog trip, every command at its sample.

Needs the environment of tools/env.sh (source it first) and a rebuilt install.
"""

import argparse
from pathlib import Path
import struct
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hasel_ros.testing.domain import claim_isolated_domain

REPO = Path(__file__).resolve().parent.parent
PLANT = REPO / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / 'plant'

CODE_PERIOD_MS = 10_000
"""The driver's voltage is the clock time in ms modulo this: 1 V per ms."""

DRIVER = r"""
import rclpy
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node('bench_driver', parameter_overrides=[
    Parameter('use_sim_time', value=True)])
publisher = node.create_publisher(Float64, 'voltage_command', 10)
def tick():
    now_ms = node.get_clock().now().nanoseconds // 1_000_000
    publisher.publish(Float64(data=float(now_ms % %(period)d)))
node.create_timer(1e-3, tick)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
""".replace('%(period)d', str(CODE_PERIOD_MS))


def judge(raw_states):
    """
    Return (samples, on time, late) of the commands, from the raw joint_states (CDR).

    A command is judged where the recorder has the sample before it too: on
    time if the first sample with its value is the one of its clock time.
    """
    on_time = late = 0
    previous = (None, None)
    for data in raw_states:
        sec, nanosec = struct.unpack_from('<iI', data, 4)
        effort = struct.unpack_from('<d', data, len(data) - 8)[0]
        index_ms = (sec * 1_000_000_000 + nanosec) // 1_000_000
        if previous[0] == index_ms - 1 and effort not in (previous[1], 0.0):
            if int(effort) == index_ms % CODE_PERIOD_MS:
                on_time += 1
            else:
                late += 1
        previous = (index_ms, effort)
    return len(raw_states), on_time, late


def run(node, seconds, scale, driven):
    """Run plant (and driver) for ``seconds``; return the numbers of one row."""
    clock, states, trips = [], [], {}
    subscriptions = [
        node.create_subscription(Clock, '/clock', lambda m: clock.append(
            (time.monotonic(), m.clock.sec + 1e-9 * m.clock.nanosec)), 100),
        node.create_subscription(JointState, 'joint_states', states.append,
                                 QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE),
                                 raw=True),
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: trips.update(
            {pair.key: pair.value for status in m.status if status.name.endswith(': safety')
             for pair in status.values if pair.key == 'watchdog trips'}), 10)]
    plant = subprocess.Popen([str(PLANT), '--ros-args', '-p', 'simulated_time:=true',
                              '-p', f'time_scale:={scale:g}'],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    driver = (subprocess.Popen([sys.executable, '-c', DRIVER], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL) if driven else None)
    try:
        deadline = time.monotonic() + seconds + 3.0
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        for process in (driver, plant):
            if process is not None:
                process.send_signal(subprocess.signal.SIGINT)
                process.wait(timeout=20)
        for subscription in subscriptions:
            node.destroy_subscription(subscription)
    if len(clock) < 2:
        raise RuntimeError(f'the plant published {len(clock)} /clock message(s)')
    measured = [entry for entry in clock if entry[0] >= clock[0][0] + 1.0] or clock
    (wall0, sim0), (wall1, sim1) = measured[0], measured[-1]
    samples, on_time, late = judge(states)
    return {'scale': (sim1 - sim0) / (wall1 - wall0), 'simulated': clock[-1][1],
            'received': samples, 'on time': on_time, 'late': late,
            'trips': trips.get('watchdog trips', '?')}


def main():
    """Run the plant at each time scale and print the table."""
    parser = argparse.ArgumentParser(description='Benchmark the plant on simulated time.')
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--scales', type=float, nargs='+', default=[0.0, 50.0, 200.0])
    args = parser.parse_args()
    _domain, lock = claim_isolated_domain()     # held until the process ends
    rclpy.init()
    node = rclpy.create_node('bench_plant_simtime')
    rows = [('plant alone (baseline)', 0.0, run(node, args.seconds, 0.0, driven=False))]
    rows += [('plant + driver', scale, run(node, args.seconds, scale, driven=True))
             for scale in args.scales]
    baseline = rows[0][2]['scale']
    print(f'plant at 1 kHz on simulated time, {args.seconds:g} s each; commands coded by '
          'their clock time')
    print(f'  {"":24s} {"time_scale":>10s} {"achieved":>9s} {"/ baseline":>10s} '
          f'{"samples":>8s} {"cmd on time":>11s} {"late":>6s} {"watchdog":>8s}')
    for label, scale, row in rows:
        print(f'  {label:24s} {scale:10g} {row["scale"]:8.1f}x {row["scale"] / baseline:10.2f} '
              f'{row["received"]:8d} {row["on time"]:11d} {row["late"]:6d} {row["trips"]:>8s}')
    print('goals: >= 200x at time_scale 0 with the driver, 0 late, 0 watchdog trips')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
