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
The equation of motion (eqs. 6-8) and the pouch's circuit as compiled kernels.

Geometry kernels (shape, stroke_units, outputs), the one generalized force
of every term on the shell's angle alpha and its derivatives
(generalized_force), the ideal source's acceleration and Jacobian, the
pouch's capacitance (doc/model.md), and the charged model's rates and
Jacobian: a series resistance or a current limit makes the pouch's charge Q
a third state, charged from the amplifier's voltage through the resistance,
clipped to the current limit and drained by the leakage, the electrostatic
force acting under the pouch's own voltage Q / C(alpha).

The restoring force is the load's weight and the mechanical terms'
(hasel_ros.model.terms: force_power n, a_n x^n): per unit of M L it is
k_g + sum_n c_n X^n with X = x / L and c_n = a_n L^(n-1) / M in the
PARAM_RESTORING slots (stiffness: c_1 = stiffness / M), so a term with a
force on the stroke needs no kernel code.  State and parameters of one
actuator are float64 arrays laid out as the STATE_* and PARAM_* indices say;
hasel_ros.model.integrator packs them.
"""

import math

from hasel_ros.model import geometry
from hasel_ros.model.compiled import jit

_LOW = geometry.ALPHA_UNZIPPED
_HIGH = geometry.ALPHA_ZIPPED
_REST_LENGTH = geometry.REST_LENGTH
# Stage states may leave [alpha0, pi/2] within a step; the geometry is
# evaluated inside this wider, well-defined interval meanwhile.
_EVAL_LOW = 0.5 * _LOW
_EVAL_HIGH = _HIGH + 0.5

STATE_TIME, STATE_ALPHA, STATE_RATE, STATE_STROKE, STATE_VELOCITY, STATE_STRAIN, \
    STATE_STEP, STATE_CONTACT, STATE_CHARGE, STATE_VOLTAGE, STATE_CURRENT = range(11)
"""
Indices of the state array: time s, alpha rad, alpha' rad/s, then the outputs
stroke m, velocity m/s and strain, then the next trial step s and the stop,
then the pouch's charge C and the outputs of the charging model: the pouch's
voltage Q / C V and the amplifier's current into the pouch A (NaN with an
ideal source, which has no charge state).
"""
STATE_SIZE = 11

CONTACT_NONE, CONTACT_LOW, CONTACT_HIGH = 0.0, -1.0, 1.0
"""Values of state[STATE_CONTACT]: free, resting unzipped (alpha0), resting zipped (pi/2)."""

PARAM_GRAVITY, PARAM_ELECTROSTATIC, PARAM_VISCOUS, PARAM_RTOL, PARAM_ATOL, PARAM_LENGTH, \
    PARAM_RESTORING = range(7)
PARAM_CONDUCTANCE, PARAM_CURRENT_LIMIT, PARAM_LEAKAGE, PARAM_ZIPPED_CAPACITANCE, \
    PARAM_FRINGE_CAPACITANCE, PARAM_FRINGE_RATIO, PARAM_CHARGE_ATOL = range(9, 16)
"""
Indices of the parameter array: k_g 1/s^2, k_e per squared volt 1/(s V)^2, k_v 1/s,
relative tolerance, absolute tolerance (rad), shell length L m; then, per
pouch (hasel_ros.model.actuator.PouchStack.model_pouch), the restoring
force's coefficients c_1, c_2, c_3 1/s^2 from PARAM_RESTORING on, and the
circuit: the series conductance 1/R S (0: an ideal source, no charge state),
the current limit A (inf: none), the leakage conductance S, C_z per unit
zipped length F (C_z = c_z z / L), the fringe capacitance's scale c_u F and
ratio A (doc/model.md), and the absolute tolerance of the charge, C.
"""
PARAM_SIZE = 16

RESTORING_SLOTS = PARAM_CONDUCTANCE - PARAM_RESTORING
"""Powers of the stroke the restoring force has slots for (c_1 ... c_3)."""


@jit
def shape(alpha):
    """
    Return (x', x'', x''', z', z'', s, s') at ``alpha`` (rad), lengths in units of L.

    s(alpha) is the dissipation shape factor of eq. 8 (s = D' / 2D with
    D = 2 alpha - sin 2 alpha); primes are d/d alpha.
    """
    x1, x2, x3, z1, z2, s, s1, _, _, _, _ = _geometry(alpha)
    return x1, x2, x3, z1, z2, s, s1


@jit
def _geometry(alpha):
    """Return shape()'s seven, then l / L, 1 - sin(alpha)/alpha, sin and cos of alpha (clamped)."""
    alpha = min(max(alpha, _EVAL_LOW), _EVAL_HIGH)
    sin_a = math.sin(alpha)
    cos_a = math.cos(alpha)
    sin_2a = 2.0 * sin_a * cos_a
    cos_2a = cos_a * cos_a - sin_a * sin_a
    d = 2.0 * alpha - sin_2a
    d1 = 4.0 * sin_a * sin_a
    d2 = 4.0 * sin_2a
    d3 = 8.0 * cos_2a
    # u = (pi D)^(-1/2) and g = D'/D: u' = -u g / 2, g' = D''/D - g^2
    u = 1.0 / math.sqrt(math.pi * d)
    g = d1 / d
    g1 = d2 / d - g * g
    g2 = d3 / d - g * d2 / d - 2.0 * g * g1
    u1 = -0.5 * u * g
    u2 = u * (0.25 * g * g - 0.5 * g1)
    u3 = u * (-0.125 * g * g * g + 0.75 * g * g1 - 0.5 * g2)
    # p = l / L = alpha u, and q = 1 - sin(alpha)/alpha, so that x = p q + const
    p = alpha * u
    p1 = u + alpha * u1
    p2 = 2.0 * u1 + alpha * u2
    p3 = 3.0 * u2 + alpha * u3
    inv = 1.0 / alpha
    q = 1.0 - sin_a * inv
    q1 = (sin_a - alpha * cos_a) * inv * inv
    q2 = (alpha * alpha * sin_a - 2.0 * sin_a + 2.0 * alpha * cos_a) * inv ** 3
    q3 = (alpha ** 3 * cos_a - 3.0 * alpha * alpha * sin_a - 6.0 * alpha * cos_a
          + 6.0 * sin_a) * inv ** 4
    x1 = p1 * q + p * q1
    x2 = p2 * q + 2.0 * p1 * q1 + p * q2
    x3 = p3 * q + 3.0 * p2 * q1 + 3.0 * p1 * q2 + p * q3
    return x1, x2, x3, -p1, -p2, 0.5 * g, 0.5 * g1, p, q, sin_a, cos_a


