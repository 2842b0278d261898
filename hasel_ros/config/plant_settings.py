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
The plant's typed settings, built once from its parameter values, without ROS.

PlantSettings.of(values, backend) checks the plant node's validated
parameter values as a whole (hasel_ros.config.node_settings.PLANT, each
joint's own ``<joint>.<name>``, and the backend's own section
``<backend>.<name>``) and returns what the plant's parts take: each joint's
PouchStack, its controller's and self-sensing's settings and its probe,
the guards' GuardLimits, the simulated sensors' settings, and the backend
class with its own parameters.  The plant node builds them once per
configure and per accepted change of its parameters and hands the objects
down (to the loop, the backend, the guards, the sensing); none of them
reads the parameter values again.  ParameterError for values that cannot
run together: an actuator that its extensions hold still at max_voltage,
a probe out of its bounds, unsafe limits.

joint_control and joint_sensing build the loop's controllers and
self-sensing of the settings (fresh state, at each activation).
"""

from dataclasses import dataclass
import math
from types import MappingProxyType

from hasel_ros.config.node_settings import PLANT_CONTROL_NAMES
from hasel_ros.control.joint_control import JointControl
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.model.charging import CannotMove, check_can_move
from hasel_ros.safety import node_limits
from hasel_ros.sensing.electrode import electrode_of, SensingElectrode
from hasel_ros.sensing.probe import LockIn, Probe, probe_problem
from hasel_ros.sensing.self_sensing import calibration_of, JointSensing, SelfSensing
from hasel_ros.settings import per_joint_values


@dataclass(frozen=True)
class StrokeSensorSettings:
    """The simulated stroke sensors: one per joint, seeded seed, seed + 1, ..."""

    noise_stddev: float
    """Standard deviation of the noise, m."""

    quantization: float
    """Resolution, m (0: exact)."""

    seed: int
    """Seed of the first joint's noise (the current monitors' too, with the joint's index)."""


@dataclass(frozen=True)
class MonitorSettings:
    """One joint's current monitor (simulated, and as self-sensing reads it)."""

    noise: float
    """Standard deviation of the simulated monitor's noise, A."""

    offset: float
    """Offset of the simulated monitor, A."""

    full_scale: float
    """Where it saturates, A (inf: never)."""

    bandwidth: float
    """-3 dB bandwidth, Hz (0: unlimited)."""


@dataclass(frozen=True)
class JointSettings:
    """One joint's settings: its actuator, controller, self-sensing and probe."""

    name: str
    """The joint's name in joint_states."""

    stack: PouchStack
    """Its actuator: the stack of pouches (hasel_ros.model.actuator)."""

    control: MappingProxyType
    """Its strain controller's settings (PLANT_CONTROL_NAMES and max_voltage)."""

    feedback: bool
    """Whether its controller measures the capacitance (feedback: capacitance)."""

    calibration: object
    """hasel_ros.sensing.self_sensing.Calibration: the rig's capacitance from the model's."""

    monitor: MonitorSettings
    """Its current monitor."""

    sensing_tolerance: float
    """Largest standard error of a self-sensed strain that is a measurement (strain)."""

    probe: Probe
    """Its self-sensing probe, or None (amplitude 0)."""

    electrode: SensingElectrode
    """Its separate sensing electrode pair, or None (it senses on the drive pair)."""


@dataclass(frozen=True)
class PlantSettings:
    """The plant's settings as its parts take them (see the module's docstring)."""

    values: MappingProxyType
    """The parameter values they were built from (read-only; the node's own)."""

    joints: tuple
    """Each joint's JointSettings, in the order of joint_states."""

    limits: object
    """hasel_ros.safety.GuardLimits of every joint's guard."""

    sample_period: float
    """s between two samples."""

    control_mode: str
    """voltage or strain."""

    stroke_sensor: StrokeSensorSettings
    """The simulated stroke sensors."""

    device: str
    """The device of a hardware backend (e.g. a serial port), '' for none."""

    backend: type
    """The backend's class (hasel_ros.hardware.backend.Backend)."""

    backend_parameters: MappingProxyType
    """The backend's own parameters, {name: value} (its section ``<backend>.<name>``)."""

    @classmethod
    def of(cls, values, backend):
        """Return the settings of the plant's parameter ``values`` with ``backend`` (a class)."""
        name = values['backend']
        joints = tuple(_joint_settings(own, values, backend) for own in per_joint_values(values))
        return cls(
            values=MappingProxyType(dict(values)), joints=joints, limits=plant_limits(values),
            sample_period=1.0 / values['sample_rate'], control_mode=values['control_mode'],
            stroke_sensor=StrokeSensorSettings(values['noise_stddev'], values['quantization'],
                                               values['seed']),
            device=values['device'], backend=backend,
            backend_parameters=MappingProxyType(
                {own: values[f'{name}.{own}'] for own in backend.parameters}))

    def __reduce__(self):
        """Pickle as the values and the backend class (a MappingProxyType does not pickle)."""
        return (PlantSettings.of, (dict(self.values), self.backend))

    @property
    def command_timeout(self):
        """The watchdog's timeout, s."""
        return self.limits.command_timeout

    @property
    def max_voltage(self):
        """Largest |V| applied, V."""
        return self.limits.max_voltage

    def create_backend(self):
        """Return a new backend of these settings (its from_settings)."""
        return self.backend.from_settings(self, dict(self.backend_parameters))


