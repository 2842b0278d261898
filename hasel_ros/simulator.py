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
simulate() runs it over a whole sampled voltage history.

The integrator is LSODA (scipy.integrate.ode), which switches between a
non-stiff Adams method for the ringing inertial regime and BDF for the stiff
viscous regime, and keeps its state from one sample to the next.  It is
restarted only when Phi^2 changes (a polarity reversal alone does not change
the force) and at the inelastic stops alpha0 (unzipped) and pi/2 (zipped),
where the impact instant is located with an event and the shell rests until
the static force pulls it away.
"""

from dataclasses import dataclass
import math

import numpy as np
from scipy.integrate import ode, solve_ivp

from hasel_ros import dynamics, geometry

_LOW = geometry.ALPHA_UNZIPPED
_HIGH = geometry.ALPHA_ZIPPED
# Trial states of the integrator may leave [alpha0, pi/2] within a step; the
# geometry is evaluated inside this wider, well-defined interval meanwhile.
_EVAL_LOW = 0.5 * _LOW
_EVAL_HIGH = _HIGH + 0.5


class SimulationError(RuntimeError):
    """The integrator failed to advance the model."""


@dataclass(frozen=True)
class Sample:
    """The actuator's state at one instant."""

    time: float
    """s since the start of the simulation."""

    alpha: float
    """Half-angle of the liquid-filled arcs, rad."""

    alpha_rate: float
    """d alpha / dt, rad/s."""

    stroke: float
    """Contraction x = l0 - lambda, m."""

    velocity: float
    """dx/dt, m/s (positive = contracting)."""

    strain: float
    """x / l0, dimensionless."""


