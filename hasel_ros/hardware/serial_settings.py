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
The serial backend's own parameters: the plant's ``serial.<name>`` (doc/hardware.md).

Settings only, without the port's code, so that the parameter tables
(hasel_ros.config.node_settings) know them without importing pyserial.
"""

from hasel_ros.hardware import protocol
from hasel_ros.settings import Setting

SERIAL_SETTINGS = {
    'baudrate': Setting(protocol.BAUDRATE, 'baud', "the serial port's rate (a pty ignores "
                        'it)', low=50, high=4_000_000),
    'reply_timeout': Setting(0.25, 's', 'longest wait for the reply to a command',
                             low=0.0, high=10.0, low_open=True),
    'sample_timeout': Setting(0.25, 's', 'longest silence between two samples before it '
                              'is a sensor dropout', low=0.0, high=10.0, low_open=True),
    'max_counter_gap': Setting(2, '', 'samples that may be lost in a row (sample '
                               'counter)', low=0, high=1_000_000),
    'monitor_tolerance': Setting(0.0, 'V', 'how far the monitored voltage may depart '
                                 'from the expected output (0: 5 % of the device '
                                 'maximum)', low=0.0, high=1e5),
    'monitor_time': Setting(0.1, 's', 'how long, of device time, the monitored voltage '
                            'may depart before it is a fault', low=0.0, high=10.0),
    'resync_timeout': Setting(2.0, 's', 'longest search for the stream after a fault',
                              low=0.0, high=60.0, low_open=True),
}
"""The tunables of hasel_ros.hardware.serial_backend.SerialBackend."""
