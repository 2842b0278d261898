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
Time integration of the actuator model under any voltage history.

ActuatorSimulator advances the model one sample at a time under a voltage
held over the sample (zero-order hold), which is what a real-time node needs;
simulate() runs the same integrator over a whole sampled voltage history in
one compiled loop, with the same results.  The method is
hasel_ros.model.integrator's (RODAS4 with the analytic Jacobian, its step size
carried across samples, so a new voltage at every sample costs no restart),
with inelastic stops at alpha0 (unzipped) and pi/2 (zipped): the impact
instant is located and the shell rests until the static force pulls it away.
Many actuators at once: hasel_ros.model.ensemble.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from hasel_ros.model import integrator

FIRST_STEP = 1e-3
"""First trial step after a reset, in units of tau_i."""


_SAMPLE_FIELDS = integrator.STATE_STRAIN + 1
# The state array starts with the fields of an ActuatorState, in order.


class SimulationError(RuntimeError):
    """The integrator failed to advance the model."""


class ActuatorState(NamedTuple):
    """
    The actuator's state at one instant (for hasel_ros.model.ensemble, each field an array).

    Fields: time (s since the start of the simulation), alpha (half-angle of
    the liquid-filled arcs, rad), alpha_rate (d alpha / dt, rad/s), stroke
    (contraction x = l0 - lambda, m), velocity (dx/dt, m/s, positive =
    contracting), strain (x / l0).
    """

    time: float
    alpha: float
    alpha_rate: float
    stroke: float
    velocity: float
    strain: float


class ActuatorSimulator:
    """
    The actuator model, advanced one sample at a time.

    Starts at rest, unzipped, at time 0.  ``advance(dt, voltage)`` holds the
    voltage (V, either sign) over the next ``dt`` seconds and returns the state
    at the end.
    """

    def __init__(self, actuator, rtol=integrator.RTOL):
        """Create a simulator of ``actuator`` (hasel_ros.model.actuator.Actuator)."""
        self._rtol = rtol
        self.set_actuator(actuator)

    @property
    def actuator(self):
        """The simulated actuator's parameters."""
        return self._actuator

    def reset(self):
        """Return to rest (unzipped, zero velocity, 0 V) at time 0."""
        self._state = integrator.rest_state(FIRST_STEP * self._actuator.tau_inertial)
        self._sample = self._sample_now()

    def set_actuator(self, actuator, reset=True):
        """
        Change the parameters; with ``reset`` the actuator returns to rest.

        Without reset the motion goes on from the present state (meant for a
        new load mass, which leaves the geometry as it is).
        """
        self._actuator = actuator
        self._params = integrator.parameters(actuator, self._rtol)
        if reset:
            self.reset()
        else:
            self._sample = self._sample_now()

    @property
    def time(self):
        """Simulated time, s."""
        return self._sample.time

    def state(self):
        """Return the present state as an ActuatorState."""
        return self._sample

    def electrical(self):
        """
        Return (voltage V, current A): the pouch's voltage and the amplifier's current into it.

        The current at the end of the last advance(), under its voltage; both
        NaN for an ideal source (no series resistance, no current limit).
        """
        return (float(self._state[integrator.STATE_VOLTAGE]),
                float(self._state[integrator.STATE_CURRENT]))

    def advance(self, dt, voltage):
        """Hold ``voltage`` (V) for ``dt`` (s, > 0) and return the state at the end."""
        dt, voltage = float(dt), float(voltage)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'time step must be finite and positive, got {dt!r} s')
        if not math.isfinite(voltage):
            raise ValueError(f'voltage must be finite, got {voltage!r} V')
        if integrator.advance_sample(self._state, self._params, dt, voltage):
            raise SimulationError(f'integrator failed after t = {self._sample.time:.6g} s')
        self._sample = ActuatorState._make(self._state.tolist()[:_SAMPLE_FIELDS])
        return self._sample

    def _sample_now(self):
        integrator.update_outputs(self._state, self._params)
        return ActuatorState._make(self._state.tolist()[:_SAMPLE_FIELDS])


@dataclass(frozen=True)
class Trajectory:
    """A sampled simulation; every field is a numpy array, one entry per sample."""

    time: np.ndarray
    """s."""

    voltage: np.ndarray
    """V applied from this sample to the next (zero-order hold)."""

    stroke: np.ndarray
    """m."""

    velocity: np.ndarray
    """m/s."""

    strain: np.ndarray
    """dimensionless."""

    current: np.ndarray = None
    """A into the pouch at each sample, before its voltage acts (None: not simulated)."""


def check_history(times, voltages):
    """
    Return ``times`` (s) and ``voltages`` (V) as float arrays, checked.

    ``times`` must be 1-D, finite and strictly increasing; ``voltages`` finite,
    with the length of ``times`` along its last axis.
    """
    times = np.ascontiguousarray(times, dtype=float)
    voltages = np.ascontiguousarray(voltages, dtype=float)
    if times.ndim != 1 or voltages.shape[-1:] != times.shape or times.size < 1:
        raise ValueError('times and voltages must be 1-D arrays of the same, non-zero length')
    if np.any(np.diff(times) <= 0.0) or not np.all(np.isfinite(times)):
        raise ValueError('times must be finite and strictly increasing')
    if not np.all(np.isfinite(voltages)):
        raise ValueError('voltages must be finite')
    return times, voltages


def simulate(actuator, times, voltages, rtol=integrator.RTOL, current=False):
    """
    Simulate ``actuator`` from rest at ``times[0]``, holding ``voltages[k]`` over [t_k, t_k+1).

    ``times`` (s) must strictly increase; returns a Trajectory sampled at
    ``times``, equal to stepping an ActuatorSimulator through the same samples.
    With ``current`` (a charging model only) its ``current`` too, from the same
    steps taken in Python: about 2 us a sample, twice the compiled loop's.
    """
    times, voltages = check_history(times, voltages)
    if voltages.ndim != 1:
        raise ValueError('times and voltages must be 1-D arrays of the same, non-zero length')
    if current and not actuator.charging:
        raise ValueError('an ideal source has no current to simulate: series_resistance or '
                         'current_limit must be > 0')
    state = integrator.rest_state(FIRST_STEP * actuator.tau_inertial)
    params = integrator.parameters(actuator, rtol)
    outputs = np.empty((4 if current else 3, times.size))
    if current:
        failed = _run_with_current(state, params, times, voltages, outputs)
    else:
        failed = integrator.run_history(state, params, times, voltages, *outputs)
    if failed >= 0:
        raise SimulationError(f'integrator failed after t = {times[failed]:.6g} s')
    return Trajectory(times, voltages, *outputs)


_CURRENT_OUTPUTS = np.array([integrator.STATE_STROKE, integrator.STATE_VELOCITY,
                             integrator.STATE_STRAIN, integrator.STATE_CURRENT])


def _run_with_current(state, params, times, voltages, outputs):
    """integrator.run_history() with the current: rows stroke, velocity, strain, current."""
    integrator.update_outputs(state, params)
    for k in range(times.size):
        if k > 0 and integrator.advance_sample(state, params, times[k] - times[k - 1],
                                               voltages[k - 1]) != integrator.OK:
            return k - 1
        outputs[:, k] = state[_CURRENT_OUTPUTS]
    return -1
