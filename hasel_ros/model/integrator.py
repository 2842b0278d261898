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
The compiled integrator of the equation of motion (eqs. 6-8), for any voltage history.

Method: RODAS4 (Hairer and Wanner, Solving ODEs II, sec. IV.7), a 6-stage
Rosenbrock method of order 4 with an embedded order-3 error estimate, with
the analytic 2x2 Jacobian of (alpha, alpha'), so each stage is one closed-form
2x2 solve and no Newton iteration.  It is L-stable and stiffly accurate: the
viscous regime, where the velocity relaxes up to ~1e5 times faster than the
stroke moves, takes steps sized by the motion, not by the relaxation.  Its
fourth order keeps the ringing of the inertial regime in phase at a few
steps per period.  The step size is controlled to a local error target and
carried from sample to sample, so a new voltage at every sample costs no
restart: a step is only cut short at the end of a sample.

Stops: a step that leaves [alpha0, pi/2] is cut back to the impact, found on
the step's cubic Hermite interpolant and refined by Newton on the step
length; the shell then rests (alpha' = 0) until the static force under the
held voltage pulls it away from the stop.

The model's extensions (doc/model.md): a linear stiffness adds k_s X X' to
the equation of motion; a series resistance or a current limit makes the
pouch's charge Q a third state, charged from the amplifier's voltage through
the resistance, clipped to the current limit, and drained by the leakage,
with the electrostatic force under the pouch's own voltage Q / C(alpha).
Then every step is a 3x3 RODAS4 step (the same method, the Jacobian's
structure solved in closed form), and on a stop the charge goes on alone
until the force pulls the shell away, at the located instant.  With the
charge off (PARAM_CONDUCTANCE 0) the kernels run the 2-state code alone.

Everything here is compiled with numba (cache=True: compiled once per
machine and kept on disk) and releases the GIL (nogil), so that threads run
kernels on several cores at once (hasel_ros.model.ensemble); call warm_up() before
the first time-critical sample.  State and parameters of one actuator are
float64 arrays laid out as the STATE_* and PARAM_* indices say.

The kernels that Python calls (ENTRY_POINTS) are also compiled ahead of
time, by tools/build_kernels.py, which tools/setup.sh runs on the install
tree, into the extension module compiled_module_name() names after this
source.  A process that finds it imports neither numba nor the scipy that
numba loads, and calls the kernels at once; the other functions here stay
plain Python then.  Without it, numba compiles them at the first call, or
loads them from its cache.
"""

import hashlib
import importlib
import math
from pathlib import Path

import numpy as np

from hasel_ros.model import dynamics, geometry
from hasel_ros.model.actuator import LIQUID_PERMITTIVITY


def compiled_module_name():
    """Return the name of the ahead-of-time build of this source: <package>._kernels_<digest>."""
    digest = hashlib.sha256()
    for source in (__file__, geometry.__file__):    # the geometry's constants are compiled in
        digest.update(Path(source).read_bytes())
    return f'{__package__}._kernels_{digest.hexdigest()[:16]}'


try:
    _compiled = importlib.import_module(compiled_module_name())
except ImportError:
    _compiled = None

AHEAD_OF_TIME = _compiled is not None
"""Whether the ENTRY_POINTS are the ahead-of-time build (else numba's, compiled at run time)."""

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
    PARAM_STIFFNESS, PARAM_CONDUCTANCE, PARAM_CURRENT_LIMIT, PARAM_LEAKAGE, \
    PARAM_ZIPPED_CAPACITANCE, PARAM_FRINGE_CAPACITANCE, PARAM_FRINGE_RATIO, \
    PARAM_CHARGE_ATOL = range(14)
"""
Indices of the parameter array: k_g 1/s^2, k_e per squared volt 1/(s V)^2, k_v 1/s,
relative tolerance, absolute tolerance (rad), shell length L m; then the
extensions, per pouch (hasel_ros.model.actuator.PouchStack.model_pouch):
k_s = stiffness / M 1/s^2, the series conductance 1/R S (0: an ideal source,
no charge state), the current limit A (inf: none), the leakage conductance S,
C_z per unit zipped length F (C_z = c_z z / L), the fringe capacitance's
scale c_u F and ratio A (doc/model.md), and the absolute tolerance of the
charge, C.
"""
PARAM_SIZE = 14

RTOL = 1e-6
"""Default relative local error target of a step."""

ATOL = 1e-10
"""Default absolute local error target, rad of alpha (see _attempt for alpha')."""

OK, FAILED = 0, 1
"""Status returned by advance()."""

_MAX_STEPS = 10_000_000
"""Steps, accepted or not, after which one advance() gives up."""

# RODAS4: Y_i = y + sum_j A_ij K_j; (I / (h GAMMA) - J) K_i = f(Y_i) + sum_j C_ij K_j / h;
# y_new = y + sum_j M_j K_j with M = (A_6j, 1), and the error estimate is K_6.
_GAMMA = 0.25
_A21 = 1.544
_A31, _A32 = 0.9466785280815826, 0.2557011698983284
_A41, _A42, _A43 = 3.314825187068521, 2.896124015972201, 0.9986419139977817
_A51, _A52, _A53, _A54 = (1.221224509226641, 6.019134481288629, 12.53708332932087,
                          -0.6878860361058950)
_C21 = -5.6688
_C31, _C32 = -2.430093356833875, -0.2063599157091915
_C41, _C42, _C43 = -0.1073529058151375, -9.594562251023355, -20.47028614809616
_C51, _C52, _C53, _C54 = (7.496443313967647, -10.24680431464352, -33.99990352819905,
                          11.70890893206160)
_C61, _C62, _C63, _C64, _C65 = (8.083246795921522, -7.981132988064893, -31.52159432874371,
                                16.31930543123136, -6.058818238834054)

_A = np.array([[0.0] * 5, [_A21, 0.0, 0.0, 0.0, 0.0], [_A31, _A32, 0.0, 0.0, 0.0],
               [_A41, _A42, _A43, 0.0, 0.0], [_A51, _A52, _A53, _A54, 0.0],
               [_A51 + 0.0, _A52, _A53, _A54, 1.0]])
_C = np.array([[0.0] * 5, [_C21, 0.0, 0.0, 0.0, 0.0], [_C31, _C32, 0.0, 0.0, 0.0],
               [_C41, _C42, _C43, 0.0, 0.0], [_C51, _C52, _C53, _C54, 0.0],
               [_C61, _C62, _C63, _C64, _C65]])
# The same tableau as arrays, for the charged model's loop over stages (row 5: stage 6,
# whose state is stage 5's plus K_5).

JIT_OPTIONS = {'cache': True, 'nogil': True, 'error_model': 'numpy'}
"""numba's options for every kernel; the ahead-of-time build compiles the entry points alike."""

if AHEAD_OF_TIME:
    def _jit(function):
        """Leave ``function`` plain Python: the ahead-of-time build replaces the entry points."""
        return function
else:
    import numba
    _jit = numba.njit(**JIT_OPTIONS)


@_jit
def shape(alpha):
    """
    Return (x', x'', x''', z', z'', s, s') at ``alpha`` (rad), lengths in units of L.

    s(alpha) is the dissipation shape factor of eq. 8 (s = D' / 2D with
    D = 2 alpha - sin 2 alpha); primes are d/d alpha.
    """
    x1, x2, x3, z1, z2, s, s1, _, _, _, _ = _geometry(alpha)
    return x1, x2, x3, z1, z2, s, s1


@_jit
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


@_jit
def stroke_units(alpha):
    """Stroke X = x / L at ``alpha`` (rad): l (1 - sin(alpha)/alpha) + l0 - 1."""
    alpha = min(max(alpha, _EVAL_LOW), _EVAL_HIGH)
    sin_a = math.sin(alpha)
    d = 2.0 * alpha - 2.0 * sin_a * math.cos(alpha)
    return alpha / math.sqrt(math.pi * d) * (1.0 - sin_a / alpha) + _REST_LENGTH - 1.0


@_jit
def acceleration(alpha, rate, k_e, k_g, k_v, k_s):
    """Return alpha'' in rad/s^2 at (alpha rad, alpha' rad/s); rate constants as in dynamics."""
    x1, x2, _, z1, _, s, _ = shape(alpha)
    force = k_e * z1 - k_g * x1 - x1 * x2 * rate * rate - k_v * s * z1 * z1 * rate
    if k_s != 0.0:
        force -= k_s * stroke_units(alpha) * x1
    return force / (x1 * x1)


@_jit
def jacobian(alpha, rate, k_e, k_g, k_v, k_s):
    """
    Return (alpha'', d alpha''/d alpha, d alpha''/d alpha'), analytic.

    Units rad/s^2, 1/s^2 and 1/s at (alpha rad, alpha' rad/s).
    """
    x1, x2, x3, z1, z2, s, s1 = shape(alpha)
    force = k_e * z1 - k_g * x1 - x1 * x2 * rate * rate - k_v * s * z1 * z1 * rate
    force_alpha = (k_e * z2 - k_g * x2 - (x2 * x2 + x1 * x3) * rate * rate
                   - k_v * (s1 * z1 * z1 + 2.0 * s * z1 * z2) * rate)
    if k_s != 0.0:
        stroke = stroke_units(alpha)
        force -= k_s * stroke * x1
        force_alpha -= k_s * (x1 * x1 + stroke * x2)
    inv = 1.0 / (x1 * x1)
    return (force * inv, (force_alpha - 2.0 * force * x2 / x1) * inv,
            (-2.0 * x1 * x2 * rate - k_v * s * z1 * z1) * inv)


@_jit
def _stage(r0, r1, c, f_alpha, f_rate, det):
    # Solves [[c, -1], [-f_alpha, c - f_rate]] K = r.
    return ((c - f_rate) * r0 + r1) / det, (f_alpha * r0 + c * r1) / det


@_jit
def rodas4_step(alpha, rate, h, k_e, k_g, k_v, k_s):
    """
    One RODAS4 step of length ``h`` (s) from (alpha, alpha').

    Returns (alpha, alpha', error of alpha, error of alpha', nu) at the end,
    with nu = |d alpha''/d alpha'| + |d alpha''/d alpha|^(1/2) (1/s), the rate at
    which a velocity error turns into an error of alpha.
    """
    accel, f_alpha, f_rate = jacobian(alpha, rate, k_e, k_g, k_v, k_s)
    c = 1.0 / (h * _GAMMA)
    det = c * (c - f_rate) - f_alpha
    inv_h = 1.0 / h
    # stage 1
    a1, b1 = _stage(rate, accel, c, f_alpha, f_rate, det)
    # stage 2
    ya = alpha + _A21 * a1
    yb = rate + _A21 * b1
    a2, b2 = _stage(yb + _C21 * a1 * inv_h,
                    acceleration(ya, yb, k_e, k_g, k_v, k_s) + _C21 * b1 * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 3
    ya = alpha + _A31 * a1 + _A32 * a2
    yb = rate + _A31 * b1 + _A32 * b2
    a3, b3 = _stage(yb + (_C31 * a1 + _C32 * a2) * inv_h,
                    acceleration(ya, yb, k_e, k_g, k_v, k_s) + (_C31 * b1 + _C32 * b2) * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 4
    ya = alpha + _A41 * a1 + _A42 * a2 + _A43 * a3
    yb = rate + _A41 * b1 + _A42 * b2 + _A43 * b3
    a4, b4 = _stage(yb + (_C41 * a1 + _C42 * a2 + _C43 * a3) * inv_h,
                    acceleration(ya, yb, k_e, k_g, k_v, k_s)
                    + (_C41 * b1 + _C42 * b2 + _C43 * b3) * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 5
    ya = alpha + _A51 * a1 + _A52 * a2 + _A53 * a3 + _A54 * a4
    yb = rate + _A51 * b1 + _A52 * b2 + _A53 * b3 + _A54 * b4
    a5, b5 = _stage(yb + (_C51 * a1 + _C52 * a2 + _C53 * a3 + _C54 * a4) * inv_h,
                    acceleration(ya, yb, k_e, k_g, k_v, k_s)
                    + (_C51 * b1 + _C52 * b2 + _C53 * b3 + _C54 * b4) * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 6 (stiffly accurate: its state is the embedded solution)
    ya = ya + a5
    yb = yb + b5
    a6, b6 = _stage(yb + (_C61 * a1 + _C62 * a2 + _C63 * a3 + _C64 * a4 + _C65 * a5) * inv_h,
                    acceleration(ya, yb, k_e, k_g, k_v, k_s)
                    + (_C61 * b1 + _C62 * b2 + _C63 * b3 + _C64 * b4 + _C65 * b5) * inv_h,
                    c, f_alpha, f_rate, det)
    return ya + a6, yb + b6, a6, b6, abs(f_rate) + math.sqrt(abs(f_alpha))


@_jit
def _attempt(alpha, rate, h, k_e, k_g, k_v, k_s, params):
    """
    One step of length h (s): (alpha, alpha', error norm; <= 1 to accept).

    The norm measures both errors in radians of alpha: the velocity's divided
    by nu, so that the fast, stiff relaxation of the velocity in the viscous
    regime is not resolved for its own sake, while the ringing inertial
    regime is held to an energy-like norm (alpha, alpha' / omega).
    """
    alpha_new, rate_new, err_alpha, err_rate, nu = rodas4_step(alpha, rate, h, k_e, k_g, k_v, k_s)
    scale = params[PARAM_ATOL] + params[PARAM_RTOL] * max(abs(alpha), abs(alpha_new))
    ea = err_alpha / scale
    eb = err_rate / (scale * nu)
    return alpha_new, rate_new, math.sqrt(0.5 * (ea * ea + eb * eb))


@_jit
def _factor(error, after_rejection):
    """Factor on the step length for the next step, from this step's error norm."""
    if not error == error:      # NaN: the step blew up
        return 0.1
    factor = 6.0 if error < 1e-10 else min(6.0, max(0.2, 0.9 * error ** -0.25))
    return min(factor, 1.0) if after_rejection else factor


@_jit
def _hermite(alpha, rate, alpha_end, rate_end, h, theta):
    """Return the cubic Hermite interpolant of a step of length h (s) at a fraction theta, rad."""
    t2 = theta * theta
    t3 = t2 * theta
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * alpha + (t3 - 2.0 * t2 + theta) * h * rate
            + (3.0 * t2 - 2.0 * t3) * alpha_end + (t3 - t2) * h * rate_end)


@_jit
def _interpolated_crossing(alpha, rate, alpha_end, rate_end, h, level, beyond):
    """Step length, s, at which the step's interpolant first crosses ``level`` (bisection)."""
    side = _hermite(alpha, rate, alpha_end, rate_end, h, beyond) - level
    lo, hi = 0.0, beyond
    for _ in range(60):
        theta = 0.5 * (lo + hi)
        if (_hermite(alpha, rate, alpha_end, rate_end, h, theta) - level) * side > 0.0:
            hi = theta
        else:
            lo = theta
    return 0.5 * (lo + hi) * h


@_jit
def _turning_point(alpha, rate, alpha_end, rate_end, h):
    """Fraction of a step at which the interpolant turns (alpha' changes sign over it)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        theta = 0.5 * (lo + hi)
        t2 = theta * theta
        slope = ((6.0 * t2 - 6.0 * theta) * (alpha - alpha_end)
                 + (3.0 * t2 - 4.0 * theta + 1.0) * h * rate
                 + (3.0 * t2 - 2.0 * theta) * h * rate_end)
        if slope * rate > 0.0:
            lo = theta
        else:
            hi = theta
    return 0.5 * (lo + hi)


@_jit
def _crossing(alpha, rate, alpha_end, rate_end, h, level, beyond, k_e, k_g, k_v, k_s):
    """
    Step length (s) from (alpha, rate) to the first crossing of ``level`` (rad).

    The step of length h ends at (alpha_end, rate_end); its interpolant is
    past the level at the fraction ``beyond`` and not at 0.  The root on the
    interpolant is refined by Newton on the step length with the method itself.
    """
    length = _interpolated_crossing(alpha, rate, alpha_end, rate_end, h, level, beyond)
    for _ in range(8):
        a, b, _, _, _ = rodas4_step(alpha, rate, length, k_e, k_g, k_v, k_s)
        miss = a - level
        if abs(miss) <= 1e-14 or b == 0.0:
            break
        length = min(max(length - miss / b, 1e-3 * length), h)
    return length


@_jit
def _stop_crossed(alpha, rate, alpha_new, rate_new, h):
    """
    Return (stop rad, fraction of the step beyond it) that a step crossed, or (0, 0).

    Catches a step that ends beyond a stop and one that ends inside but
    whose interpolant turned beyond it (a grazing impact).
    """
    if alpha_new < _LOW:
        return _LOW, 1.0
    if alpha_new > _HIGH:
        return _HIGH, 1.0
    if rate < 0.0 < rate_new or rate > 0.0 > rate_new:
        theta = _turning_point(alpha, rate, alpha_new, rate_new, h)
        turn = _hermite(alpha, rate, alpha_new, rate_new, h, theta)
        if turn < _LOW:
            return _LOW, theta
        if turn > _HIGH:
            return _HIGH, theta
    return 0.0, 0.0


@_jit
def advance(state, params, dt, voltage):
    """
    Advance ``state`` by ``dt`` (s) under the amplifier's held ``voltage`` (V).

    The state array is updated in place only on success; returns OK or
    FAILED (no finite step could be taken).
    """
    if params[PARAM_CONDUCTANCE] > 0.0:
        return advance_charged(state, params, dt, voltage)
    return advance_ideal(state, params, dt, voltage)


@_jit
def advance_ideal(state, params, dt, voltage):
    """advance() of the paper's model (an ideal source), with the stiffness: (alpha, alpha')."""
    t = state[STATE_TIME]
    alpha = state[STATE_ALPHA]
    rate = state[STATE_RATE]
    h = state[STATE_STEP]
    contact = state[STATE_CONTACT]
    k_g = params[PARAM_GRAVITY]
    k_e = params[PARAM_ELECTROSTATIC] * (voltage * voltage)
    k_v = params[PARAM_VISCOUS]
    k_s = params[PARAM_STIFFNESS]
    target = t + dt
    rejected = False
    steps = 0
    while t < target:
        if contact != CONTACT_NONE:
            if _held_on_stop(alpha, contact, k_e, k_g, k_s):
                t = target
                break
            contact = CONTACT_NONE
        steps += 1
        if steps > _MAX_STEPS or not h > 0.0:
            return FAILED
        remaining = target - t
        clipped = h >= remaining
        length = remaining if clipped else h
        alpha_new, rate_new, error = _attempt(alpha, rate, length, k_e, k_g, k_v, k_s, params)
        if not error <= 1.0:        # also NaN
            h = length * _factor(error, False)
            rejected = True
            continue
        factor = _factor(error, rejected)
        rejected = False
        proposal = length * factor
        h = max(h, proposal) if clipped and factor >= 1.0 else proposal
        stop, beyond = _stop_crossed(alpha, rate, alpha_new, rate_new, length)
        if stop == 0.0:
            t = target if clipped else t + length
            alpha, rate = alpha_new, rate_new
            continue
        if alpha == stop:
            # Pulled away, yet back on the stop within the step: shorter steps,
            # down to a rounding error, then it stays on the stop.
            if length > 1e-12 * (1.0 + abs(t)):
                h = 0.5 * length
                continue
            t = target
        else:
            impact = _crossing(alpha, rate, alpha_new, rate_new, length, stop, beyond, k_e,
                               k_g, k_v, k_s)
            t = target if clipped and impact >= length else t + impact
        alpha, rate = stop, 0.0
        contact = CONTACT_LOW if stop == _LOW else CONTACT_HIGH
    _store(state, t, alpha, rate, h, contact)
    return OK


@_jit
def _held_on_stop(alpha, contact, k_e, k_g, k_s):
    """Whether the shell resting on a stop (``contact``) is pushed into it, so stays there."""
    x1, _, _, z1, _, _, _ = shape(alpha)
    force = k_e * z1 - k_g * x1
    if k_s != 0.0:
        force -= k_s * stroke_units(alpha) * x1
    return force <= 0.0 if contact == CONTACT_LOW else force >= 0.0


@_jit
def capacitance(alpha, params):
    """
    Return (C, dC/d alpha) of one pouch at ``alpha`` (rad): F and F/rad.

    C = c_z z + c_u ln(1 + A (l - 1/2) sin(alpha)) / sin(alpha): the zipped
    part (two films in series) and the unzipped part of the electrodes,
    films and liquid in series over the liquid's wedge (doc/model.md).
    """
    return _capacitance_of(_geometry(alpha), params)


@_jit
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


@_jit
def pouch_capacitance(alpha, params):
    """Return capacitance()'s C alone, F: the kernel that Python calls."""
    return capacitance(alpha, params)[0]


@_jit
def amplifier_current(voltage, pouch_voltage, params):
    """Return the current, A, the amplifier at ``voltage`` drives into a pouch (V both)."""
    current = params[PARAM_CONDUCTANCE] * (voltage - pouch_voltage)
    limit = params[PARAM_CURRENT_LIMIT]
    return min(max(current, -limit), limit)


@_jit
def charged_jacobian(alpha, rate, charge, voltage, params, frozen):
    """
    Return the rates (alpha', alpha'', Q') and the Jacobian's free entries.

    (f0, f1, f2, a_alpha, a_rate, a_charge, g_alpha, g_charge): a_* are the
    derivatives of alpha'', g_* of Q' (A/rad, 1/s).  ``frozen``: the shell
    rests on a stop, only the charge moves.
    """
    terms = _geometry(alpha)
    x1, x2, x3, z1, z2, s, s1, arc, q, _, _ = terms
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
    unit, k_g = params[PARAM_ELECTROSTATIC], params[PARAM_GRAVITY]
    k_v, k_s = params[PARAM_VISCOUS], params[PARAM_STIFFNESS]
    k_e = unit * pouch * pouch
    stroke = arc * q + _REST_LENGTH - 1.0
    force = (k_e * z1 - k_g * x1 - k_s * stroke * x1 - x1 * x2 * rate * rate
             - k_v * s * z1 * z1 * rate)
    force_alpha = (k_e * z2 - k_g * x2 - k_s * (x1 * x1 + stroke * x2)
                   - (x2 * x2 + x1 * x3) * rate * rate
                   - k_v * (s1 * z1 * z1 + 2.0 * s * z1 * z2) * rate
                   - 2.0 * k_e * cap1 / cap * z1)
    inv = 1.0 / (x1 * x1)
    return (rate, force * inv, f2, (force_alpha - 2.0 * force * x2 / x1) * inv,
            (-2.0 * x1 * x2 * rate - k_v * s * z1 * z1) * inv,
            2.0 * unit * pouch / cap * z1 * inv, g_alpha, g_charge)


@_jit
def charged_rates(alpha, rate, charge, voltage, params, frozen):
    """Return (alpha', alpha'', Q') in rad/s, rad/s^2 and A; ``frozen``: resting on a stop."""
    terms = _geometry(alpha)
    x1, x2, _, z1, _, s, _, arc, q, _, _ = terms
    pouch = charge / _capacitance_of(terms, params)[0]
    f2 = amplifier_current(voltage, pouch, params) - params[PARAM_LEAKAGE] * pouch
    if frozen:
        return 0.0, 0.0, f2
    k_e = params[PARAM_ELECTROSTATIC] * pouch * pouch
    stroke = arc * q + _REST_LENGTH - 1.0
    force = (k_e * z1 - params[PARAM_GRAVITY] * x1 - params[PARAM_STIFFNESS] * stroke * x1
             - x1 * x2 * rate * rate - params[PARAM_VISCOUS] * s * z1 * z1 * rate)
    return rate, force / (x1 * x1), f2


@_jit
def _solve3(r0, r1, r2, c, a_rate, a_charge, g_alpha, d3, det, frozen):
    """Solve (I / (h gamma) - J) K = r for the charged model's Jacobian structure."""
    if frozen:
        return 0.0, 0.0, r2 / d3
    k0 = ((c - a_rate) * r0 + r1 + a_charge * r2 / d3) / det
    return k0, c * k0 - r0, (r2 + g_alpha * k0) / d3


@_jit
def rodas4_charged(alpha, rate, charge, h, voltage, params, frozen):
    """
    One RODAS4 step of length ``h`` (s) of (alpha, alpha', Q) under ``voltage`` (V).

    Returns (alpha, alpha', Q, their three errors, nu) at the end; nu as in
    rodas4_step.  ``frozen``: the shell rests on a stop, only Q moves.
    """
    f0, f1, f2, a_alpha, a_rate, a_charge, g_alpha, g_charge = charged_jacobian(
        alpha, rate, charge, voltage, params, frozen)
    c = 1.0 / (h * _GAMMA)
    inv_h = 1.0 / h
    d3 = c - g_charge
    det = c * (c - a_rate) - a_alpha - a_charge * g_alpha / d3
    k = np.empty((6, 3))
    k[0, 0], k[0, 1], k[0, 2] = _solve3(f0, f1, f2, c, a_rate, a_charge, g_alpha, d3, det,
                                        frozen)
    y0, y1, y2 = alpha, rate, charge
    for stage in range(1, 6):
        y0, y1, y2 = alpha, rate, charge
        r0 = r1 = r2 = 0.0
        for j in range(stage):
            a, b = _A[stage, j], _C[stage, j] * inv_h
            y0 += a * k[j, 0]
            y1 += a * k[j, 1]
            y2 += a * k[j, 2]
            r0 += b * k[j, 0]
            r1 += b * k[j, 1]
            r2 += b * k[j, 2]
        e0, e1, e2 = charged_rates(y0, y1, y2, voltage, params, frozen)
        k[stage, 0], k[stage, 1], k[stage, 2] = _solve3(e0 + r0, e1 + r1, e2 + r2, c, a_rate,
                                                        a_charge, g_alpha, d3, det, frozen)
    return (y0 + k[5, 0], y1 + k[5, 1], y2 + k[5, 2], k[5, 0], k[5, 1], k[5, 2],
            abs(a_rate) + math.sqrt(abs(a_alpha)))


@_jit
def _attempt_charged(alpha, rate, charge, h, voltage, params, frozen):
    """One step of the charged model: (alpha, alpha', Q, error norm; <= 1 to accept)."""
    alpha_new, rate_new, charge_new, err_alpha, err_rate, err_charge, nu = rodas4_charged(
        alpha, rate, charge, h, voltage, params, frozen)
    rtol = params[PARAM_RTOL]
    ec = err_charge / (params[PARAM_CHARGE_ATOL]
                       + CHARGE_RTOL * rtol * max(abs(charge), abs(charge_new)))
    if frozen:
        return alpha_new, rate_new, charge_new, abs(ec)
    scale = params[PARAM_ATOL] + rtol * max(abs(alpha), abs(alpha_new))
    ea = err_alpha / scale
    eb = err_rate / (scale * nu)
    return alpha_new, rate_new, charge_new, math.sqrt((ea * ea + eb * eb + ec * ec) / 3.0)


@_jit
def _held_charged(alpha, charge, contact, params):
    """Whether the shell on a stop stays there under its charge ``charge`` (C)."""
    pouch = charge / capacitance(alpha, params)[0]
    return _held_on_stop(alpha, contact, params[PARAM_ELECTROSTATIC] * pouch * pouch,
                         params[PARAM_GRAVITY], params[PARAM_STIFFNESS])


@_jit
def _release(alpha, charge, length, voltage, params, contact):
    """Return (time s within a frozen step, Q C there) when the charge lifts the shell off."""
    lo, hi = 0.0, length
    for _ in range(48):
        middle = 0.5 * (lo + hi)
        if _held_charged(alpha, rodas4_charged(alpha, 0.0, charge, middle, voltage, params,
                                               True)[2], contact, params):
            lo = middle
        else:
            hi = middle
    return hi, rodas4_charged(alpha, 0.0, charge, hi, voltage, params, True)[2]


@_jit
def _impact_charged(alpha, rate, charge, alpha_end, rate_end, h, level, beyond, voltage,
                    params):
    """(Step length s to the first crossing of ``level`` rad, Q C there); see _crossing."""
    length = _interpolated_crossing(alpha, rate, alpha_end, rate_end, h, level, beyond)
    for _ in range(8):
        a, b, q, _, _, _, _ = rodas4_charged(alpha, rate, charge, length, voltage, params, False)
        miss = a - level
        if abs(miss) <= 1e-14 or b == 0.0:
            break
        length = min(max(length - miss / b, 1e-3 * length), h)
    return length, rodas4_charged(alpha, rate, charge, length, voltage, params, False)[2]


@_jit
def advance_charged(state, params, dt, voltage):
    """advance() of the charged model: (alpha, alpha', Q), the charge moving on a stop too."""
    t, alpha, rate = state[STATE_TIME], state[STATE_ALPHA], state[STATE_RATE]
    h, contact, charge = state[STATE_STEP], state[STATE_CONTACT], state[STATE_CHARGE]
    target = t + dt
    rejected = False
    steps = 0
    while t < target:
        if contact != CONTACT_NONE and not _held_charged(alpha, charge, contact, params):
            contact = CONTACT_NONE
        steps += 1
        if steps > _MAX_STEPS or not h > 0.0:
            return FAILED
        remaining = target - t
        clipped = h >= remaining
        length = remaining if clipped else h
        frozen = contact != CONTACT_NONE
        alpha_new, rate_new, charge_new, error = _attempt_charged(
            alpha, rate, charge, length, voltage, params, frozen)
        if not error <= 1.0:        # also NaN
            h = length * _factor(error, False)
            rejected = True
            continue
        factor = _factor(error, rejected)
        rejected = False
        proposal = length * factor
        h = max(h, proposal) if clipped and factor >= 1.0 else proposal
        end = target if clipped else t + length
        if frozen:
            if not _held_charged(alpha, charge_new, contact, params):
                length, charge_new = _release(alpha, charge, length, voltage, params, contact)
                end = target if clipped and length >= remaining else t + length
                contact = CONTACT_NONE
            t, charge = end, charge_new
            continue
        stop, beyond = _stop_crossed(alpha, rate, alpha_new, rate_new, length)
        if stop == 0.0:
            t, alpha, rate, charge = end, alpha_new, rate_new, charge_new
            continue
        if alpha == stop:
            # Lifted, yet back on the stop within the step: it rests over the step.
            t, charge = end, charge_new
        else:
            impact, charge = _impact_charged(alpha, rate, charge, alpha_new, rate_new, length,
                                             stop, beyond, voltage, params)
            t = target if clipped and impact >= length else t + impact
        alpha, rate = stop, 0.0
        contact = CONTACT_LOW if stop == _LOW else CONTACT_HIGH
    _store(state, t, alpha, rate, h, contact)
    state[STATE_CHARGE] = charge
    state[STATE_CURRENT] = amplifier_current(voltage, charge / capacitance(alpha, params)[0],
                                             params)
    return OK


@_jit
def _store(state, t, alpha, rate, h, contact):
    """Write time (s), alpha (rad), rate (rad/s), step (s) and contact into ``state``."""
    state[STATE_TIME] = t
    state[STATE_ALPHA] = alpha
    state[STATE_RATE] = rate
    state[STATE_STEP] = h
    state[STATE_CONTACT] = contact


@_jit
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


@_jit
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


@_jit
def advance_sample(state, params, dt, voltage):
    """Call advance() under ``voltage`` (V), then update_outputs(); return advance()'s status."""
    status = advance(state, params, dt, voltage)
    update_outputs(state, params)
    return status


@_jit
def run_history(state, params, times, voltages, stroke, velocity, strain):
    """
    Sample the model at ``times`` (s), holding voltages[k] (V) over [t_k, t_k+1).

    Writes stroke (m), velocity (m/s) and strain at every time, starting from
    ``state`` at times[0]; returns -1, or the sample k whose advance failed.
    """
    update_outputs(state, params)
    for k in range(times.size):
        if k > 0 and advance_sample(state, params, times[k] - times[k - 1],
                                    voltages[k - 1]) != OK:
            return k - 1
        stroke[k] = state[STATE_STROKE]
        velocity[k] = state[STATE_VELOCITY]
        strain[k] = state[STATE_STRAIN]
    return -1


@_jit
def run_histories(states, params, times, voltages, stroke, velocity, strain, failures):
    """run_history() for every actuator (row); failures[i] is its return."""
    for i in range(states.shape[0]):
        failures[i] = run_history(states[i], params[i], times, voltages[i],
                                  stroke[i], velocity[i], strain[i])


@_jit
def advance_each(states, params, dt, voltages):
    """advance_sample() for every actuator (row) on one core; returns how many failed."""
    failed = 0
    for i in range(states.shape[0]):
        failed += advance_sample(states[i], params[i], dt, voltages[i])
    return failed


@_jit
def first_passage(alpha, params, squared_voltage, level, time_limit, first_step):
    """
    Time (s) from rest at ``alpha`` (rad) to the first crossing of ``level`` (rad).

    The voltage (its square, V^2) is held; NaN when the crossing is not reached
    within ``time_limit`` s.  The level must lie between alpha and the stop
    that the motion heads for, so no stop is met on the way.
    """
    k_g = params[PARAM_GRAVITY]
    k_e = params[PARAM_ELECTROSTATIC] * squared_voltage
    k_v = params[PARAM_VISCOUS]
    k_s = params[PARAM_STIFFNESS]
    rising = level > alpha
    rate = 0.0
    t = 0.0
    h = first_step
    rejected = False
    for _ in range(_MAX_STEPS):
        if not (t < time_limit and h > 0.0):
            break
        alpha_new, rate_new, error = _attempt(alpha, rate, h, k_e, k_g, k_v, k_s, params)
        if not error <= 1.0:
            h *= _factor(error, False)
            rejected = True
            continue
        if alpha_new >= level if rising else alpha_new <= level:
            return t + _crossing(alpha, rate, alpha_new, rate_new, h, level, 1.0, k_e, k_g,
                                 k_v, k_s)
        t += h
        alpha, rate = alpha_new, rate_new
        h *= _factor(error, rejected)
        rejected = False
    return math.nan


@_jit
def transition_times(params, squared_voltages, alpha_eq, rise_levels, fall_levels,
                     time_limits, first_steps, out):
    """
    Rise and fall times (s) of every actuator (row of params).

    The rise runs from rest, unzipped, under the voltage to rise_levels; the
    fall from rest at alpha_eq, at 0 V, down to fall_levels (rad).  Row i of
    ``out`` gets (t_R, t_F); NaN past time_limits[i].
    """
    for i in range(params.shape[0]):
        out[i, 0] = first_passage(_LOW, params[i], squared_voltages[i], rise_levels[i],
                                  time_limits[i], first_steps[i])
        out[i, 1] = first_passage(alpha_eq[i], params[i], 0.0, fall_levels[i],
                                  time_limits[i], first_steps[i])


_ONE, _TWO = 'f8[:]', 'f8[:, :]'
ENTRY_POINTS = {
    'run_history': f'i8({_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE})',
    'run_histories': f'void({_TWO}, {_TWO}, {_ONE}, {_TWO}, {_TWO}, {_TWO}, {_TWO}, i8[:])',
    'advance_sample': f'i8({_ONE}, {_ONE}, f8, f8)',
    'advance_each': f'i8({_TWO}, {_TWO}, f8, {_ONE})',
    'update_outputs': f'void({_ONE}, {_ONE})',
    'pouch_capacitance': f'f8(f8, {_ONE})',
    'transition_times': f'void({_TWO}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_TWO})',
}
"""The kernels that Python calls, and their numba signatures: what the ahead-of-time build has."""

if AHEAD_OF_TIME:
    globals().update({name: getattr(_compiled, name) for name in ENTRY_POINTS})


CHARGE_ATOL = 1e-4
"""Absolute local error target of the charge, V times the zipped pouch's capacitance."""

CHARGE_RTOL = 100.0
"""
The charge's relative local error target, in units of the step's (PARAM_RTOL).

Looser than alpha's: a charging time near the sample period otherwise costs
resolving each sample's new RC transient to 1e-6; at 1e-4 the stroke still
follows the reference to 1e-5 of its largest value (bench/bench_extensions.py).
"""


def parameters(actuator, rtol=RTOL, atol=ATOL):
    """
    Return the parameter array of ``actuator`` (hasel_ros.model.actuator.Actuator).

    Its extensions are taken as one pouch's: for a stack, pass the stack's
    model_pouch (hasel_ros.model.actuator.PouchStack).
    """
    unit = actuator.coefficients(1.0)
    result = np.zeros(PARAM_SIZE)
    result[PARAM_GRAVITY] = unit.gravity
    result[PARAM_ELECTROSTATIC] = unit.electrostatic
    result[PARAM_VISCOUS] = unit.viscous
    result[PARAM_RTOL] = rtol
    result[PARAM_ATOL] = atol
    result[PARAM_LENGTH] = actuator.length
    result[PARAM_STIFFNESS] = actuator.stiffness / actuator.load_mass
    if actuator.charging:
        result[PARAM_CONDUCTANCE] = 1.0 / actuator.source_resistance
        result[PARAM_CURRENT_LIMIT] = actuator.current_limit or math.inf
        if actuator.leakage_resistance > 0.0:
            result[PARAM_LEAKAGE] = 1.0 / actuator.leakage_resistance
        zipped = actuator.zipped_capacitance
        result[PARAM_ZIPPED_CAPACITANCE] = 2.0 * zipped
        result[PARAM_FRINGE_CAPACITANCE] = (0.5 * dynamics.VACUUM_PERMITTIVITY
                                            * LIQUID_PERMITTIVITY * actuator.width)
        result[PARAM_FRINGE_RATIO] = (actuator.length * actuator.relative_permittivity
                                      / (actuator.effective_thickness * LIQUID_PERMITTIVITY))
        result[PARAM_CHARGE_ATOL] = CHARGE_ATOL * zipped
    return result


def rest_state(first_step):
    """Return the state at rest, unzipped, uncharged, at time 0; ``first_step`` s: first trial."""
    result = np.zeros(STATE_SIZE)
    result[STATE_ALPHA] = _LOW
    result[STATE_STEP] = first_step
    result[STATE_CONTACT] = CONTACT_LOW
    result[STATE_VOLTAGE] = result[STATE_CURRENT] = math.nan
    return result


def _warm_up_parameters():
    """Parameters of a small charged actuator: the kernels' every path, for warm_up."""
    result = np.zeros((1, PARAM_SIZE))
    result[0, :PARAM_STIFFNESS] = (245.0, 1e-5, 10.0, RTOL, ATOL, 0.04)
    result[0, PARAM_CONDUCTANCE:] = (1e-6, math.inf, 0.0, 1e-9, 1e-12, 100.0, 1e-13)
    return result


def warm_up(batch=False):
    """
    Compile, or load from the on-disk cache, the kernels of the stepper (and of the batch).

    The first call of a kernel in a process otherwise does it: seconds with a
    cold cache, a fraction of a second with a warm one, nothing with the
    ahead-of-time build (AHEAD_OF_TIME).  Call it before the first
    time-critical sample.
    """
    params = _warm_up_parameters()
    states = rest_state(1e-4)[np.newaxis, :]
    times = np.array([0.0, 1e-3])
    volts = np.full((1, 2), 6e3)
    out = np.empty((3, 1, 2))
    outputs(_LOW, 0.0, 0.04)
    pouch_capacitance(1.0, params[0])
    run_history(states[0], params[0], times, volts[0], out[0, 0], out[1, 0], out[2, 0])
    advance_sample(states[0], params[0], 1e-3, 6e3)
    if batch:
        failures = np.empty(1, dtype=np.int64)
        run_histories(states, params, times, volts, out[0], out[1], out[2], failures)
        advance_each(states, params, 1e-3, volts[:, 0])
        level = np.array([0.5])
        transition_times(params, volts[:, 0] ** 2, level, level, level, level, level,
                         np.empty((1, 2)))


def warm_up_batch_stepper():
    """
    Compile (or load) only the kernels that hasel_ros.model.ensemble.BatchSimulator steps with.

    What the plant needs before its first sample: a fraction of warm_up(batch=True).
    """
    params = _warm_up_parameters()
    states = rest_state(1e-4)[np.newaxis, :]
    update_outputs(states[0], params[0])
    advance_each(states, params, 1e-3, np.array([6e3]))
