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
One plant per actuator: notice another node publishing one of the same joints.

Before the plant publishes anything, every joint_states message that names
one of its joints comes from another node, so the plant refuses to start when one
arrives while it settles (hasel_ros.nodes.emergency_stop.settle).  Later, a
new publisher on the topic is probed for PROBE_TIME: if more messages name
one of the joints than the plant itself published meanwhile, another node
publishes it too.
"""

import time

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hasel_ros.nodes import emergency_stop

PROBE_TIME = 1.0
"""s a newly discovered publisher is listened to."""

TOLERANCE = 3
"""Messages naming the joint beyond the node's own that still count as its own."""


class JointClaim:
    """Watches ``topic`` for other publishers of any of ``joints``."""

    def __init__(self, node, topic, joints, published):
        """Watch for the names ``joints``; ``published()`` counts the node's own messages."""
        self._node = node
        self._topic = node.resolve_topic_name(topic)
        self._joints = frozenset(joints)
        self._taken = set()             # of the joints, those heard from another node
        self._published = published
        self._listening = False
        self._heard = 0
        self._probe = None              # (start s, own count at start, gids probed)
        self._known = set()
        self._intruders = set()
        self.conflict = ''
        """Why another node seems to publish this joint ('' when none does)."""
        # One subscription for the node's life (an EventsExecutor must not see
        # subscriptions come and go); serialized, and read only while probing.
        node.create_subscription(JointState, self._topic, self._on_message,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT),
                                 raw=True)

    def _listen(self):
        self._heard = 0
        self._listening = True

    def _on_message(self, serialized):
        if self._listening:
            taken = self._joints.intersection(deserialize_message(serialized, JointState).name)
            if taken:
                self._heard += 1
                self._taken |= taken

    def _publishers(self):
        return {bytes(info.endpoint_gid): f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                for info in self._node.get_publishers_info_by_topic(self._topic)
                if not info.node_name.startswith('_NODE_NAME_UNKNOWN')}

    def check_before_start(self, settled):
        """
        Return who else publishes the joint ('' if nobody), while the node settles.

        ``settled()`` tells whether the node's other inputs are in (see
        hasel_ros.nodes.emergency_stop.settle).
        """
        self._listen()
        emergency_stop.settle(
            self._node, lambda: settled() and self._node.count_publishers(self._topic) <= 1,
            done=lambda: self._heard)
        self._listening = False
        publishers = self._publishers()
        self._known = set(publishers)
        if not self._heard:
            return ''
        verb = 'is' if len(self._taken) == 1 else 'are'
        return (f'{_joints(self._taken)} {verb} already published on {self._topic} (publishers: '
                f'{", ".join(sorted(set(publishers.values())))})')

    def poll(self):
        """Probe new publishers of the topic; call it about once a second."""
        publishers = self._publishers()
        self._intruders &= set(publishers)
        if self._probe is None:
            new = set(publishers) - self._known
            if new:
                self._listen()
                self._probe = (time.monotonic(), self._published(), new)
        elif time.monotonic() - self._probe[0] >= PROBE_TIME:
            start, own, probed = self._probe
            self._listening = False
            self._probe = None
            self._known |= probed
            if self._heard - (self._published() - own) > TOLERANCE:
                self._intruders |= probed & set(publishers)
        names = sorted({publishers[gid] for gid in self._intruders})
        self.conflict = (f'another node publishes {_joints(self._taken or self._joints)} on '
                         f'{self._topic}: {", ".join(names)}' if names else '')
        return self.conflict


def _joints(names):
    """'joint 'a'' or 'joints 'a', 'b''."""
    names = sorted(names)
    return ('joint ' if len(names) == 1 else 'joints ') + ', '.join(map(repr, names))
