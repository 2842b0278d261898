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
How many simulated actuators one process keeps at 1 kHz in real time.

    python bench/bench_joints.py [--counts 10 25 50 75 100] [--seconds 20] [--realtime 50]
        [--designs thread process]

For each count N, runs the installed ``bringup --preset fig3_inertial
--actuators j0 ... j(N-1)``: one plant, one command and one observer for N
joints in one process (doc/multi.md), the command playing the preset's
square wave on every joint at ``--publish-rate`` (default 100 Hz, the
command node's default for open loop; the preset's 1 kHz is for closed
loop).  After a 3 s start it listens for ``--seconds``
and prints the joint_states messages per second (each names all N joints),
the plant's missed deadlines per 10,000 samples and watchdog trips (its
diagnostics), the longest gap between two voltage_commands, the rise
times the observer measured on the first and the last joint, and the
process's CPU share; beside a plain Python sleep loop at 1 kHz run in the
same session (the floor of missed deadlines this machine allows).  A count
holds when the rate is within 1 % of 1 kHz, the missed deadlines are no
worse than the sleep loop's (within 1 per 10,000), no watchdog tripped and
every joint's rise time was measured.  ``--realtime PRIORITY`` runs both the
process and the sleep loop at that SCHED_FIFO priority (doc/realtime.md).
Each count runs in both designs of the plant's loop (``--designs``): ``thread``,
the sampling thread in the node's process (loop_process: false), and
``process``, the loop in a process of its own (loop_process: true).
Goal (issue 10): N >= 50.  Then, per count and design, issue 34's goals:
every joint >= 95 % of its samples (each joint_states message names all
N), missed deadlines <= 2x the sleep loop's.

Needs the environment of tools/env.sh (source it first).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from hasel_ros.testing.domain import claim_isolated_domain

REPO = Path(__file__).resolve().parent.parent
BRINGUP = REPO / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / 'bringup'
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_plant import BARE_LOOP, cpu_seconds, realtime_prefix, run_baseline  # noqa: E402

START_TIME = 3.0
"""s given to the process to start before the measurement."""


class Listener:
    """Counts what one run publishes."""

    def __init__(self, node, joints):
        self.node = node
        self.states = 0
        self.commands = []              # monotonic time of each voltage_commands
        self.rises = {joints[0]: [], joints[-1]: []}
        self.timing, self.safety = {}, {}
        self.counting = False
        self._subscriptions = [
            node.create_subscription(JointState, 'joint_states', self._on_state, 1000),
            node.create_subscription(Float64MultiArray, 'voltage_commands', self._on_command,
                                     100),
            node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 100),
            *(node.create_subscription(Float64, f'{joint}/rise_time', rises.append, 10)
              for joint, rises in self.rises.items())]

    def _on_state(self, _message):
        if self.counting:
            self.states += 1

    def _on_command(self, _message):
        if self.counting:
            self.commands.append(time.monotonic())

    def _on_diagnostics(self, message):
        for status in message.status:
            values = {pair.key: pair.value for pair in status.values}
            if status.name.endswith('plant: timing'):
                self.timing = values
            elif status.name.endswith('plant: safety'):
                self.safety = values

    def close(self):
        """Destroy the subscriptions."""
        for subscription in self._subscriptions:
            self.node.destroy_subscription(subscription)


