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
The reference integrator of the tests and benchmarks: the original LSODA stepper.

hasel_ros.model.simulator once stepped the model with LSODA (scipy.integrate.ode),
restarted at every change of Phi^2; that code is kept here, at a tight
tolerance, to check the compiled integrator (hasel_ros.model.integrator) against.
Not part of the package.
"""

import numpy as np
from scipy.integrate import solve_ivp

from hasel_ros.model import dynamics, geometry
from hasel_ros.model.actuator import LIQUID_PERMITTIVITY, REGULATION_BAND
from hasel_ros.model.simulator import ActuatorState

REFERENCE_RTOL = 1e-10
"""Relative tolerance of the reference (hasel_ros.model.prediction's)."""

_LOW = geometry.ALPHA_UNZIPPED
_HIGH = geometry.ALPHA_ZIPPED
_EVAL_LOW = 0.5 * _LOW
_EVAL_HIGH = _HIGH + 0.5


class LsodaSimulator:
    """
    The reference: the model stepped sample by sample with LSODA (scipy solve_ivp).

    Starts at rest, unzipped, at time 0.  ``advance(dt, voltage)`` holds the
    voltage (V, either sign) over the next ``dt`` seconds and returns the state
    at the end.  Every sample is a fresh LSODA solve, with the impacts on the
    stops located as events (also one that the solution grazes within a step);
    there the shell rests until the static force pulls it away.
    """

    def __init__(self, actuator, rtol=REFERENCE_RTOL):
        """Create a simulator of ``actuator`` (hasel_ros.model.actuator.Actuator), at rest."""
        self._actuator = actuator
        self._rtol = rtol
        self._atol = [1e-2 * rtol, rtol]
        self._time = 0.0
        self._alpha = _LOW
        self._alpha_rate = 0.0
        self._coefficients = actuator.coefficients(0.0)
        self._contact = _LOW
        self._stiffness = actuator.stiffness / actuator.load_mass

    def state(self):
        """Return the present state as an ActuatorState."""
        x1, _, _ = geometry.derivatives(self._alpha)
        length = self._actuator.length
        return ActuatorState(time=self._time, alpha=self._alpha, alpha_rate=self._alpha_rate,
                             stroke=length * float(geometry.stroke(self._alpha)),
                             velocity=length * x1 * self._alpha_rate,
                             strain=float(geometry.strain(self._alpha)))

    def advance(self, dt, voltage):
        """Hold ``voltage`` (V) for ``dt`` (s, > 0) and return the state at the end."""
        self._coefficients = self._actuator.coefficients(voltage)
        target = self._time + dt
        while self._time < target:
            if self._contact is not None:
                if self._pressed_into_contact():
                    self._time = target
                    break
                self._contact = None
            self._integrate_to(target)
        return self.state()

    def _pressed_into_contact(self):
        force = static_force(self._contact, self._coefficients, self._stiffness)
        return force <= 0.0 if self._contact == _LOW else force >= 0.0

    def _rhs(self, _t, y):
        alpha = min(max(y[0], _EVAL_LOW), _EVAL_HIGH)
        return [y[1], elastic_acceleration(alpha, y[1], self._coefficients, self._stiffness)]

    def _integrate_to(self, target):
        """Integrate to ``target``, or to the first impact on a stop before it."""
        def hits_low(_t, y):
            return y[0] - _LOW

        def hits_high(_t, y):
            return y[0] - _HIGH

        hits_low.terminal = hits_high.terminal = True
        hits_low.direction, hits_high.direction = -1.0, 1.0
        solution = solve_ivp(self._rhs, (self._time, target), [self._alpha, self._alpha_rate],
                             method='LSODA', rtol=self._rtol, atol=self._atol,
                             events=(hits_low, hits_high))
        if solution.status == -1:
            raise RuntimeError(f'LSODA failed at t = {self._time:.6g} s: {solution.message}')
        if solution.status == 1:
            low_hit = len(solution.t_events[0]) > 0
            self._time = float(solution.t_events[0 if low_hit else 1][0])
            self._contact = _LOW if low_hit else _HIGH
            self._alpha, self._alpha_rate = self._contact, 0.0
        else:
            self._time = target
            self._alpha, self._alpha_rate = (float(v) for v in solution.y[:, -1])


def reference_strokes(actuator, times, voltages, rtol=REFERENCE_RTOL):
    """Return (stroke m, velocity m/s) at ``times`` (s) under ``voltages`` (V, zero-order hold)."""
    simulator = LsodaSimulator(actuator, rtol=rtol)
    stroke = np.zeros(len(times))
    velocity = np.zeros(len(times))
    for k in range(len(times) - 1):
        state = simulator.advance(times[k + 1] - times[k], voltages[k])
        stroke[k + 1], velocity[k + 1] = state.stroke, state.velocity
    return stroke, velocity


def static_force(alpha, coefficients, stiffness=0.0):
    """
    Return the generalized static force (k_e Z' - k_g X' - k_s X X') / X'^2 at rest, rad/s^2.

    Its sign tells whether a shell resting against a stop is pushed into the
    stop or pulled away from it; ``stiffness`` is k_s = stiffness / M, 1/s^2.
    """
    x1, _, z1 = geometry.derivatives(alpha)
    stroke = float(geometry.stroke(alpha))
    return (coefficients.electrostatic * z1 - coefficients.gravity * x1
            - stiffness * stroke * x1) / (x1 * x1)


def elastic_acceleration(alpha, rate, coefficients, stiffness):
    """Return alpha'' (rad/s^2) of the paper's equation plus the restoring force k_s X X'."""
    x1, _, _ = geometry.derivatives(alpha)
    return (dynamics.acceleration(alpha, rate, coefficients)
            - stiffness * float(geometry.stroke(alpha)) / x1)


def capacitance(actuator, alpha):
    """
    One pouch's capacitance, F, by doc/model.md's formula written out anew here.

    Zipped: eps0 eps_r w z / (2 h); unzipped: the films and the liquid in
    series over the liquid's wedge, eps0 eps_l w / (2 sin a) ln(1 + ...).
    """
    eps0 = dynamics.VACUUM_PERMITTIVITY
    w, length, h = actuator.width, actuator.length, actuator.film_thickness
    eps_r, eps_l = actuator.relative_permittivity, LIQUID_PERMITTIVITY
    zipped = float(geometry.zipped_length(alpha)) * length
    open_length = (0.5 - float(geometry.zipped_length(alpha))) * length
    sin_a = np.sin(alpha)
    fringe = (eps0 * eps_l * w / (2.0 * sin_a)
              * np.log(1.0 + open_length * sin_a * eps_r / (h * eps_l)))
    return eps0 * eps_r * w * zipped / (2.0 * h) + fringe


class ChargedLsodaSimulator:
    """
    The reference of the charged model: (alpha, alpha', Q) with LSODA, sample by sample.

    (Radau over a sample whose event LSODA's interpolant cannot locate.)

    The amplifier's voltage drives the pouch's charge through the series
    resistance, clipped to the current limit, drained by the leakage; the
    force acts under Q / C(alpha).  On a stop the charge goes on alone, until
    the force pulls the shell away (located as an event).
    """

    def __init__(self, actuator, rtol=REFERENCE_RTOL):
        """Create the simulator of a charging ``actuator`` (one pouch), at rest, uncharged."""
        self._actuator = actuator
        self._rtol = rtol
        self._time, self._alpha, self._rate, self._charge = 0.0, _LOW, 0.0, 0.0
        self._contact = _LOW
        self._unit = actuator.coefficients(1.0)
        self._stiffness = actuator.stiffness / actuator.load_mass
        resistance = actuator.series_resistance or REGULATION_BAND / actuator.current_limit
        self._conductance = 1.0 / resistance
        self._limit = actuator.current_limit or np.inf
        self._leak = 1.0 / actuator.leakage_resistance if actuator.leakage_resistance else 0.0
        self._atol = [1e-2 * rtol, rtol, 1e-3 * rtol * actuator.zipped_capacitance]

    def _coefficients(self, alpha, charge):
        pouch = charge / capacitance(self._actuator, alpha)
        return dynamics.Coefficients(self._unit.gravity, self._unit.electrostatic * pouch ** 2,
                                     self._unit.viscous)

    def _charge_rate(self, alpha, charge, voltage):
        pouch = charge / capacitance(self._actuator, alpha)
        current = np.clip(self._conductance * (voltage - pouch), -self._limit, self._limit)
        return current - self._leak * pouch

    def _force(self, charge):
        return static_force(self._contact, self._coefficients(self._contact, charge),
                            self._stiffness)

    def _rhs(self, _t, y, voltage):
        alpha = min(max(y[0], _EVAL_LOW), _EVAL_HIGH)
        if self._contact is not None:
            return [0.0, 0.0, self._charge_rate(alpha, y[2], voltage)]
        return [y[1], elastic_acceleration(alpha, y[1], self._coefficients(alpha, y[2]),
                                           self._stiffness),
                self._charge_rate(alpha, y[2], voltage)]

    def advance(self, dt, voltage):
        """Hold ``voltage`` (V) for ``dt`` (s) and return (stroke m, velocity m/s)."""
        target = self._time + dt
        while self._time < target:
            if self._contact is not None:
                force = self._force(self._charge)
                if (force > 0.0) if self._contact == _LOW else (force < 0.0):
                    self._contact = None
            self._integrate_to(target, voltage)
        x1, _, _ = geometry.derivatives(self._alpha)
        length = self._actuator.length
        return length * float(geometry.stroke(self._alpha)), length * x1 * self._rate

    def _integrate_to(self, target, voltage):
        # The stops' events lie 1e-12 rad beyond them: released exactly where the
        # force vanishes, the shell would otherwise meet the stop again at once.
        def hits_low(_t, y, _v):
            return y[0] - _LOW + 1e-12 if self._contact is None else 1.0

        def hits_high(_t, y, _v):
            return y[0] - _HIGH - 1e-12 if self._contact is None else -1.0

        def releases(_t, y, _v):
            return self._force(y[2]) if self._contact is not None else 1.0

        hits_low.terminal = hits_high.terminal = releases.terminal = True
        hits_low.direction, hits_high.direction = -1.0, 1.0
        releases.direction = 1.0 if self._contact == _LOW else -1.0
        start = [self._alpha, self._rate, self._charge]
        try:
            solution = solve_ivp(self._rhs, (self._time, target), start, method='LSODA',
                                 rtol=self._rtol, atol=self._atol, args=(voltage,),
                                 events=(hits_low, hits_high, releases))
        except ValueError:
            # LSODA's dense output can miss its own step's sign change of an event
            # by a rounding error; Radau's interpolant passes through its steps.
            solution = solve_ivp(self._rhs, (self._time, target), start, method='Radau',
                                 rtol=self._rtol, atol=self._atol, args=(voltage,),
                                 events=(hits_low, hits_high, releases))
        if solution.status == -1:
            raise RuntimeError(f'LSODA failed at t = {self._time:.6g} s: {solution.message}')
        if solution.status == 1:
            which = next(i for i, times in enumerate(solution.t_events) if len(times))
            self._time = float(solution.t_events[which][0])
            self._charge = float(solution.y_events[which][0][2])
            if which == 2:
                self._contact = None
            else:
                self._contact = _LOW if which == 0 else _HIGH
                self._alpha, self._rate = self._contact, 0.0
        else:
            self._time = target
            self._alpha, self._rate, self._charge = (float(v) for v in solution.y[:, -1])


def charged_reference_strokes(actuator, times, voltages, rtol=REFERENCE_RTOL):
    """reference_strokes() of the charged model: (stroke m, velocity m/s) at ``times``."""
    simulator = ChargedLsodaSimulator(actuator, rtol=rtol)
    stroke = np.zeros(len(times))
    velocity = np.zeros(len(times))
    for k in range(len(times) - 1):
        stroke[k + 1], velocity[k + 1] = simulator.advance(times[k + 1] - times[k], voltages[k])
    return stroke, velocity


def mechanical_energy(stroke, velocity, load_mass, gravity):
    """
    Return the kinetic plus potential energy of the load, J (zero at rest, unzipped).

    ``stroke`` m (positive = contraction, which lifts the load) and
    ``velocity`` m/s, floats or numpy arrays; ``load_mass`` kg, ``gravity`` m/s^2.
    """
    return 0.5 * load_mass * velocity * velocity + load_mass * gravity * stroke
