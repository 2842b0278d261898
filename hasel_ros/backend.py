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
Actuator backends behind the plant node: what it applies and what it reads.

A backend holds the voltage it was last given and reports the stroke at a
sample time.  The plant's safety layer (hasel_ros.safety) sits in front of
every backend, so no backend ever sees a refused or unclamped command.
"""

import abc
from dataclasses import dataclass

from hasel_ros.sensor import StrokeSensor
from hasel_ros.simulator import ActuatorSimulator


@dataclass(frozen=True)
class Reading:
    """One sample of the actuator."""

    stroke: float
    """Contraction of the whole stack as the sensor reports it, m."""

    velocity: float
    """d stroke / dt, m/s."""


class Backend(abc.ABC):
    """An actuator that the plant node drives."""

    @abc.abstractmethod
    def read(self, time):
        """Return the Reading at ``time`` (s since the backend started, non-decreasing)."""

    @abc.abstractmethod
    def apply(self, voltage):
        """Hold ``voltage`` (V, already through the safety layer) from now on."""

    @abc.abstractmethod
    def reset(self):
        """Bring the actuator back to rest at 0 V."""

    def close(self):
        """Leave the actuator at 0 V; the backend is not used afterwards."""
        self.apply(0.0)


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
