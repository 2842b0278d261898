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
Actuator backends behind the plant node: the driver of one actuator.

A backend goes through the steps of a hardware driver, modelled on
ros2_control's SystemInterface lifecycle:

- ``configure()``: open the device and identify it (its DeviceInfo: limits);
- ``activate()``: arm it; the output is 0 V until ``apply()`` says otherwise;
- ``read(time)`` and ``apply(voltage)``: one sample, then the voltage to hold
  (``read_all`` and ``apply_all``: the same for every actuator of a backend
  with several, as Readings of arrays and one voltage per actuator, in order);
- ``deactivate()``: 0 V and disarm;
- ``cleanup()``: 0 V and close.

The plant's safety layer (hasel_ros.safety) sits in front of every backend,
so no backend ever sees a refused or unclamped command.  A backend reports a
fault (amplifier trip, lost device, sensor dropout) by raising BackendError;
the plant then holds 0 V, disarms, and needs an explicit re-arm.
"""

import abc
from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from hasel_ros.hardware.sensor import CurrentMonitor, StrokeSensor
from hasel_ros.model import integrator
from hasel_ros.model.actuator import PouchStack, UNITS_IN_SERIES
from hasel_ros.model.ensemble import BatchSimulator
from hasel_ros.model.sensor_chain import ChainTerms, SensorChain
from hasel_ros.sensing.electrode import SensingPair


class BackendError(RuntimeError):
    """The actuator or its device failed: the output must go to 0 V and disarm."""


@dataclass(frozen=True)
class DeviceInfo:
    """What ``configure()`` identified."""

    name: str
    """The device's own name and firmware, for logs and diagnostics."""

    max_voltage: float
    """Largest |V| the device can output, V."""

    max_slew_rate: float = math.inf
    """Largest |dV/dt| the device can output, V/s."""

    watchdog_period: float = math.inf
    """s of silence after which the device itself drops to 0 V (inf: none)."""


class Reading(NamedTuple):
    """One sample of the actuator."""

    stroke: float
    """Contraction of the whole stack as the sensor reports it, m."""

    velocity: float
    """d stroke / dt, m/s."""

    voltage: float = math.nan
    """The amplifier's monitored output voltage, V (NaN: not monitored)."""

    current: float = math.nan
    """The amplifier's monitored output current, A (NaN: not monitored)."""

    time: float = math.nan
    """The device's own time of the sample, s (NaN: the backend has no clock of its own)."""


class Readings(NamedTuple):
    """One sample of every actuator of a backend: the fields of Reading as arrays, in order."""

    stroke: np.ndarray
    velocity: np.ndarray
    voltage: np.ndarray
    current: np.ndarray
    time: np.ndarray

    @classmethod
    def gather(cls, readings):
        """Return the Readings of a sequence of Reading (one per actuator)."""
        return cls(*(np.array(field, dtype=float) for field in zip(*readings)))

    def reading(self, index):
        """Return actuator ``index``'s Reading."""
        return Reading(*(float(field[index]) for field in self))


class ReadingsThrough(NamedTuple):
    """Several samples of every actuator, with no monitor: arrays (samples, actuators)."""

    stroke: np.ndarray
    """m"""

    velocity: np.ndarray
    """m/s"""


