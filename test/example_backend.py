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

"""A minimal third-party backend plug-in, the example of doc/backends.md."""

from hasel_ros.hardware.backend import Backend, DeviceInfo, Reading
from hasel_ros.settings import Setting


class SpringBackend(Backend):
    """A stroke proportional to the voltage squared: x = gain V^2, at once."""

    parameters = {
        'gain': Setting(1e-11, 'm/V^2', 'stroke per volt squared', low=0.0, low_open=True),
        'max_voltage': Setting(10000.0, 'V', "the fake device's limit", low=0.0,
                               low_open=True, high=50000.0),
    }

    def __init__(self, gain, max_voltage):
        """``gain`` in m/V^2, ``max_voltage`` in V: the plant's spring.gain, spring.max_voltage."""
        self.gain = gain
        self.max_voltage = max_voltage
        self._voltage = 0.0

    def configure(self):
        """Identify the fake device and its limit."""
        return DeviceInfo(name='spring example', max_voltage=self.max_voltage)

    def read(self, time):
        """Return the stroke for the voltage held, at rest."""
        return Reading(stroke=self.gain * self._voltage ** 2, velocity=0.0,
                       voltage=self._voltage)

    def apply(self, voltage):
        """Hold ``voltage`` (V)."""
        self._voltage = voltage