def _joint_settings(own, values, backend):
    """Return the JointSettings of a joint's values ``own``; ParameterError naming it if bad."""
    try:
        stack = PouchStack.from_mapping(own)
        try:
            check_can_move(stack.model_pouch, values['max_voltage'])
        except CannotMove as error:
            raise ParameterError(f'{error} (at max_voltage)') from None
        problem = probe_problem(own['sensing_probe_amplitude'], own['sensing_probe_frequency'],
                                own['sensing_probe_window'], values['max_voltage'],
                                1.0 / values['sample_rate'])
        if not problem and own['sensing_probe_amplitude'] and not stack.pouch.charging:
            problem = ('sensing_probe_amplitude needs self-sensing, which needs '
                       'series_resistance or current_limit > 0')
        if not problem and own['sensing_electrode'] == 'separate':
            problem = (electrode_problem(own, stack, backend)
                       or strip_feedback_problem(own, values))
        if problem:
            raise ParameterError(f'{problem} (doc/self_sensing.md)')
    except ParameterError as error:
        raise ParameterError(f'joint {own["joint_name"]!r}: {error}'
                             if values['joints'] else str(error)) from None
    return JointSettings(
        name=own['joint_name'], stack=stack,
        control=MappingProxyType(dict({name: own[name] for name in PLANT_CONTROL_NAMES},
                                      max_voltage=values['max_voltage'])),
        feedback=own['feedback'] == 'capacitance', calibration=calibration_of(own),
        monitor=MonitorSettings(own['current_noise'], own['current_offset'],
                                own['current_full_scale'] or math.inf,
                                own['current_bandwidth']),
        sensing_tolerance=own['sensing_tolerance'], probe=joint_probe(own),
        electrode=electrode_of(own))


def joint_probe(own):
    """Return the Probe of a joint's parameter values ``own``, or None (amplitude 0)."""
    if not own['sensing_probe_amplitude']:
        return None
    return Probe(own['sensing_probe_amplitude'], own['sensing_probe_frequency'],
                 own['sensing_probe_window'])


def electrode_problem(own, stack, backend):
    """Return why a joint's separate sensing electrode pair is refused ('' if it is good)."""
    if not backend.drives_sensing_pair:
        return ('sensing_electrode: separate needs a backend that drives a sensing pair '
                f'({backend.__name__} does not)')
    if not own['sensing_probe_amplitude']:
        return ('sensing_electrode: separate needs sensing_probe_amplitude > 0: nothing else '
                'drives it')
    try:
        SensingElectrode(own['sensing_electrode_share'],
                         own['sensing_electrode_resistance']).resistance_of(stack.pouch)
    except ValueError as error:
        return str(error)
    return ''


def strip_feedback_problem(own, values):
    """
    Return why strain control on a joint's sensing strip is refused ('' if it is good).

    The strip's strain is the probe's lock-in's, as old as its lag: a
    feedback_delay_limit below it would leave the loop on its feedforward.
    """
    if values['control_mode'] != 'strain' or own['feedback'] != 'capacitance':
        return ''
    lag = LockIn(own['sensing_probe_frequency'], own['sensing_probe_window'],
                 1.0 / values['sample_rate']).lag
    if own['feedback_delay_limit'] >= lag:
        return ''
    return (f'feedback: capacitance on the sensing strip: its strain is {lag * 1e3:.3g} ms old '
            f'(the lock-in of sensing_probe_window), over feedback_delay_limit '
            f'{own["feedback_delay_limit"] * 1e3:g} ms: the loop would run on its feedforward '
            'alone')


def plant_limits(values):
    """Return the GuardLimits of the plant's parameter ``values``; ParameterError if unsafe."""
    try:
        return node_limits(values, values['sample_rate'], 'sample periods')
    except ValueError as error:
        raise ParameterError(str(error)) from None


def joint_control(settings):
    """
    Return the JointControl of PlantSettings ``settings`` (control_mode strain), else None.

    Its model is the actuators as the settings give them (a joint's drive
    pair, with a separate sensing electrode pair): a later change of
    them reaches the simulated actuator (a disturbance), and the controllers
    when they are built again (activation, or a change of the controller's
    settings).
    """
    if settings.control_mode != 'strain':
        return None
    try:
        return JointControl([joint.stack for joint in settings.joints],
                            [dict(joint.control) for joint in settings.joints],
                            settings.command_timeout, settings.sample_period,
                            [joint.electrode for joint in settings.joints])
    except ValueError as error:
        raise ParameterError(str(error)) from None


def joint_sensing(settings):
    """
    Return the JointSensing of PlantSettings ``settings``, or None if no joint charges.

    A joint is self-sensed if its model charges (series_resistance or
    current_limit): its current is measurable.  ParameterError for
    ``feedback: capacitance`` on a joint that is not.
    """
    sensings = []
    for joint in settings.joints:
        if not joint.stack.pouch.charging:
            if joint.feedback:
                raise ParameterError(f'joint {joint.name!r}: feedback: capacitance needs '
                                     'self-sensing, which needs series_resistance or '
                                     'current_limit > 0 (doc/self_sensing.md)')
            sensings.append(None)
        else:
            sensings.append(SelfSensing(joint.stack, settings.sample_period, joint.calibration,
                                        joint.monitor.full_scale, joint.sensing_tolerance,
                                        joint.probe, joint.monitor.bandwidth, joint.electrode))
    if not any(sensings):
        return None
    return JointSensing(sensings, [joint.feedback for joint in settings.joints])
