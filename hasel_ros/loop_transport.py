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
Samples from a plant's loop to another process, through shared memory, without locks.

A SampleRing is a multiprocessing.shared_memory segment of RING_SAMPLES
records, each a sample's stamp (ns) and every joint's stroke (m), velocity
(m/s), applied voltage (V), monitored voltage (V) and monitored current (A)
(NaN where the backend does not monitor them).  One process writes (the loop), one reads
(the host); the writer never waits, and a reader that falls a whole ring
behind loses the oldest samples and counts them (``lost``).  A record is
copied, then checked against the write count: one the writer overwrote
meanwhile is counted lost, never returned torn.
"""

from multiprocessing import shared_memory
from typing import NamedTuple

import numpy as np

RING_SAMPLES = 4096
"""Records in a ring: 4 s of samples at 1 kHz."""

_HEADER = 2     # int64: samples written, joints

FIELDS = 5
"""Values per joint in a record: stroke, velocity, applied, voltage, current."""


class RingSample(NamedTuple):
    """One sample read from a SampleRing; arrays of one value per joint."""

    stamp_ns: int
    """The sample's stamp, ns."""

    stroke: np.ndarray
    """m."""

    velocity: np.ndarray
    """m/s."""

    applied: np.ndarray
    """The voltage applied from this sample on, V."""

    voltage: np.ndarray
    """The monitored voltage, V (NaN: not monitored)."""

    current: np.ndarray
    """The monitored current, A (NaN: not monitored)."""


class SampleRing:
    """A ring of samples in shared memory: create() in one process, attach() in another."""

    def __init__(self, memory, owner):
        """Use the segment ``memory``; the ``owner`` (its creator) unlinks it."""
        self._memory = memory
        self.owner = owner
        self._header = np.ndarray(_HEADER, np.int64, memory.buf)
        joints = int(self._header[1])
        self.joints = joints
        self._width = 1 + FIELDS * joints
        self._records = np.ndarray((RING_SAMPLES, self._width), np.float64, memory.buf,
                                   offset=_HEADER * 8)
        self._stamps = self._records[:, 0].view(np.int64)
        self._read = int(self._header[0])
        self.lost = 0
        """Samples the reader was too late for."""

    @classmethod
    def create(cls, joints):
        """Create a ring for ``joints`` joints, empty."""
        size = 8 * (_HEADER + RING_SAMPLES * (1 + FIELDS * joints))
        memory = shared_memory.SharedMemory(create=True, size=size)
        header = np.ndarray(_HEADER, np.int64, memory.buf)
        header[:] = 0, joints
        del header
        return cls(memory, owner=True)

    @classmethod
    def attach(cls, name):
        """Attach the ring named ``name`` (that another process created)."""
        return cls(shared_memory.SharedMemory(name=name), owner=False)

    @property
    def name(self):
        """The segment's name, for attach()."""
        return self._memory.name

    @property
    def written(self):
        """Samples written since the ring was created."""
        return int(self._header[0])

    def write(self, stamp_ns, stroke, velocity, applied, voltage=np.nan, current=np.nan):
        """Append one sample (the writer's side; it never waits)."""
        count = int(self._header[0])
        row = count % RING_SAMPLES
        joints = self.joints
        record = self._records[row]
        for field, values in enumerate((stroke, velocity, applied, voltage, current)):
            record[1 + field * joints:1 + (field + 1) * joints] = values
        self._stamps[row] = stamp_ns
        self._header[0] = count + 1

    def read_new(self):
        """Return the RingSamples written since the last call, oldest first (the reader's side)."""
        written = int(self._header[0])
        first = max(self._read, written - RING_SAMPLES)
        self.lost += first - self._read
        rows = [index % RING_SAMPLES for index in range(first, written)]
        records = self._records[rows].copy()
        # Any record the writer reached meanwhile may be torn: drop it as lost.
        overwritten = int(self._header[0]) - RING_SAMPLES - first
        if overwritten > 0:
            self.lost += overwritten
            records = records[overwritten:]
        self._read = written
        joints = self.joints
        return [RingSample(int(record[:1].view(np.int64)[0]),
                           *(record[1 + field * joints:1 + (field + 1) * joints]
                             for field in range(FIELDS)))
                for record in records]

    def close(self):
        """Detach from the segment."""
        self._header = self._records = self._stamps = None
        self._memory.close()

    def unlink(self):
        """Remove the segment from the system (the owner, once both sides are done)."""
        self._memory.unlink()
