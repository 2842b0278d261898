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
What the plant changes in a running PlantLoop's backend: a reset, new actuator parameters.

Functions of the loop (hasel_ros.plant_loop.PlantLoop), run under its lock,
in the plant node's process or in the loop's own (hasel_ros.loop_process
runs them there: they are picklable, and import no ROS).
"""

from hasel_ros.config.node_settings import PER_JOINT, split_joint_parameter
from hasel_ros.hardware.backend import simulated_monitors, simulated_sensors

ACTUATOR_NAMES = frozenset(PER_JOINT['plant'])
"""Parameters of one simulated actuator (each joint's own, with joints)."""

SENSOR_NAMES = frozenset({'noise_stddev', 'quantization', 'seed'})
"""Parameters of the simulated stroke sensors (one per joint, seeds seed, seed + 1, ...)."""

MONITOR_NAMES = frozenset({'current_noise', 'current_offset', 'current_full_scale',
                           'current_bandwidth', 'seed'})
"""Parameters of the simulated current monitors (each joint's own)."""

RESETTING = {'width', 'length', 'units_in_series'}
"""Parameters whose change moves the stroke's zero: the actuator is reset."""


def reset(loop):
    """Put the actuators of ``loop`` (a PlantLoop) back at rest; return (success, message)."""
    with loop.lock:
        backend = loop.backend
        if backend is None or not backend.can_reset:
            return False, ('only a simulated actuator can be reset' if backend
                           else 'not configured')
        backend.reset()
        return True, (f'{"actuators" if len(loop.joints) > 1 else "actuator"} at rest at '
                      f't = {loop.time:.6f} s')


def change_actuators(loop, settings, names, joints):
    """
    Give the backend of ``loop`` (a PlantLoop), if it has live_parameters, the changed ``names``.

    ``settings`` (PlantSettings) are the new ones.  Return the joints whose
    actuator was reset (a change that moves the stroke's zero: RESETTING).
    """
    backend = loop.backend
    if backend is None or not backend.live_parameters:
        return []
    if names & SENSOR_NAMES:
        backend.sensors = simulated_sensors(settings)
    if {own_name(name) for name in names} & MONITOR_NAMES:
        backend.monitors = simulated_monitors(settings)
    reset_joints = []
    for index, own in changed_per_joint(names, joints, bool(settings.values['joints'])).items():
        stack = settings.joints[index].stack
        if own & RESETTING:
            backend.set_units_in_series(index, stack.units_in_series)
            reset_joints.append(joints[index])
        backend.set_actuator(stack.pouch, reset=bool(own & RESETTING), index=index)
    return reset_joints


def changed_per_joint(names, joints, several):
    """Return {joint index: the actuator parameters of that joint among ``names``}."""
    changed = {}
    for name in names:
        joint, own = split_joint_parameter(name) or (None, name)
        if several and joint in joints:
            changed.setdefault(joints.index(joint), set()).add(own)
        elif not several and own in ACTUATOR_NAMES:
            changed.setdefault(0, set()).add(own)
    return changed


def own_name(name):
    """Return the parameter ``name`` without its joint (``<joint>.<name>``)."""
    joint_parameter = split_joint_parameter(name)
    return joint_parameter[1] if joint_parameter else name
