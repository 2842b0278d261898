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
The model inverted: the voltage under which the actuator follows a planned motion.

The model is differentially flat in the shell's half-angle alpha: for a
motion (alpha rad, alpha' rad/s, alpha'' rad/s^2) the equation of motion
(doc/model.md) solved for the electrostatic term gives the dimensionless
voltage phi (hasel_ros.model.actuator.Actuator.phi) that produces it,
``model_phi``.  Its static part is the model's own equilibrium,
``Actuator.holding_phi`` (load, stiffness, leakage), so each static term of
the model reaches the feedforward; the rate constants k_g, k_v are
``Actuator.coefficients``'.  A ``Move`` is a quintic of alpha in time,
``fastest_move`` the shortest one whose phi stays within the headroom, and
``ChargingLead`` the voltage beyond the pouch's that a series resistance R
needs to charge the pouch as the feedforward moves.
"""

from bisect import bisect_right
from dataclasses import dataclass
import functools
import math

import numpy as np

from hasel_ros.model import geometry

LOW_HEADROOM = 0.3
"""A move's phi_ref stays above this fraction of the smaller end point's phi."""

HIGH_HEADROOM = 0.8
"""A move's phi_ref stays below this fraction of phi(max_voltage)."""

MOVE_CHECK_POINTS = 24
"""Points of a move at which its phi_ref is checked against the headroom."""

SLOPE_STEP = 1e-6
"""rad, the half-step of the central difference of holding_phi in alpha."""


@functools.lru_cache(maxsize=1)
def shape_table():
    """Return alpha (rad) and x', x'', z', s(alpha) on a fine grid over [alpha0, pi/2]."""
    alpha = np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, 2001)
    x1, x2, z1 = np.array([geometry.derivatives(a) for a in alpha]).T
    return alpha, x1, x2, z1, geometry.dissipation_shape(alpha)


@functools.lru_cache(maxsize=1)
def shape_lists():
    """Return shape_table() as Python lists, for the per-sample interpolation of one alpha."""
    return tuple(column.tolist() for column in shape_table())


def _interpolate(x, xs, ys):
    """Return np.interp(x, xs, ys) of one float ``x`` on increasing lists, without numpy."""
    if not x < xs[-1]:
        return ys[-1] if x >= xs[-1] else x     # beyond the end, or NaN
    if x <= xs[0]:
        return ys[0]
    j = bisect_right(xs, x) - 1
    slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j])
    return slope * (x - xs[j]) + ys[j]


def strain_alpha(strain):
    """Return the half-angle alpha, rad, at which the shell has ``strain`` (clipped to range)."""
    return _clipped_strain_alpha(min(max(float(strain), 0.0), geometry.MAX_STRAIN * (1.0 - 1e-12)))


@functools.lru_cache(maxsize=256)
def _clipped_strain_alpha(strain):
    """
    Return strain_alpha of a ``strain`` in range, kept for the next call.

    A new setpoint asks for it three times (the move, its predictor's
    linearization and sensitivity), each a bisection of about 60 us.
    """
    if strain == 0.0:
        return geometry.ALPHA_UNZIPPED
    return float(geometry.alpha_at_strain(strain))


def holding_slope(actuator, alpha):
    """Return d phi / d alpha, 1/rad, of the actuator's holding_phi at ``alpha`` (rad)."""
    alpha = min(max(float(alpha), geometry.ALPHA_UNZIPPED + SLOPE_STEP),
                geometry.ALPHA_ZIPPED - 2.0 * SLOPE_STEP)
    return float(actuator.holding_phi(alpha + SLOPE_STEP)
                 - actuator.holding_phi(alpha - SLOPE_STEP)) / (2.0 * SLOPE_STEP)


def sensitivity(actuator, alpha):
    """Return d phi / d e_eq, the static loop gain's inverse, at the equilibrium ``alpha``."""
    x1, _, _ = geometry.derivatives(alpha)
    return holding_slope(actuator, alpha) * geometry.REST_LENGTH / x1