@jit
def _restoring(terms, params):
    """
    Return (R, dR/dX) of the restoring force per unit of M L at _geometry()'s ``terms``.

    R = k_g + c_1 X + c_2 X^2 + c_3 X^3 at the stroke X = x / L = l (1 -
    sin(alpha)/alpha) + l0 - 1: the load and the mechanical terms.
    """
    stroke = terms[7] * terms[8] + _REST_LENGTH - 1.0
    c1 = params[PARAM_RESTORING]
    c2 = params[PARAM_RESTORING + 1]
    c3 = params[PARAM_RESTORING + 2]
    return (params[PARAM_GRAVITY] + stroke * (c1 + stroke * (c2 + stroke * c3)),
            c1 + stroke * (2.0 * c2 + stroke * 3.0 * c3))


@jit
def generalized_force(terms, rate, k_e, params):
    """
    Return F of x'^2 alpha'' = F at alpha' ``rate`` (rad/s), 1/s^2: every term's force on alpha.

    F = k_e z' - R(X) x' - x' x'' alpha'^2 - k_v s z'^2 alpha': the electrostatic
    force under k_e (1/s^2: the coefficient times the pouch's squared voltage),
    the restoring force R (the load and the mechanical terms, _restoring), the
    inertia of the shape change and the viscous dissipation (eq. 8).
    ``terms``: _geometry() at alpha.
    """
    x1, x2, _, z1, _, s, _, _, _, _, _ = terms
    restoring = _restoring(terms, params)[0]
    return (k_e * z1 - restoring * x1 - x1 * x2 * rate * rate
            - params[PARAM_VISCOUS] * s * z1 * z1 * rate)


