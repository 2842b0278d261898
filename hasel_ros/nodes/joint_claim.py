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
One plant per actuator: refuse or report another plant of one of the same joints.

For a plant with the joints J on the (resolved) topic T in ROS domain D:

1. On one machine the kernel decides.  Before it listens or publishes, the
   plant takes an exclusive lock (flock) per joint, on a file in
   LOCK_DIRECTORY named after D, T and the joint.  If another plant holds
   one (of another process, or of this one), the plant is refused at once.
   It waits for nothing, so no load can delay the answer past its first
   sample, and it has published nothing.  Of two plants started at the same
   instant exactly one gets the locks (MachineLocks.take); the other is
   refused.  A lock goes with its holder, however that exits.
2. Across machines only DDS can tell, and only once discovery is done.
   While the plant settles (hasel_ros.nodes.emergency_stop.settle: at
   least SETTLE_TIME, and until a discovered publisher of T is heard, at
   most MAX_SETTLE_TIME), every message on T that names one of J is another
   node's (the plant has published nothing yet) and refuses the start.
   A publisher discovered only later is not seen then: on a loaded 2-core
   machine, discovery of a running plant took 0-3.2 s (Fast DDS announces
   a participant every 3 s), against the 0.5 s that the plant settles.
3. Later, each new publisher of T is probed for PROBE_TIME: if more
   messages name one of J than the plant itself published meanwhile,
   another node publishes it too, and ``conflict`` says so; so does a lock
   that another process holds when the plant renames a joint (``watch``).
   A publisher discovered while the plant settled is not probed: two plants
   on two machines that settle at the same time, each silent, both start.

The plant subscribes to T only while it settles and while it probes: between
probes it takes none of its own samples back, so the claim costs nothing per
sample.
"""

import fcntl
import hashlib
import os
from pathlib import Path
import tempfile
import time

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hasel_ros.nodes import emergency_stop

PROBE_TIME = 1.0
"""s a newly discovered publisher is listened to."""

TOLERANCE = 3
"""Messages naming the joint beyond the node's own that still count as its own."""

LOCK_DIRECTORY = Path(tempfile.gettempdir()) / 'hasel_ros_joints'
"""Where the plants of this machine lock a file per joint (mode 1777: any user's; files stay)."""


class MachineLocks:
    """Exclusive locks of joints on ``topic`` in ROS domain ``domain``, held by this object."""

    def __init__(self, domain, topic):
        """Lock nothing yet."""
        self._key = f'{domain}\0{topic}\0'
        self._held = {}                 # joint -> open lock file

    def path(self, joint):
        """Return the lock file of ``joint``."""
        digest = hashlib.sha256((self._key + joint).encode()).hexdigest()[:32]
        return LOCK_DIRECTORY / f'{digest}.lock'

    def take(self, joints):
        """
        Hold the locks of ``joints``, and only those; return the one held elsewhere ('' if none).

        In sorted order, and none after one held elsewhere: of two plants
        that race for the same joints, one gets them all.
        """
        for joint in set(self._held) - set(joints):
            self._held.pop(joint).close()
        try:
            LOCK_DIRECTORY.mkdir()
            LOCK_DIRECTORY.chmod(0o1777)
        except FileExistsError:
            pass
        for joint in sorted(set(joints) - set(self._held)):
            # Read-only: flock needs no more, and any user can open the file.
            lock = os.fdopen(os.open(self.path(joint), os.O_RDONLY | os.O_CREAT, 0o644), 'rb')
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                lock.close()
                return joint
            self._held[joint] = lock
        return ''


class JointClaim:
    """Watches ``topic`` for other publishers of any of ``joints``."""

    def __init__(self, node, topic, joints, published):
        """Watch for the names ``joints``; ``published()`` counts the node's own messages."""
        self._node = node
        self._topic = node.resolve_topic_name(topic)
        self._joints = frozenset(joints)
        self._domain = node.context.get_domain_id()
        self._locks = MachineLocks(self._domain, self._topic)
        self._locked_elsewhere = ''     # a joint that another plant of this machine locks
        self._taken = set()             # of the joints, those heard from another node
        self._published = published
        self._heard = 0
        self._probe = None              # (start s, own count at start, gids probed)
        self._known = set()
        self._intruders = set()
        self._subscription = None       # only while listening: the node's own samples
        self.conflict = ''                # are not taken back between probes
        """Why another node seems to publish this joint ('' when none does)."""

    def watch(self, joints):
        """Watch for the names ``joints`` from now on (the joint was renamed)."""
        self._joints = frozenset(joints)
        self._taken &= self._joints
        self._locked_elsewhere = self._locks.take(self._joints)

    def release(self):
        """Give up the joints' locks (when the node goes)."""
        self._locks.take(())

    @property
    def listening(self):
        """Whether the claim subscribes to the topic now (while settling or probing)."""
        return self._subscription is not None

    def _listen(self):
        self._heard = 0
        if self._subscription is None:
            self._subscription = self._node.create_subscription(
                JointState, self._topic, self._on_message,
                QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)

    def _stop_listening(self):
        if self._subscription is not None:
            self._node.destroy_subscription(self._subscription)
            self._subscription = None

    def _on_message(self, serialized):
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
        hasel_ros.nodes.emergency_stop.settle).  Another plant of this machine
        that holds a joint's lock refuses it at once, without settling.
        """
        held = self._locks.take(self._joints)
        if held:
            self.release()
            return (f'{_joints([held])} is already claimed on {self._topic} by another plant '
                    f'on this machine (ROS domain {self._domain}, lock '
                    f'{self._locks.path(held)})')
        self._listen()
        emergency_stop.settle(
            self._node, lambda: settled() and self._node.count_publishers(self._topic) <= 1,
            done=lambda: self._heard)
        self._stop_listening()
        publishers = self._publishers()
        self._known = set(publishers)
        if not self._heard:
            return ''
        self.release()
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
            self._stop_listening()
            self._probe = None
            self._known |= probed
            if self._heard - (self._published() - own) > TOLERANCE:
                self._intruders |= probed & set(publishers)
        names = sorted({publishers[gid] for gid in self._intruders})
        self.conflict = (f'another node publishes {_joints(self._taken or self._joints)} on '
                         f'{self._topic}: {", ".join(names)}' if names else '')
        if self._locked_elsewhere:
            self.conflict = (f'another plant on this machine claims '
                             f'{_joints([self._locked_elsewhere])} on {self._topic}')
        return self.conflict


def _joints(names):
    """'joint 'a'' or 'joints 'a', 'b''."""
    names = sorted(names)
    return ('joint ' if len(names) == 1 else 'joints ') + ', '.join(map(repr, names))
