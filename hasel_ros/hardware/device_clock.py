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
"""DeviceClock: the stamps of a device's samples on its own clock, offset to ROS time once."""

import math


class DeviceClock:
    """Stamps on a device's own clock: ROS time plus one offset, set at the first sample."""

    def __init__(self):
        """No offset yet."""
        self._offset_ns = None      # stamp - device time
        self._device_time = None    # of the last sample stamped, s

    def stamp_ns(self, stamp_ns, device_time):
        """
        Return the stamp of a sample at ``device_time`` (s), due at ``stamp_ns``.

        ``stamp_ns`` itself for a device without a clock (NaN); None for a
        repeat of the last sample.
        """
        if not math.isfinite(device_time):
            return stamp_ns
        if device_time == self._device_time:
            return None
        device_ns = round(device_time * 1e9)
        if self._offset_ns is None:
            self._offset_ns = stamp_ns - device_ns
        self._device_time = device_time
        return self._offset_ns + device_ns

    def fresh(self, device_time):
        """Whether a sample at ``device_time`` (s; NaN: no clock) is not the last one stamped."""
        return device_time != self._device_time

    def last_stamp_ns(self, stamp_ns, device_time):
        """Return the stamp of a last sample: after every one before it, on the device's time."""
        if self._offset_ns is None or not math.isfinite(device_time):
            return stamp_ns
        return self._offset_ns + max(round(device_time * 1e9),
                                     round(self._device_time * 1e9) + 1)