@jit
def generalized_force_slopes(terms, rate, k_e, params):
    """Return (dF/d alpha 1/(s^2 rad), dF/d alpha' 1/s) of generalized_force at constant k_e."""
    x1, x2, x3, z1, z2, s, s1, _, _, _, _ = terms
    k_v = params[PARAM_VISCOUS]
    restoring, slope = _restoring(terms, params)
    force_alpha = (k_e * z2 - restoring * x2 - slope * x1 * x1 - (x2 * x2 + x1 * x3) * rate * rate
                   - k_v * (s1 * z1 * z1 + 2.0 * s * z1 * z2) * rate)
    return force_alpha, -2.0 * x1 * x2 * rate - k_v * s * z1 * z1


@jit
def acceleration(alpha, rate, k_e, params):
    """Return alpha'' in rad/s^2 at (alpha rad, alpha' rad/s) under k_e (1/s^2), ideal source."""
    terms = _geometry(alpha)
    return generalized_force(terms, rate, k_e, params) / (terms[0] * terms[0])


@jit
def jacobian(alpha, rate, k_e, params):
    """
    Return (alpha'', d alpha''/d alpha, d alpha''/d alpha'), analytic.

    Units rad/s^2, 1/s^2 and 1/s at (alpha rad, alpha' rad/s), under k_e (1/s^2).
    """
    terms = _geometry(alpha)
    x1, x2 = terms[0], terms[1]
    force = generalized_force(terms, rate, k_e, params)
    force_alpha, force_rate = generalized_force_slopes(terms, rate, k_e, params)
    inv = 1.0 / (x1 * x1)
    return force * inv, (force_alpha - 2.0 * force * x2 / x1) * inv, force_rate * inv


@jit
def held_on_stop(alpha, contact, k_e, params):
    """Whether the shell resting on a stop (``contact``) is pushed into it under k_e, so stays."""
    force = generalized_force(_geometry(alpha), 0.0, k_e, params)
    return force <= 0.0 if contact == CONTACT_LOW else force >= 0.0


@jit
def capacitance(alpha, params):
    """
    Return (C, dC/d alpha) of one pouch at ``alpha`` (rad): F and F/rad.

    C = c_z z + c_u ln(1 + A (l - 1/2) sin(alpha)) / sin(alpha): the zipped
    part (two films in series) and the unzipped part of the electrodes,
    films and liquid in series over the liquid's wedge (doc/model.md).
    """
    return _capacitance_of(_geometry(alpha), params)


@jit
def _capacitance_of(geometry_terms, params):
    """Return capacitance() from _geometry()'s terms."""
    _, _, _, z1, _, _, _, arc, _, sin_a, cos_a = geometry_terms
    ratio = params[PARAM_FRINGE_RATIO]
    fringe = params[PARAM_FRINGE_CAPACITANCE]
    zipped = params[PARAM_ZIPPED_CAPACITANCE]
    open_length = max(arc - 0.5, 0.0)
    u = open_length * sin_a
    u1 = -z1 * sin_a + open_length * cos_a
    log_term = math.log1p(ratio * u)
    value = zipped * (1.0 - arc) + fringe * log_term / sin_a
    slope = (zipped * z1 + fringe * (ratio * u1 / ((1.0 + ratio * u) * sin_a)
                                     - log_term * cos_a / (sin_a * sin_a)))
    return value, slope


@jit
def pouch_capacitance(alpha, params):
    """Return capacitance()'s C alone, F: the kernel that Python calls."""
    return capacitance(alpha, params)[0]


@jit
def amplifier_current(voltage, pouch_voltage, params):
    """Return the current, A, the amplifier at ``voltage`` drives into a pouch (V both)."""
    current = params[PARAM_CONDUCTANCE] * (voltage - pouch_voltage)
    limit = params[PARAM_CURRENT_LIMIT]
    return min(max(current, -limit), limit)