class Backend(abc.ABC):
    """
    An actuator that the plant node drives.

    What a backend is and can do besides the steps above, it declares in
    class attributes rather than by its type or name: ``hardware`` (it
    drives a real amplifier), ``can_reset`` (``reset()`` puts the actuator
    back at rest: a simulation can, real hardware cannot),
    ``live_parameters`` (it takes changed actuator parameters while it runs,
    through ``set_actuator``, ``set_units_in_series`` and ``sensors``),
    ``drives_sensing_pair`` (``apply_sensing()`` drives a separate sensing
    electrode pair per actuator) and
    ``parameters``, its own tunables, which the plant declares as
    ``<backend>.<name>`` and hands to ``from_settings``.
    """

    hardware = True
    """Whether it drives a real amplifier: the plant's watchdog, an emergency stop and a change
    of the voltage limits are faults that disarm it, it runs in real time only and drives one
    actuator, and the plant does not start it by itself (autostart's default)."""

    can_reset = False
    """Whether reset() puts the actuator back at rest."""

    live_parameters = False
    """Whether set_actuator(), set_units_in_series() and sensors take changes at run time."""

    drives_sensing_pair = False
    """Whether apply_sensing() drives each actuator's separate sensing electrode pair."""

    parameters = {}
    """Its own parameters, {name: hasel_ros.settings.Setting} (unit, range, meaning)."""

    @classmethod
    def from_settings(cls, plant, parameters):
        """
        Return the backend for the plant's settings and its own ``parameters``.

        ``plant`` is the plant's hasel_ros.config.plant_settings.PlantSettings
        (``device``, each joint's ``stack``, ``sample_period``, ...);
        ``parameters`` ({name: value}, SI units) holds a value for each of
        ``parameters``, checked against its Setting.  Default:
        ``cls(**parameters)``.
        """
        return cls(**parameters)

    def configure(self):
        """Open the device and identify it; return its DeviceInfo."""
        return DeviceInfo(name=type(self).__name__, max_voltage=math.inf)

    def activate(self):
        """Arm the device: it may output a voltage from now on (0 V until ``apply()``)."""

    def deactivate(self):
        """Bring the output to 0 V and disarm."""
        self.apply(0.0)

    def cleanup(self):
        """Leave the actuator at 0 V and close the device; it is not used afterwards."""
        self.deactivate()

    @abc.abstractmethod
    def read(self, time):
        """Return the Reading at ``time`` (s since the backend started, non-decreasing)."""

    @abc.abstractmethod
    def apply(self, voltage):
        """Hold ``voltage`` (V, already through the safety layer) from now on."""

    def reset(self):
        """Bring the actuator back to rest at 0 V; BackendError unless ``can_reset``."""
        raise BackendError(f'{type(self).__name__} cannot put the actuator back at rest')

    def apply_sensing(self, voltages):
        """Hold voltages[i] (V) on actuator i's sensing electrode pair; BackendError: none here."""
        raise BackendError(f'{type(self).__name__} has no sensing electrode pair output')

    def read_all(self, time):
        """Return the Readings of every actuator at ``time`` (here: one)."""
        return Readings.gather([self.read(time)])

    def unread(self):
        """
        Return the Readings of the samples the last read passed over, oldest first.

        A device on its own clock sends samples between two reads (the plant's
        jitter, or a plant slower than the device); the last read returned
        only the latest.  Self-sensing integrates the current of every one.
        Default: none.
        """
        return ()

    def apply_all(self, voltages):
        """Hold voltages[i] (V) on actuator i from now on (here: one)."""
        (voltage,) = voltages
        self.apply(voltage)

    def reads_through(self):
        """Whether read_through() reads now (default: no; the plant reads each sample)."""
        return False

    def read_through(self, times):
        """
        Read every actuator at each of ``times`` (s, increasing) under the held voltages.

        Return ReadingsThrough, as read_all() at each time in turn would give
        them; only where reads_through() (a simulation without monitors or noise).
        """
        raise BackendError(f'{type(self).__name__} reads one sample at a time')


MAX_PASSED = 100
"""The most samples one read of the simulated backend passes over (0.1 s at 1 kHz)."""


def _devices(attribute, not_ideal, doc):
    """
    Return the property of a list of devices (sensors or monitors), one per actuator.

    It keeps the list in ``attribute`` and the indices of the devices that
    are not ideal (what a read must pass through) in ``not_ideal``.
    """
    def set_devices(backend, devices):
        setattr(backend, attribute, list(devices))
        setattr(backend, not_ideal, _indices(getattr(backend, attribute),
                                             lambda device: not device.ideal))
    return property(lambda backend: getattr(backend, attribute), set_devices, doc=doc)


