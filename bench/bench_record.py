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
Benchmark of the record executable: the messages it loses at 1 kHz.

    python bench/bench_record.py [--duration 600]

Runs the installed plant at 1 kHz on real time (namespace /bench, its own
ROS domain) and the installed ``record /bench/joint_states --duration S``,
and, in the same run, a baseline: a plain rclpy subscriber in this process
(reliable, depth 10000) that keeps each sample's stamp.  Judged by the
plant's sample stamps (header.stamp, one per ms): within the span of stamps
in the bag it prints the messages in the bag, the samples the span should
hold, the gaps, the baseline's count and gaps over the same span, the
messages the baseline heard that the bag lacks (lost by record) and the
reverse, and the plant's own missed deadlines (samples it never published,
from /diagnostics), then record's CPU share.  The goal (issue 11): no message
lost in 600 s.

Needs the environment of tools/env.sh (source it first).
"""

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

from hasel_ros.testing.domain import claim_isolated_domain
from hasel_ros.testing.stack import executable

TOPIC = '/bench/joint_states'
PERIOD_NS = 1_000_000
"""The plant's sample period at 1 kHz, ns."""


def spin_until(executor, condition, timeout):
    """Spin until ``condition()``; exit with a message after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            sys.exit(f'bench_record: timed out after {timeout} s: {condition.__doc__}')
        executor.spin_once(timeout_sec=0.01)


def gaps(stamps):
    """Return the number of 1 ms samples missing between sorted unique stamps (ns)."""
    return int(np.sum(np.round(np.diff(stamps) / PERIOD_NS) - 1)) if stamps.size else 0


def bag_stamps(bag):
    """Return the header stamps (ns) of the JointState messages of TOPIC in ``bag``."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    stamps = []
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == TOPIC]
        for connection, _, raw in reader.messages(connections=connections):
            stamp = typestore.deserialize_cdr(raw, connection.msgtype).header.stamp
            stamps.append(stamp.sec * 10 ** 9 + stamp.nanosec)
    return np.array(stamps, dtype=np.int64)


def missed_deadlines(diagnostics):
    """Return the plant's cumulative 'missed deadlines' from its latest timing status."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name.endswith('plant: timing'):
                values = {value.key: value.value for value in status.values}
                if 'missed deadlines' in values:
                    return int(values['missed deadlines'])
    return None


def main():
    """Run the benchmark; print the numbers."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0, metavar='S',
                        help='seconds of recording (default: 600)')
    options = parser.parse_args()
    domain, lock = claim_isolated_domain()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bench_record', context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    baseline = []
    diagnostics = []
    node.create_subscription(
        JointState, TOPIC,
        lambda m: baseline.append(m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec),
        QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    work = tempfile.TemporaryDirectory(prefix='bench_record_')
    bag = os.path.join(work.name, 'bag')
    plant = subprocess.Popen([str(executable('plant')), '--ros-args', '-r', '__ns:=/bench'],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        spin_until(executor, lambda: baseline, 30.0)
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        own = resource.getrusage(resource.RUSAGE_SELF)
        started = time.monotonic()
        record = subprocess.Popen([str(executable('record')), TOPIC, '--output', bag,
                                   '--duration', str(options.duration)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

        def record_ended():
            """Return whether record exited (after --duration)."""
            return record.poll() is not None
        spin_until(executor, record_ended, options.duration + 60.0)
        wall = time.monotonic() - started
        own_cpu = _cpu(resource.getrusage(resource.RUSAGE_SELF)) - _cpu(own)
        record_cpu = _cpu(resource.getrusage(resource.RUSAGE_CHILDREN)) - _cpu(children)
        if record.returncode != 0:
            sys.exit(f'bench_record: record exited with {record.returncode}: '
                     f'{record.stderr.read()}')
    finally:
        plant.send_signal(signal.SIGINT)
        plant.wait(timeout=30)
    in_bag = np.unique(bag_stamps(bag))
    heard = np.unique(np.array(baseline, dtype=np.int64))
    heard = heard[(heard >= in_bag[0]) & (heard <= in_bag[-1])]
    span = int((in_bag[-1] - in_bag[0]) // PERIOD_NS) + 1
    lost_by_record = np.setdiff1d(heard, in_bag).size
    lost_by_baseline = np.setdiff1d(in_bag, heard).size
    print(f'record of {TOPIC} at 1 kHz for {options.duration:g} s (wall {wall:.1f} s), '
          f'domain {domain}')
    print(f'{"":34s}{"messages":>10s}{"gaps":>8s}{"of span":>10s}')
    print(f'{"record (bag)":34s}{in_bag.size:10d}{gaps(in_bag):8d}{in_bag.size / span:10.5f}')
    print(f'{"baseline rclpy subscriber":34s}{heard.size:10d}{gaps(heard):8d}'
          f'{heard.size / span:10.5f}')
    print(f'samples in the stamp span of the bag: {span}; plant missed deadlines (not published, '
          f'whole run): {missed_deadlines(diagnostics)}')
    print(f'lost by record (baseline heard, bag lacks): {lost_by_record}; '
          f'lost by baseline: {lost_by_baseline}; bag / baseline = '
          f'{in_bag.size / max(heard.size, 1):.5f}')
    print(f'CPU share: record {record_cpu / wall * 100:.1f} %, '
          f'baseline process {own_cpu / wall * 100:.1f} %')
    executor.remove_node(node)
    node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    work.cleanup()
    lock.close()
    return 0 if lost_by_record == 0 else 1


def _cpu(usage):
    return usage.ru_utime + usage.ru_stime


if __name__ == '__main__':
    sys.exit(main())