@jit
def charged_jacobian(alpha, rate, charge, voltage, params, frozen):
    """
    Return the rates (alpha', alpha'', Q') and the Jacobian's free entries.

    (f0, f1, f2, a_alpha, a_rate, a_charge, g_alpha, g_charge): a_* are the
    derivatives of alpha'', g_* of Q' (A/rad, 1/s).  ``frozen``: the shell
    rests on a stop, only the charge moves.
    """
    terms = _geometry(alpha)
    x1, x2, z1 = terms[0], terms[1], terms[3]
    cap, cap1 = _capacitance_of(terms, params)
    pouch = charge / cap
    current = amplifier_current(voltage, pouch, params)
    leak = params[PARAM_LEAKAGE]
    g_voltage = -leak
    if abs(current) < params[PARAM_CURRENT_LIMIT]:
        g_voltage -= params[PARAM_CONDUCTANCE]
    f2 = current - leak * pouch
    g_alpha = g_voltage * (-pouch * cap1 / cap)
    g_charge = g_voltage / cap
    if frozen:
        return 0.0, 0.0, f2, 0.0, 0.0, 0.0, g_alpha, g_charge
    unit = params[PARAM_ELECTROSTATIC]
    k_e = unit * pouch * pouch
    force = generalized_force(terms, rate, k_e, params)
    force_alpha, force_rate = generalized_force_slopes(terms, rate, k_e, params)
    # at constant charge the pouch's voltage Q / C falls as C grows with alpha
    force_alpha -= 2.0 * k_e * cap1 / cap * z1
    inv = 1.0 / (x1 * x1)
    return (rate, force * inv, f2, (force_alpha - 2.0 * force * x2 / x1) * inv,
            force_rate * inv, 2.0 * unit * pouch / cap * z1 * inv, g_alpha, g_charge)


@jit
def charged_rates(alpha, rate, charge, voltage, params, frozen):
    """Return (alpha', alpha'', Q') in rad/s, rad/s^2 and A; ``frozen``: resting on a stop."""
    terms = _geometry(alpha)
    pouch = charge / _capacitance_of(terms, params)[0]
    f2 = amplifier_current(voltage, pouch, params) - params[PARAM_LEAKAGE] * pouch
    if frozen:
        return 0.0, 0.0, f2
    force = generalized_force(terms, rate, params[PARAM_ELECTROSTATIC] * pouch * pouch, params)
    return rate, force / (terms[0] * terms[0]), f2


@jit
def held_charged(alpha, charge, contact, params):
    """Whether the shell on a stop stays there under its charge ``charge`` (C)."""
    pouch = charge / capacitance(alpha, params)[0]
    return held_on_stop(alpha, contact, params[PARAM_ELECTROSTATIC] * pouch * pouch, params)


@jit
def outputs(alpha, rate, length):
    """Return (stroke m, velocity m/s, strain) at (alpha rad, alpha' rad/s), shell length L m."""
    if alpha == _LOW:
        return 0.0, 0.0, 0.0
    sin_a = math.sin(alpha)
    d = 2.0 * alpha - 2.0 * sin_a * math.cos(alpha)
    x1 = shape(alpha)[0]
    # x = l0 - lambda = l (1 - sin(alpha)/alpha) + l0 - 1, with l = alpha / sqrt(pi D)
    stroke = alpha / math.sqrt(math.pi * d) * (1.0 - sin_a / alpha) + _REST_LENGTH - 1.0
    return length * stroke, length * x1 * rate, stroke / _REST_LENGTH


@jit
def update_outputs(state, params):
    """
    Write stroke, velocity and strain of the state's (alpha, alpha') into ``state``.

    With the charge, the pouch's voltage Q / C too; with an ideal source its
    voltage and current are NaN (not modelled).
    """
    state[STATE_STROKE], state[STATE_VELOCITY], state[STATE_STRAIN] = outputs(
        state[STATE_ALPHA], state[STATE_RATE], params[PARAM_LENGTH])
    if params[PARAM_CONDUCTANCE] > 0.0:
        state[STATE_VOLTAGE] = state[STATE_CHARGE] / capacitance(state[STATE_ALPHA], params)[0]
        if not state[STATE_CURRENT] == state[STATE_CURRENT]:     # at rest, before a sample
            state[STATE_CURRENT] = 0.0
    else:
        state[STATE_VOLTAGE] = state[STATE_CURRENT] = math.nan
