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
The test's own ROS node: records topics and spins until a condition holds.

It has its own rclpy context on the test's domain, so it never touches a
context the code under test uses.  Messages arrive only while it spins
(``spin_until``, ``wait_for_topics``); between spins they wait in the
subscriptions' queues (``depth``).  Every wait is for a condition, with a
timeout that only fails the test: nothing sleeps for a fixed time.
"""

from collections import deque
import time

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from hasel_ros.nodes.record import message_class

SPIN_STEP = 0.01
"""s the executor waits for work before a condition is checked again."""


def status_in(array, part):
    """Return (status, {key: value}) of the ``<node>: <part>`` status of one DiagnosticArray."""
    for status in array.status:
        if status.name.endswith(f': {part}'):
            return status, {pair.key: pair.value for pair in status.values}
    return None, {}


def latest_status(arrays, part):
    """
    Return (status, {key: value}) of the newest ``<node>: <part>`` status in ``arrays``.

    ``arrays`` are recorded diagnostic_msgs/DiagnosticArray messages, oldest
    first; (None, {}) if none of them has that part yet.
    """
    for array in reversed(arrays):
        status, values = status_in(array, part)
        if status is not None:
            return status, values
    return None, {}


class Probe:
    """A test-side node on ``domain``: ``record`` topics, ``spin_until`` conditions."""

    def __init__(self, domain, name='hasel_probe'):
        """Create the node ``name`` in a context of its own on ROS domain ``domain``."""
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def record(self, topic, message_type=None, depth=10000, keep=None, timeout=30.0):
        """
        Return a list that collects every message of ``topic`` (a deque of ``keep`` if given).

        ``message_type`` is a message class; without it the probe waits up to
        ``timeout`` s for a publisher and takes the topic's type from the
        graph.  Reliable; transient local if every publisher found offers
        it (to get latched topics such as regime and /emergency_stop).
        """
        topic = self.node.resolve_topic_name(topic)
        if message_type is None:
            self.wait_for_topics([topic], timeout)
            (message_type,) = {message_class(info.topic_type)
                               for info in self.node.get_publishers_info_by_topic(topic)}
        offers = self.node.get_publishers_info_by_topic(topic)
        latched = bool(offers) and all(
            info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in offers)
        messages = [] if keep is None else deque(maxlen=keep)
        self.node.create_subscription(
            message_type, topic, lambda message: messages.append(message),
            QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                       durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                   else DurabilityPolicy.VOLATILE)))
        return messages

    def wait_for_topics(self, topics, timeout=30.0):
        """Spin until each of ``topics`` (relative: in the root namespace) has a publisher."""
        names = [self.node.resolve_topic_name(topic) for topic in topics]

        def published():
            missing = [name for name in names if not self.node.count_publishers(name)]
            published.__doc__ = f'no publisher on {", ".join(missing)}'
            return not missing
        self.spin_until(published, timeout)

    def spin_until(self, condition, timeout=30.0):
        """Spin until ``condition()`` holds; after ``timeout`` s fail, citing its docstring."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s: {condition.__doc__ or condition}')
            self.executor.spin_once(timeout_sec=SPIN_STEP)

    def close(self):
        """Destroy the node and shut its context down."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