def run(node, count, seconds, publish_rate, prefix, design='thread'):
    """Run N joints for ``seconds`` (the process after ``prefix``); return the measured figures."""
    joints = [f'j{i}' for i in range(count)]
    listener = Listener(node, joints)
    process = subprocess.Popen([*prefix, str(BRINGUP), '--preset', 'fig3_inertial',
                                '--actuators', *joints, '--ros-args', '-p',
                                f'publish_rate:={publish_rate}', '-p',
                                f'loop_process:={str(design == "process").lower()}'],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + START_TIME
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        before = dict(listener.timing)
        listener.counting = True
        cpu, start = cpu_seconds(process.pid), time.monotonic()
        while time.monotonic() - start < seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
        wall = time.monotonic() - start
        share = (cpu_seconds(process.pid) - cpu) / wall
        listener.counting = False
        deadline = time.monotonic() + 1.5           # one more diagnostics period
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        process.send_signal(subprocess.signal.SIGINT)
        _, errors = process.communicate(timeout=30)
        listener.close()
    gaps = [b - a for a, b in zip(listener.commands, listener.commands[1:])]
    samples = int(listener.timing.get('samples', 0))
    missed = int(listener.timing.get('missed deadlines', 0))
    return {'rate': listener.states / wall, 'missed': 1e4 * missed / max(samples + missed, 1),
            'trips': int(listener.safety.get('watchdog trips', -1)),
            'gap': max(gaps, default=float('nan')), 'share': share,
            'rises': {joint: len(rises) for joint, rises in listener.rises.items()},
            'started': bool(before), 'errors': errors if process.returncode else ''}


def main():
    """Run each count and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--counts', type=int, nargs='+', default=[10, 25, 50, 75, 100])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--publish-rate', type=float, default=100.0, metavar='HZ',
                        help="the command node's rate (default: 100)")
    parser.add_argument('--designs', nargs='+', choices=('thread', 'process'),
                        default=['thread', 'process'],
                        help="the plant's loop in a thread of the node's process, or in a "
                        'process of its own (default: both)')
    parser.add_argument('--realtime', type=int, default=0, metavar='PRIORITY',
                        help='run the process and the sleep loop at SCHED_FIFO PRIORITY '
                        '(doc/realtime.md); default 0: normal scheduling')
    arguments = parser.parse_args()
    prefix = realtime_prefix(arguments.realtime)
    _domain, lock = claim_isolated_domain()      # held until the process ends
    floor = run_baseline(BARE_LOOP, arguments.seconds, 'sleep', prefix=prefix)
    floor_missed = 1e4 * floor['missed'] / (floor['samples'] + floor['missed'])
    rclpy.init()
    node = rclpy.create_node('bench_joints')
    scheduling = (f'SCHED_FIFO {arguments.realtime}' if arguments.realtime
                  else 'normal scheduling')
    print(f'{os.cpu_count()} cores, {scheduling}; sleep loop at 1 kHz, {arguments.seconds:g} s: '
          f'{floor_missed:.2f} missed deadlines per 10,000; commands at '
          f'{arguments.publish_rate:g} Hz')
    print(f'{"joints":>7s} {"design":>8s} {"states/s":>9s} {"missed/10k":>11s} {"trips":>6s} '
          f'{"command gap":>12s} {"rise times (first, last joint)":>31s} {"CPU":>6s}  holds')
    largest, goals = {design: 0 for design in arguments.designs}, []
    for count, design in ((c, d) for c in arguments.counts for d in arguments.designs):
        result = run(node, count, arguments.seconds, arguments.publish_rate, prefix, design)
        rises = ', '.join(str(n) for n in result['rises'].values())
        holds = (abs(result['rate'] - 1000.0) <= 10.0 and result['trips'] == 0
                 and result['missed'] <= floor_missed + 1.0
                 and all(result['rises'].values()))
        if holds:
            largest[design] = count
        print(f'{count:7d} {design:>8s} {result["rate"]:9.1f} {result["missed"]:11.2f} '
              f'{result["trips"]:6d} {result["gap"] * 1e3:10.1f}ms {rises:>31s} '
              f'{100 * result["share"]:5.1f}%  {"yes" if holds else "no"}')
        goals.append(f'{count} joints, {design}: every joint {result["rate"] / 10:.1f} % of '
                     f'its samples (goal >= 95), missed deadlines {result["missed"]:.0f} per '
                     f'10,000 against the sleep loop of {floor_missed:.0f}: '
                     f'{result["missed"] / max(floor_missed, 1.0):.1f}x (goal <= 2; a sleep '
                     'loop under 1 per 10,000 counts as 1)')
        if result['errors']:
            print(result['errors'][-2000:])
    print('largest count that holds: ' + ', '.join(f'{count} ({design})' for design, count
                                                    in largest.items()) + ' (goal >= 50)')
    print('\n'.join(goals))
    node.destroy_node()
    rclpy.try_shutdown()
    lock.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
