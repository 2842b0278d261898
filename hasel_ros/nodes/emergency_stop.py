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

r"""
The global emergency stop: ``/emergency_stop``, std_msgs/Bool.

``true`` makes every plant and command node of the ROS domain hold 0 V and
refuse commands; ``false`` releases it.  Reliable and transient local, so a
node that starts later still gets the latest state.  Any node can stop the
whole domain::

    ros2 topic pub --once --qos-durability transient_local /emergency_stop \
        std_msgs/msg/Bool '{data: true}'
"""

import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool

TOPIC = '/emergency_stop'
"""Absolute: one emergency stop for every namespace."""

QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Reliable and latched: a late joiner gets the latest state."""

SETTLE_TIME = 0.5
"""s a starting node listens at least before it may output a voltage (discovery on one
machine takes about 0.1-0.3 s)."""

MAX_SETTLE_TIME = 3.0
"""s a starting node listens at most, while a publisher it has discovered is still silent."""


class Listener:
    """Calls ``callback(stop: bool)`` on every message of /emergency_stop."""

    def __init__(self, node, callback):
        """Subscribe ``node`` to /emergency_stop."""
        self._node = node
        self._callback = callback
        self.received = False
        node.create_subscription(Bool, TOPIC, self._on_message, QOS)

    def _on_message(self, message):
        self.received = True
        self._callback(bool(message.data))

    def settled(self):
        """Whether the latched state is in, or no node publishes one."""
        return self.received or self._node.count_publishers(TOPIC) == 0


def senders(node):
    """Name the nodes that publish /emergency_stop, for the log line of a stop."""
    names = sorted({f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                    for info in node.get_publishers_info_by_topic(TOPIC)
                    if not info.node_name.startswith('_NODE_NAME_UNKNOWN')})
    return ', '.join(names) or 'unknown'


def settle(node, settled, done=lambda: False):
    """
    Spin ``node`` alone before it starts, so a latched stop reaches it first.

    Spins at least SETTLE_TIME s and until ``settled()`` holds, at most
    MAX_SETTLE_TIME s; ``done()`` true ends it at once.  Call it after
    subscribing and before creating timers.
    """
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    start = time.monotonic()
    try:
        while not done():
            elapsed = time.monotonic() - start
            if elapsed >= MAX_SETTLE_TIME or (elapsed >= SETTLE_TIME and settled()):
                break
            executor.spin_once(timeout_sec=0.02)
    finally:
        executor.remove_node(node)
        executor.shutdown()
