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
record: write topics to a rosbag2 bag (MCAP storage, metadata version 9).

    record [TOPIC ...] --output DIR [--duration S] [--ros-args ...]

Without TOPICs it records every hasel_ros topic it discovers, in any
namespace (HASEL_TOPICS with their types, and GLOBAL_TOPICS), and keeps
looking for new ones every DISCOVERY_PERIOD.  A topic is subscribed once
it has a publisher; the publishers' QoS go to the metadata as
``offered_qos_profiles``, as rosbag2 writes them, and the subscription is
reliable (transient local) only if every publisher offers it.  Messages are
taken serialized (``raw=True``) and written as they are, each stamped with
its receive time on the system clock (ns since the epoch), as ``ros2 bag
record`` does; ``analyze`` times samples by the header stamps of
joint_states, not by these.

Ctrl-C and SIGTERM close the bag (runner.run's idiom), and so does the end of
``--duration`` (s of wall time from the start), all with exit status 0.  A
bad topic name or an ``--output`` that exists or cannot be created exits
with status 2.  A bag cut by SIGKILL has no MCAP summary, footer or
metadata.yaml; ``analyze`` reports it as cut (doc/recording.md).
"""

import argparse
import importlib
import os
from pathlib import Path
import sys
import time

from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Writer, WriterError
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores

from hasel_ros.nodes import runner

HASEL_TOPICS = {
    'joint_states': 'sensor_msgs/msg/JointState',
    'electrical_states': 'sensor_msgs/msg/JointState',
    'voltage_command': 'std_msgs/msg/Float64',
    'voltage_commands': 'std_msgs/msg/Float64MultiArray',
    'strain': 'std_msgs/msg/Float64',
    'strains': 'std_msgs/msg/Float64MultiArray',
    'rise_time': 'std_msgs/msg/Float64',
    'fall_time': 'std_msgs/msg/Float64',
    'regime': 'std_msgs/msg/String',
}
"""Relative hasel_ros topics (last name component) and their types, recorded in any namespace
(a joint's own ``<joint>/rise_time`` too; doc/multi.md)."""

GLOBAL_TOPICS = {
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/emergency_stop': 'std_msgs/msg/Bool',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
"""Absolute hasel_ros topics and their types."""

DISCOVERY_PERIOD = 0.1
"""s between two looks at the ROS graph for new topics and publishers."""

RECORD_DEPTH = 10000
"""Subscription queue depth, messages (10 s of joint_states at 1 kHz)."""

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
"""rosbags' Jazzy types: gives each connection its message definition and type hash."""

NODE_NAME = 'record'


class RecorderNode(Node):
    """Subscribes serialized to the chosen (or discovered hasel_ros) topics and writes them."""

    def __init__(self, writer, topics=None, **kwargs):
        """Record ``topics`` (absolute names; None: the hasel_ros topics) to ``writer``."""
        super().__init__(NODE_NAME, **kwargs)
        self.started = time.monotonic()
        self._writer = writer
        self._topics = topics
        self._recording = {}
        self._refused = set()
        self._discover()
        self.create_timer(DISCOVERY_PERIOD, self._discover)

    @property
    def recorded(self):
        """Return the topics subscribed so far, sorted."""
        return sorted(self._recording)

    def _wanted(self, name, types):
        """Return the one type to record ``name`` with, or None."""
        if self._topics is not None:
            return types[0] if name in self._topics and len(types) == 1 else None
        expected = GLOBAL_TOPICS.get(name) or HASEL_TOPICS.get(name.rsplit('/', 1)[-1])
        return expected if expected in types else None

    def _discover(self):
        for name, types in self.get_topic_names_and_types():
            if name in self._recording or name in self._refused:
                continue
            msgtype = self._wanted(name, types)
            if msgtype is None:
                continue
            publishers = [info for info in self.get_publishers_info_by_topic(name)
                          if info.topic_type == msgtype]
            if publishers:
                self._subscribe(name, msgtype, [info.qos_profile for info in publishers])

    def _subscribe(self, name, msgtype, offered):
        if msgtype not in TYPESTORE.types:
            self._refused.add(name)
            self.get_logger().error(f'not recording {name}: its type {msgtype} is not a '
                                    'ROS 2 Jazzy type that rosbags knows')
            return
        connection = self._writer.add_connection(
            name, msgtype, typestore=TYPESTORE,
            offered_qos_profiles=[bag_qos(profile) for profile in offered])
        reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
        latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
        qos = QoSProfile(
            depth=RECORD_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                        else DurabilityPolicy.VOLATILE))
        writer = self._writer

        def write(serialized, connection=connection):
            writer.write(connection, time.time_ns(), serialized)
        self._recording[name] = self.create_subscription(message_class(msgtype), name, write,
                                                         qos, raw=True)
        self.get_logger().info(f'recording {name} ({msgtype})')


def message_class(msgtype):
    """Return the Python class of a message type named like ``std_msgs/msg/Float64``."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def bag_qos(profile):
    """Return an rclpy QoSProfile (a publisher's offer) as the rosbags Qos rosbag2 writes."""
    def bag_time(duration):
        seconds, nanoseconds = divmod(duration.nanoseconds, 10 ** 9)
        return QosTime(sec=seconds, nsec=nanoseconds)
    return Qos(history=QosHistory(int(profile.history)), depth=profile.depth,
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=bag_time(profile.deadline), lifespan=bag_time(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=bag_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def parse(argv):
    """Return the options; exit with status 2 on a bad topic name, duration or --output."""
    parser = argparse.ArgumentParser(prog='record',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('topics', nargs='*', metavar='TOPIC',
                        help='topics to record (relative names are in the root namespace; '
                             'default: every hasel_ros topic discovered, in any namespace)')
    parser.add_argument('--output', '-o', required=True, metavar='DIR',
                        help='bag directory to create (must not exist)')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='stop after S seconds of wall time (default: at Ctrl-C or SIGTERM)')
    options = parser.parse_args(remove_ros_args(argv)[1:])
    if options.duration is not None and not options.duration > 0.0:
        parser.error(f'--duration must be a positive number of seconds, not {options.duration}')
    topics = []
    for topic in options.topics:
        try:
            name = expand_topic_name(topic, NODE_NAME, '/')
            validate_full_topic_name(name)
        except Exception as error:   # rclpy raises its own exception or a ValueError
            parser.error(f'bad topic name {topic!r}: '
                         f'{str(error).splitlines()[0].split(", at /")[0]}')
        topics.append(name)
    options.topics = sorted(set(topics)) or None
    output = Path(options.output)
    if output.exists():
        parser.error(f'--output {output}: exists already (a bag is never overwritten)')
    if not output.parent.is_dir():
        parser.error(f'--output {output}: {output.parent} is not an existing directory')
    if not os.access(output.parent, os.W_OK | os.X_OK):
        parser.error(f'--output {output}: permission denied in {output.parent}')
    return options


def main(argv=None):
    """Entry point of the record executable."""
    argv = sys.argv if argv is None else argv
    options = parse(argv)
    writer = Writer(options.output, version=9, storage_plugin=StoragePlugin.MCAP)
    try:
        writer.open()
    except (OSError, WriterError) as error:
        print(f'record: error: --output {options.output}: {error}', file=sys.stderr)
        return 2

    def elapsed(nodes):
        return options.duration is not None and bool(nodes) and (
            time.monotonic() - nodes[0].started >= options.duration)
    try:
        status = runner.run([lambda: RecorderNode(writer, options.topics)], args=argv,
                            until=elapsed)
    finally:
        writer.close()
    counts = {connection.topic: writer.counts[connection.id]
              for connection in writer.connections}
    print(f'record: wrote {sum(counts.values())} messages on {len(counts)} topics to '
          f'{options.output}' + ''.join(f'\n  {topic}: {count}'
                                        for topic, count in sorted(counts.items())),
          file=sys.stderr)
    return status


if __name__ == '__main__':
    sys.exit(main())
