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
Capacitive self-sensing without ROS: strain from the amplifier's voltage and current.

capacitance_map: the model's capacitance of a joint, C(strain), and its
inverse with a calibration; charge_estimator: the charge and the pouch's
voltage from the monitored voltage and current, with the current monitor's
offset and the drift of long holds handled; self_sensing: the strain and
its standard error (SelfSensing), and the plant's joints' (JointSensing);
probe: the probing sinusoid and the lock-in that measures the capacitance
from its current at any voltage; electrode: a separate sensing electrode
pair (a strip of the pouch's electrodes that the probe alone drives);
contact: a change of the equilibrium at the same voltage, from the
capacitance alone; calibration: the map's gain and offset from a
recording; settings: the parameters (doc/self_sensing.md).
"""
