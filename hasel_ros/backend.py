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
- ``read(time)`` and ``apply(voltage)``: one sample, then the voltage to hold;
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

from hasel_ros import integrator
from hasel_ros.sensor import StrokeSensor
from hasel_ros.simulator import ActuatorSimulator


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


@dataclass(frozen=True)
class Reading:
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


class Backend(abc.ABC):
    """An actuator that the plant node drives."""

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

    @abc.abstractmethod
    def reset(self):
        """Bring the actuator back to rest at 0 V."""


class SimulatedBackend(Backend):
    """The model of hasel_ros.simulator, for a stack of identical pouches under one load."""

    def __init__(self, actuator, units_in_series=1, sensor=None):
        """``units_in_series`` pouches share the load, so the strokes add up."""
        if int(units_in_series) != units_in_series or units_in_series < 1:
            raise ValueError(f'units_in_series must be a whole number >= 1, got '
                             f'{units_in_series!r}')
        self.units_in_series = int(units_in_series)
        self.sensor = sensor or StrokeSensor()
        self.simulator = ActuatorSimulator(actuator)
        self._voltage = 0.0
        self._origin = 0.0

    @property
    def actuator(self):
        """The simulated pouch's parameters."""
        return self.simulator.actuator

    def configure(self):
        """Compile (or load) the model's integrator now, not at the first sample; identify it."""
        integrator.warm_up()
        return DeviceInfo(name='simulated Peano-HASEL (hasel_ros.simulator)',
                          max_voltage=math.inf)

    def set_actuator(self, actuator, reset):
        """Change the parameters; ``reset`` puts the actuator back at rest."""
        if reset:
            self._origin += self.simulator.time
        self.simulator.set_actuator(actuator, reset=reset)

    def read(self, time):
        """Advance the model under the held voltage to ``time`` and sample it."""
        elapsed = time - self._origin - self.simulator.time
        state = (self.simulator.advance(elapsed, self._voltage) if elapsed > 0.0
                 else self.simulator.state())
        units = self.units_in_series
        return Reading(stroke=self.sensor.measure(units * state.stroke),
                       velocity=units * state.velocity)

    def apply(self, voltage):
        """Hold ``voltage`` (V) until the next one."""
        self._voltage = voltage

    def reset(self):
        """Put the pouches back at rest, unzipped, at 0 V."""
        self._origin += self.simulator.time
        self.simulator.reset()
        self._voltage = 0.0