class SimulatedBackend(Backend):
    """
    The model of hasel_ros.model.ensemble for one or several actuators (joints), stepped together.

    Each actuator is a stack of ``units_in_series`` identical pouches under one
    load, so the strokes add up, seen through its measurement chain (the
    actuator's sensor_window, sensor_time_constant, sensor_delay and
    stroke_offset: hasel_ros.model.sensor_chain, causal, at the samples' model
    time) and then its own StrokeSensor; the velocity stays the actuator's.  With a
    series resistance or a current limit the amplifier's current monitor is
    modelled: the current into the stack at the sample, before the sample's
    own voltage acts, through its own CurrentMonitor (noise, offset,
    saturation); with an ideal source it is not (NaN).  The monitored
    voltage is NaN: the plant's applied voltage is the amplifier's output.
    An actuator with a separate sensing electrode pair (``electrodes``,
    hasel_ros.sensing.electrode) moves as its drive pair does, with the
    strip's probe force, and its monitor reports the strip's current
    (apply_sensing() holds the strip's voltage).

    With a ``sample_period`` the monitored actuator samples on that clock,
    as a device's monitor does: a read later than one period passes over
    the samples between (unread(), up to MAX_PASSED, at their model time).
    """

    hardware = False
    can_reset = True
    live_parameters = True
    drives_sensing_pair = True

    @classmethod
    def from_settings(cls, plant, parameters):
        """
        Return the simulated actuators of the plant's settings (``parameters``: none).

        One actuator per joint, each with its own stack, stroke sensor
        (noise seeded seed + its index) and current monitor (seeded by
        (seed, its index)); the monitors sample at the plant's sample period.
        """
        stacks = [joint.stack for joint in plant.joints]
        return cls([stack.pouch for stack in stacks],
                   [stack.units_in_series for stack in stacks],
                   simulated_sensors(plant), simulated_monitors(plant),
                   sample_period=plant.sample_period,
                   electrodes=[joint.electrode for joint in plant.joints])

    def __init__(self, actuators, units_in_series=1, sensors=None, monitors=None,
                 sample_period=None, electrodes=None):
        """
        ``actuators``: one hasel_ros.model.actuator.Actuator, or a sequence of them.

        ``units_in_series``, ``sensors`` (StrokeSensor) and ``monitors``
        (CurrentMonitor): one for all, or one per actuator.  ``sample_period``
        (s): the monitor's clock; None samples at the reads only.
        ``electrodes``: one SensingElectrode (or None: the drive pair senses)
        per actuator, None for none.
        """
        self._actuators = [actuators] if not isinstance(actuators, (list, tuple)) \
            else list(actuators)
        count = len(self._actuators)
        units = _each(units_in_series, count)
        for value in units:
            _check_units(value)
        if len(units) != count:
            raise ValueError(f'units_in_series must be one number or {count}, got {len(units)}')
        self.units_in_series = np.array(units, dtype=float)
        self.sensors = [sensor or StrokeSensor() for sensor in _each(sensors, count)]
        self.monitors = [monitor or CurrentMonitor() for monitor in _each(monitors, count)]
        self._nan = np.full(count, math.nan)       # no device clock
        self._nan.flags.writeable = False
        self._electrodes = list(electrodes) if electrodes is not None else [None] * count
        if len(self._electrodes) != count:
            raise ValueError(f'electrodes must be {count}, got {len(self._electrodes)}')
        self._pairs = [_sensing_pair(self._stack(index), self._electrodes[index])
                       for index in range(count)]
        self._paired = _indices(self._pairs, lambda pair: pair is not None)
        self.simulator = BatchSimulator([self._model_pouch(index) for index in range(count)])
        self._chains = [SensorChain(ChainTerms.of(actuator)) for actuator in self._actuators]
        self._chained = _indices(self._chains, _changes_stroke)
        self._voltages = np.zeros(count)
        self._origin = 0.0
        self.sample_period = sample_period
        self._passed = ()

    sensors = _devices('_sensors', '_measured', "Each actuator's StrokeSensor, a list.")
    monitors = _devices('_monitors', '_monitored', "Each actuator's CurrentMonitor, a list.")

    actuator = property(lambda self: self._actuators[0],
                        doc="The first (or only) simulated pouch's parameters.")
    actuators = property(lambda self: tuple(self._actuators),
                         doc="Every simulated pouch's parameters, a tuple.")

    def configure(self):
        """Compile (or load) the model's integrator now, not at the first sample; identify it."""
        integrator.warm_up_batch_stepper()
        return DeviceInfo(name='simulated Peano-HASEL (hasel_ros.model.ensemble)',
                          max_voltage=math.inf)

    def _model_pouch(self, index):
        """Return the pouch that the model simulates for actuator ``index`` (a model_pouch)."""
        return _model_pouch(self._stack(index), self._electrodes[index])

    def _stack(self, index):
        """Return actuator ``index``'s PouchStack."""
        return PouchStack(self._actuators[index], int(self.units_in_series[index]))

    def _model_voltages(self):
        """Return the voltages, V, on the model's pouches: a sensing strip's scaled in."""
        voltages = self._voltages.copy()
        for index in self._paired:
            voltages[index] = self._electrodes[index].model_voltage(
                float(self._voltages[index]), self._pairs[index].pouch_voltage)
        return voltages

    def set_actuator(self, actuator, reset, index=0):
        """Change actuator ``index``'s parameters; ``reset`` puts it back at rest."""
        self._actuators[index] = actuator
        self.simulator.set_actuator(index, self._model_pouch(index), reset=reset,
                                    voltage=float(self._model_voltages()[index]))
        self._replace_pair(index, reset)
        terms = ChainTerms.of(actuator)
        if reset or terms != self._chains[index].terms:
            self._chains[index] = SensorChain(terms)
            self._chained = _indices(self._chains, _changes_stroke)

    def set_units_in_series(self, index, units):
        """Stack ``units`` pouches (a whole number >= 1) for actuator ``index``."""
        self.units_in_series[index] = _check_units(units)
        self.simulator.set_actuator(index, self._model_pouch(index), reset=False,
                                    voltage=float(self._model_voltages()[index]))
        self._replace_pair(index, False)

    def _replace_pair(self, index, reset):
        """Rebuild actuator ``index``'s SensingPair for its parameters (its charge kept)."""
        old, self._pairs[index] = self._pairs[index], _sensing_pair(self._stack(index),
                                                                  self._electrodes[index])
        if old is not None and not reset:
            _carry_charge(old, self._pairs[index])

    def read(self, time):
        """Advance the model under the held voltage to ``time`` and sample the first actuator."""
        return self.read_all(time).reading(0)

    def read_all(self, time):
        """Advance the model under the held voltages to ``time`` and sample every actuator."""
        self._passed = tuple(self._pass_over(time))
        elapsed = time - self._origin - self.simulator.time
        state = (self.simulator.advance(elapsed, self._model_voltages()) if elapsed > 0.0
                 else self.simulator.state())
        return self._sample(state, self._nan)

    def unread(self):
        """Return the Readings that the last read passed over, oldest first, at their time."""
        return self._passed

    def reads_through(self):
        """Whether every stroke is the model's and no current is monitored (an ideal source)."""
        return not (self._chained or self._measured or self._paired or self._monitored
                    or np.isfinite(self.simulator.electrical()[1]).any())

    def read_through(self, times):
        """Advance the model under the held voltages through ``times``: ReadingsThrough."""
        self._passed = ()
        strokes, velocities = self.simulator.advance_through(
            np.asarray(times, dtype=float) - self._origin, self._model_voltages())
        return ReadingsThrough(stroke=(self.units_in_series[:, None] * strokes).T,
                               velocity=(self.units_in_series[:, None] * velocities).T)

    def _pass_over(self, time):
        """Yield the samples, one period apart, that a read at ``time`` (s) passes over."""
        period = self.sample_period
        if period is None:
            return
        passed = min(round((time - self._origin - self.simulator.time) / period) - 1, MAX_PASSED)
        if passed < 1 or not np.isfinite(self.simulator.electrical()[1]).any():
            return
        for _ in range(passed):
            state = self.simulator.advance(period, self._model_voltages())
            yield self._sample(state, np.full(len(self._actuators), self._origin + state.time))

    def _sample(self, state, times):
        """Return the Readings of the model's ``state``, through the sensors and the monitors."""
        strokes = self.units_in_series * state.stroke
        now = self._origin + state.time
        for index in self._chained:
            strokes[index] = self._chains[index].report(now, float(strokes[index]))
        for index in self._measured:
            strokes[index] = self._sensors[index].measure(float(strokes[index]))
        current = self.units_in_series * self.simulator.electrical()[1]
        for index in self._paired:
            current[index] = self._pairs[index].step(
                now, float(state.stroke[index]) / self._actuators[index].rest_length)
        for index in self._monitored:
            if math.isfinite(current[index]):
                current[index] = self._monitors[index].measure(float(current[index]),
                                                               state.time)
        return Readings(stroke=strokes, velocity=self.units_in_series * state.velocity,
                        voltage=self._nan, current=current, time=times)

    def apply(self, voltage):
        """Hold ``voltage`` (V) on the first actuator until the next one."""
        self._voltages[0] = voltage

    def deactivate(self):
        """Hold 0 V on every actuator and sensing pair."""
        self._voltages[:] = 0.0
        self.apply_sensing(np.zeros(len(self._pairs)))

    @property
    def sensing_voltages(self):
        """Each actuator's sensing pair's held voltage, V (0 without one), a list."""
        return [0.0 if pair is None else pair.voltage for pair in self._pairs]

    def apply_sensing(self, voltages):
        """Hold voltages[i] (V) on actuator i's sensing pair (BackendError: it has none)."""
        for index, (pair, voltage) in enumerate(zip(self._pairs, voltages)):
            if pair is not None:
                pair.apply(voltage)
            elif voltage:
                raise BackendError(f'actuator {index} has no sensing electrode pair')

    def apply_all(self, voltages):
        """Hold voltages[i] (V) on actuator i until the next ones."""
        self._voltages[:] = voltages

    def reset(self, index=None):
        """Put the pouches (of actuator ``index`` only, if given) at rest, unzipped, at 0 V."""
        if index is None:
            self._origin += self.simulator.time
            self.simulator.reset()
            self._voltages[:] = 0.0
            for chain in self._chains:
                chain.reset()
            for pair in self._pairs:
                if pair is not None:
                    pair.reset()
        else:
            self.simulator.reset(index)
            self._voltages[index] = 0.0
            self._chains[index].reset()
            if self._pairs[index] is not None:
                self._pairs[index].reset()


