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
Serialized JointState messages of fixed joint names, written without building a message.

The plant publishes a JointState with the same names at every sample (1 kHz,
for one joint or fifty).  Building each message costs more than the model:
rclpy checks and converts every name and every value (for 50 joints, 18 us
per publish against 4 us for the bytes).  With the names fixed, the
serialized message has a fixed layout.  A JointStateFrame serializes one
template through rclpy, finds where its stamp and its three arrays lie, and
then writes each sample's stamp and values into a copy of it;
Publisher.publish() takes the bytes as they are.
"""

import struct

import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

_STAMP = struct.Struct('<iI')
"""header.stamp as CDR (little endian) writes it: sec int32, nanosec uint32."""

_MARK_STAMP = (0x5A17C0DE, 0x3B9AC9FF)
"""A stamp no other bytes of the template repeat (sec, nanosec)."""


class JointStateFrame:
    """Serialized sensor_msgs/JointState for the joints ``names``, in that order."""

    def __init__(self, names, frame_id=''):
        """Serialize a template of ``names`` (str) with ``frame_id``; find its fields."""
        self.names = tuple(names)
        count = len(self.names)
        # Values that occur once in the template mark where each array lies.
        marks = [np.arange(count, dtype='<f8') + 0.5 + 1e6 * field for field in (1, 2, 3)]
        template = JointState(name=list(self.names), position=marks[0].tolist(),
                              velocity=marks[1].tolist(), effort=marks[2].tolist())
        template.header.frame_id = frame_id
        template.header.stamp.sec, template.header.stamp.nanosec = _MARK_STAMP
        serialized = serialize_message(template)
        self._buffer = bytearray(serialized)
        self._stamp_at = _only_place(serialized, _STAMP.pack(*_MARK_STAMP), 'header.stamp')
        self._array_at = [_only_place(serialized, mark.tobytes(), field)
                          for mark, field in zip(marks, ('position', 'velocity', 'effort'))]
        self._arrays = [np.frombuffer(self._buffer, dtype='<f8', count=count, offset=offset)
                        for offset in self._array_at]

    def serialize(self, stamp_ns, position, velocity, effort):
        """Return the message stamped ``stamp_ns`` (ns) with these arrays (m, m/s, V), bytes."""
        seconds, nanoseconds = divmod(int(stamp_ns), 1_000_000_000)
        _STAMP.pack_into(self._buffer, self._stamp_at, seconds, nanoseconds)
        for array, values in zip(self._arrays, (position, velocity, effort)):
            array[:] = values
        return bytes(self._buffer)

    def serialize_each(self, stamps_ns, position, velocity, effort):
        """
        Return the messages of several samples, a list of bytes, as serialize() of each.

        ``stamps_ns`` (ns): one per sample; the arrays (m, m/s, V): one row per sample.
        """
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        count, size = len(stamps_ns), len(self._buffer)
        if not count:
            return []
        frames = np.tile(np.frombuffer(self._buffer, dtype=np.uint8), count)
        seconds, nanoseconds = np.divmod(stamps_ns, 1_000_000_000)
        for dtype, offset, values in (('<i4', self._stamp_at, seconds),
                                      ('<u4', self._stamp_at + 4, nanoseconds)):
            np.ndarray(count, dtype, frames, offset, (size,))[:] = values
        for offset, values in zip(self._array_at, (position, velocity, effort)):
            np.ndarray((count, len(self.names)), '<f8', frames, offset, (size, 8))[:] = values
        frames = frames.tobytes()
        return [frames[start:start + size] for start in range(0, count * size, size)]


def _only_place(serialized, pattern, field):
    """Return the one offset of ``pattern`` in ``serialized``; raise if it is not exactly one."""
    offset = serialized.find(pattern)
    if offset < 0 or serialized.find(pattern, offset + 1) >= 0:
        raise ValueError(f'cannot locate JointState.{field} in its serialized form (the '
                         'middleware does not write little-endian CDR)')
    return offset