class ModelValues:
    """
    An actuator's holding_phi, sensitivity and model_phi, each kept for its last arguments.

    The controller asks for all three every sample, at the reference (which
    holds still between moves) and at the move's target: each is computed
    once per point.
    """

    def __init__(self, actuator):
        """Keep nothing yet for ``actuator``."""
        self._actuator = actuator
        self._holding = self._sensitivity = self._phi = (None, None)    # (arguments, value)

    def holding_phi(self, alpha):
        """Return float(actuator.holding_phi(alpha)) at ``alpha`` (rad)."""
        if alpha != self._holding[0]:
            self._holding = (alpha, float(self._actuator.holding_phi(alpha)))
        return self._holding[1]

    def sensitivity(self, alpha):
        """Return d phi / d e_eq (model_inversion.sensitivity) at ``alpha`` (rad)."""
        if alpha != self._sensitivity[0]:
            self._sensitivity = (alpha, sensitivity(self._actuator, alpha))
        return self._sensitivity[1]

    def model_phi(self, alpha, alpha_rate, alpha_acceleration):
        """Return float(model_phi(actuator, ...)) of one motion (rad, rad/s, rad/s^2)."""
        motion = (alpha, alpha_rate, alpha_acceleration)
        if motion != self._phi[0]:
            self._phi = (motion, float(model_phi(self._actuator, *motion)))
        return self._phi[1]


def model_phi(actuator, alpha, alpha_rate, alpha_acceleration):
    """
    Return the phi under which the model moves with (alpha rad, rad/s, rad/s^2).

    The equation of motion solved for the electrostatic term: the model's
    holding_phi plus 4 (X'^2 alpha'' + X' X'' alpha'^2 + k_v s Z'^2 alpha')
    / (k_g Z'); numpy arrays or floats (alpha within [alpha0, pi/2]; huge
    near pi/2).
    """
    if type(alpha) is float:
        table_alpha, *shapes = shape_lists()
        x1, x2, z1, s = (_interpolate(alpha, table_alpha, shape) for shape in shapes)
        z1 = max(z1, 1e-9)
    else:
        table_alpha, *shapes = shape_table()
        x1, x2, z1, s = (np.interp(alpha, table_alpha, shape) for shape in shapes)
        z1 = np.maximum(z1, 1e-9)       # 0 fully zipped, where no voltage holds the shell
    rates = actuator.coefficients(0.0)
    return actuator.holding_phi(alpha) + 4.0 / rates.gravity * (
        x1 * x1 * alpha_acceleration + x1 * x2 * alpha_rate * alpha_rate
        + rates.viscous * s * z1 * z1 * alpha_rate) / z1


def linearization(actuator, strain):
    """
    Return (f, zeta) of the model linearized about the equilibrium at ``strain``.

    f (Hz) is the undamped natural frequency of small motions about it, zeta
    the damping ratio that the liquid's viscosity gives them.
    """
    alpha = strain_alpha(strain)
    stiffness = holding_slope(actuator, alpha)
    static = model_phi(actuator, alpha, 0.0, 0.0)
    inertia = model_phi(actuator, alpha, 0.0, 1.0) - static
    damping = 0.5 * (model_phi(actuator, alpha, 1.0, 0.0) - model_phi(actuator, alpha, -1.0, 0.0))
    omega = math.sqrt(stiffness / inertia)
    return omega / (2.0 * math.pi), float(damping / (2.0 * omega * inertia))


@dataclass(frozen=True)
class Move:
    """
    The reference's move: alpha(t) a quintic over [start, start + duration] (s), then at rest.

    ``coefficients`` are those of alpha (rad) in u = (t - start) / duration.
    """

    start: float
    duration: float
    coefficients: tuple

    @classmethod
    def plan(cls, start, alpha, alpha_rate, alpha_acceleration, target, duration):
        """Return the move from (rad, rad/s, rad/s^2) at ``start`` to rest at ``target``."""
        d = target - alpha
        p = alpha_rate * duration
        q = alpha_acceleration * duration * duration
        return cls(start, duration, (alpha, p, 0.5 * q, 10 * d - 6 * p - 1.5 * q,
                                     -15 * d + 8 * p + 1.5 * q, 6 * d - 3 * p - 0.5 * q))

    @classmethod
    def rest(cls, start, alpha):
        """Return the reference at rest at ``alpha`` (rad) from ``start`` on."""
        return cls(start, 0.0, (alpha, 0.0, 0.0, 0.0, 0.0, 0.0))

    @property
    def target(self):
        """The half-angle at the end, rad."""
        return sum(self.coefficients)

    def at(self, t):
        """
        Return (alpha rad, rad/s, rad/s^2) at ``t`` (s; floats or a numpy array).

        A float ``t`` gives Python floats, computed without numpy (once per sample).
        """
        if self.duration == 0.0:
            return self.coefficients[0] + 0.0 * t, 0.0 * t, 0.0 * t
        array = isinstance(t, np.ndarray)
        u = (t - self.start) / self.duration
        u = np.clip(u, 0.0, 1.0) if array else float(min(max(u, 0.0), 1.0))
        c0, c1, c2, c3, c4, c5 = self.coefficients
        alpha = c0 + u * (c1 + u * (c2 + u * (c3 + u * (c4 + u * c5))))
        rate = c1 + u * (2 * c2 + u * (3 * c3 + u * (4 * c4 + u * 5 * c5)))
        acceleration = 2 * c2 + u * (6 * c3 + u * (12 * c4 + u * 20 * c5))
        if not array:
            inside = 0.0 < u < 1.0
            return (float(alpha), rate / self.duration if inside else 0.0,
                    acceleration / self.duration ** 2 if inside else 0.0)
        inside = (u > 0.0) & (u < 1.0)
        return (alpha, np.where(inside, rate / self.duration, 0.0),
                np.where(inside, acceleration / self.duration ** 2, 0.0))