def _model_pouch(stack, electrode):
    """Return the pouch that the model simulates for a PouchStack with ``electrode`` (or None)."""
    model = stack.model_pouch
    return model if electrode is None else electrode.drive_model(model)


def _sensing_pair(stack, electrode):
    """Return the SensingPair of a PouchStack with ``electrode`` (None without one)."""
    return None if electrode is None else SensingPair(electrode, stack)


def _each(value, count):
    """Return ``value`` if it is a list or tuple (one per actuator), else ``count`` of it."""
    return value if isinstance(value, (list, tuple)) else [value] * count


def _carry_charge(old, new):
    """Give the SensingPair ``new`` the charge, voltages and time of ``old``."""
    new.charge, new.voltage, new.time = old.charge, old.voltage, old.time
    new.pouch_voltage = old.pouch_voltage


def _indices(items, selected):
    """Return the indices of the ``items`` that ``selected(item)`` is true of."""
    return [index for index, item in enumerate(items) if selected(item)]


def _changes_stroke(chain):
    """Whether a SensorChain reports a stroke other than the actuator's."""
    return not chain.terms.off


def _check_units(units):
    return UNITS_IN_SERIES.check('units_in_series', units)


def simulated_sensors(plant):
    """Return each joint's StrokeSensor of the plant's settings, seeded seed, seed + 1, ..."""
    sensor = plant.stroke_sensor
    return [StrokeSensor(sensor.noise_stddev, sensor.quantization, sensor.seed + index)
            for index in range(len(plant.joints))]


def simulated_monitors(plant):
    """
    Return each joint's CurrentMonitor of the plant's settings.

    Noise, offset, full scale (inf: none) and bandwidth (0: none) are the
    joint's own; the noise is seeded by (seed, the joint's index), apart
    from the stroke sensors'.
    """
    return [CurrentMonitor(joint.monitor.noise, joint.monitor.offset, joint.monitor.full_scale,
                           (plant.stroke_sensor.seed, index), joint.monitor.bandwidth)
            for index, joint in enumerate(plant.joints)]