class ActuatorSimulator:
    """
    The actuator model, advanced one sample at a time.

    Starts at rest, unzipped, at time 0.  ``advance(dt, voltage)`` holds the
    voltage (V, either sign) over the next ``dt`` seconds and returns the state
    at the end.
    """

    def __init__(self, actuator, rtol=1e-8):
        """Create a simulator of ``actuator`` (hasel_ros.actuator.Actuator)."""
        self._actuator = actuator
        self._rtol = rtol
        self._atol = [1e-10, 1e-8]
        self.reset()

    @property
    def actuator(self):
        """The simulated actuator's parameters."""
        return self._actuator

    def reset(self):
        """Return to rest (unzipped, zero velocity, 0 V) at time 0."""
        self._time = 0.0
        self._alpha = _LOW
        self._alpha_rate = 0.0
        self._squared_voltage = 0.0
        self._coefficients = self._actuator.coefficients(0.0)
        self._contact = _LOW
        self._solver = None

    def set_actuator(self, actuator, reset=True):
        """
        Change the parameters; with ``reset`` the actuator returns to rest.

        Without reset the motion goes on from the present state (meant for a
        new load mass, which leaves the geometry as it is).
        """
        self._actuator = actuator
        if reset:
            self.reset()
        else:
            self._coefficients = actuator.coefficients(math.sqrt(self._squared_voltage))
            self._solver = None

    @property
    def time(self):
        """Simulated time, s."""
        return self._time

    def state(self):
        """Return the present state as a Sample."""
        x1, _, _ = geometry.derivatives(self._alpha)
        length = self._actuator.length
        return Sample(time=self._time, alpha=self._alpha, alpha_rate=self._alpha_rate,
                      stroke=length * float(geometry.stroke(self._alpha)),
                      velocity=length * x1 * self._alpha_rate,
                      strain=float(geometry.strain(self._alpha)))

    def advance(self, dt, voltage):
        """Hold ``voltage`` (V) for ``dt`` (s, > 0) and return the state at the end."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'time step must be finite and positive, got {dt!r} s')
        if not math.isfinite(voltage):
            raise ValueError(f'voltage must be finite, got {voltage!r} V')
        squared = voltage * voltage
        if squared != self._squared_voltage:
            self._squared_voltage = squared
            self._coefficients = self._actuator.coefficients(voltage)
            self._solver = None
        target = self._time + dt
        while self._time < target:
            if self._contact is not None:
                if self._pressed_into_contact():
                    self._time = target
                    break
                self._contact = None
                self._solver = None
            self._integrate_to(target)
        return self.state()

    def _pressed_into_contact(self):
        force = dynamics.static_force(self._contact, self._coefficients)
        return force <= 0.0 if self._contact == _LOW else force >= 0.0

    def _rhs(self, _t, y):
        alpha = min(max(y[0], _EVAL_LOW), _EVAL_HIGH)
        return [y[1], dynamics.acceleration(alpha, y[1], self._coefficients)]

    def _integrate_to(self, target):
        if self._solver is None:
            self._solver = ode(self._rhs).set_integrator(
                'lsoda', rtol=self._rtol, atol=self._atol, nsteps=1_000_000)
            self._solver.set_initial_value([self._alpha, self._alpha_rate], self._time)
        alpha, alpha_rate = self._solver.integrate(target)
        if not self._solver.successful():
            raise SimulationError(
                f'integrator failed at t = {self._time:.6g} s '
                f'(LSODA status {self._solver.get_return_code()})')
        if _LOW <= alpha <= _HIGH:
            self._time, self._alpha, self._alpha_rate = target, alpha, alpha_rate
        else:
            self._stop_at_contact(target)

    def _stop_at_contact(self, target):
        """Find where the shell hit a stop before ``target`` and rest it there."""
        def hits_low(_t, y):
            return y[0] - _LOW

        def hits_high(_t, y):
            return y[0] - _HIGH

        hits_low.terminal = hits_high.terminal = True
        hits_low.direction, hits_high.direction = -1.0, 1.0
        located = solve_ivp(self._rhs, (self._time, target), [self._alpha, self._alpha_rate],
                            method='LSODA', rtol=self._rtol, atol=self._atol,
                            events=(hits_low, hits_high))
        if located.status == 1:
            low_hit = len(located.t_events[0]) > 0
            self._time = float(located.t_events[0 if low_hit else 1][0])
            self._contact = _LOW if low_hit else _HIGH
        else:
            # The reference pass stayed inside: the first pass overshot by a
            # rounding error.  Rest on the nearer stop at the target time.
            self._time = target
            self._contact = _LOW if located.y[0, -1] < 0.5 * (_LOW + _HIGH) else _HIGH
        self._alpha = self._contact
        self._alpha_rate = 0.0
        self._solver = None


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


def simulate(actuator, times, voltages, rtol=1e-8):
    """
    Simulate ``actuator`` from rest at ``times[0]``, holding ``voltages[k]`` over [t_k, t_k+1).

    ``times`` (s) must strictly increase; returns a Trajectory sampled at
    ``times``.
    """
    times = np.asarray(times, dtype=float)
    voltages = np.asarray(voltages, dtype=float)
    if times.ndim != 1 or times.shape != voltages.shape or times.size < 1:
        raise ValueError('times and voltages must be 1-D arrays of the same, non-zero length')
    if np.any(np.diff(times) <= 0.0) or not np.all(np.isfinite(times)):
        raise ValueError('times must be finite and strictly increasing')
    if not np.all(np.isfinite(voltages)):
        raise ValueError('voltages must be finite')
    simulator = ActuatorSimulator(actuator, rtol=rtol)
    count = times.size
    stroke = np.empty(count)
    velocity = np.empty(count)
    strain = np.empty(count)
    state = simulator.state()
    for k in range(count):
        stroke[k], velocity[k], strain[k] = state.stroke, state.velocity, state.strain
        if k + 1 < count:
            state = simulator.advance(times[k + 1] - times[k], voltages[k])
    return Trajectory(time=times, voltage=voltages, stroke=stroke, velocity=velocity,
                      strain=strain)
