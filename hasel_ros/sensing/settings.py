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

"""The settings of self-sensing, as the nodes declare them (doc/self_sensing.md)."""

from hasel_ros.settings import Setting

SENSING_SETTINGS = {
    'feedback': Setting('stroke', '', 'what the strain controller measures: stroke '
                        '(joint_states position) or capacitance (self-sensing, '
                        'doc/self_sensing.md)', choices=('stroke', 'capacitance')),
    'capacitance_gain': Setting(1.0, '', 'self-sensing calibration: the measured capacitance is '
                                "gain x the model's + capacitance_offset", low=0.0,
                                low_open=True, high=100.0),
    'capacitance_offset': Setting(0.0, 'F', 'self-sensing calibration: stray capacitance '
                                  'beside the pouches', low=-1e-6, high=1e-6),
    'sensing_tolerance': Setting(0.002, '', 'largest standard error of a self-sensed strain '
                                 'that is a measurement', low=0.0, low_open=True, high=0.1),
    'current_full_scale': Setting(0.0, 'A', 'where the current monitor saturates (0 = never): a '
                                  'saturated sample leaves the charge unknown until a rest',
                                  low=0.0, high=10.0),
    'sensing_probe_amplitude': Setting(0.0, 'V', 'self-sensing probe: amplitude of the sinusoid '
                                       "added to the joint's voltage (0 = off), at most a "
                                       'tenth of max_voltage', low=0.0, high=1000.0),
    'sensing_probe_frequency': Setting(100.0, 'Hz', 'self-sensing probe: its frequency, at most '
                                       'a quarter of the sample rate and at least 2 periods '
                                       'per sensing_probe_window', low=0.0, low_open=True,
                                       high=10000.0),
    'sensing_probe_window': Setting(0.04, 's', "self-sensing probe: the lock-in's analysis "
                                    'window, a whole number of probe periods', low=0.0,
                                    low_open=True, high=10.0),
    'sensing_electrode': Setting('drive', '', 'the electrodes that the probe drives and the '
                                 "monitor measures: drive (the pouch's own) or separate (a "
                                 'strip of sensing_electrode_share of their width, driven by the '
                                 'probe alone; simulated backend)', choices=('drive', 'separate'),
                                 read_only=True),
    'sensing_electrode_share': Setting(0.2, '', "the separate sensing strip's share of the "
                                       "electrodes' width (the drive pair keeps the rest)",
                                       low=0.01, high=0.5, read_only=True),
    'sensing_electrode_resistance': Setting(0.0, 'Ohm', "the separate sensing strip's series "
                                            'resistance (0 = series_resistance / '
                                            "sensing_electrode_share: the drive pair's R C)",
                                            low=0.0, high=1e12, read_only=True),
    'current_bandwidth': Setting(0.0, 'Hz', "the current monitor's -3 dB bandwidth, first "
                                 'order (0 = unlimited): simulated, and the lock-in corrects '
                                 "the probe's current for it", low=0.0, high=1e6),
    'current_noise': Setting(0.0, 'A', "standard deviation of the simulated current monitor's "
                             'noise', low=0.0, high=1.0),
    'current_offset': Setting(0.0, 'A', 'offset of the simulated current monitor',
                              low=-1.0, high=1.0),
}
"""The settings of self-sensing: default, unit, meaning, allowed values."""