def fastest_move(actuator, start, alpha, alpha_rate, alpha_acceleration, target, phi_max,
                 shortest=0.0):
    """
    Return the shortest Move to ``target`` that the model follows within the headroom.

    From (alpha rad, rad/s, rad/s^2) at ``start`` (s) to rest at ``target``
    (rad), at least ``shortest`` s long; phi_ref stays within
    [LOW_HEADROOM phi_lo, HIGH_HEADROOM phi_max] inside the move.
    """
    ends = float(actuator.holding_phi(alpha)), float(actuator.holding_phi(target))
    low = LOW_HEADROOM * min(ends)
    high = max(HIGH_HEADROOM * phi_max, *ends)
    u = (np.arange(MOVE_CHECK_POINTS) + 0.5) / MOVE_CHECK_POINTS

    def fits(duration):
        move = Move.plan(start, alpha, alpha_rate, alpha_acceleration, target, duration)
        angles, rates, accelerations = move.at(start + u * duration)
        # min and max, not any and all of a comparison: a third of the numpy calls
        if angles.min() < geometry.ALPHA_UNZIPPED or angles.max() > geometry.ALPHA_ZIPPED:
            return False
        phi = model_phi(actuator, angles, rates, accelerations)
        return bool(phi.min() >= low and phi.max() <= high)

    fast, slow = max(shortest, 1e-3), max(shortest, 1e-3)
    if not fits(fast):
        while not fits(slow) and slow < 1e3:
            fast, slow = slow, 2.0 * slow
        if slow >= 1e3 and (alpha_rate or alpha_acceleration):
            # No move from this motion stays within range and headroom: from rest.
            return fastest_move(actuator, start, alpha, 0.0, 0.0, target, phi_max, shortest)
        for _ in range(8):
            middle = math.sqrt(fast * slow)
            fast, slow = (fast, middle) if fits(middle) else (middle, slow)
    return Move.plan(start, alpha, alpha_rate, alpha_acceleration, target, slow)


class ChargingLead:
    """
    R dQ_ff/dt: the voltage beyond the pouch's that drives the feedforward's charge via R.

    Behind a series resistance R (or a current limit, as its regulation's
    resistance) the pouch's voltage lags the amplifier's by R C, which phi
    does not know.  Q_ff = C(alpha_ref) V_ff is the charge of the feedforward
    alone at the reference: its rate times R is the voltage that brings the
    pouch to V_ff as the reference moves, from the smooth reference only,
    never from the measurement's noise.
    """

    def __init__(self, actuator, max_voltage):
        """``actuator``: the model pouch (a stack's pouch sees N R and carries C); V."""
        from hasel_ros.model import charging, integrator  # compiled: only when it charges

        self._actuator, self._max_voltage = actuator, max_voltage
        self._phi_max = actuator.phi(max_voltage)
        self._resistance = actuator.source_resistance
        self._pouch_capacitance = integrator.pouch_capacitance
        self._params = charging.capacitance_parameters(actuator)
        self.reset()

    def reset(self):
        """Forget the last feedforward's charge: the next apply() adds nothing."""
        self._charge = None             # C, of the feedforward at the last update

    def apply(self, voltage, polarity, phi, alpha, dt):
        """
        Return ``voltage`` (V) plus R dQ_ff/dt, within +-max_voltage.

        ``phi`` is the feedforward's (g phi_ref) at the reference ``alpha``
        (rad), ``polarity`` the output's sign, ``dt`` (s) the time since the
        last update.
        """
        feedforward = polarity * min(self._actuator.voltage_for_phi(
            min(max(phi, 0.0), self._phi_max)), self._max_voltage)
        charge = self._pouch_capacitance(alpha, self._params) * feedforward
        previous, self._charge = self._charge, charge
        if previous is None or not dt > 0.0 or voltage == 0.0:
            return voltage
        voltage += self._resistance * (charge - previous) / dt
        return min(max(voltage, -self._max_voltage), self._max_voltage)

