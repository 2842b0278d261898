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
RODAS4 (Hairer and Wanner, Solving ODEs II, sec. IV.7) on the kernels' equation of motion.

A 6-stage Rosenbrock method of order 4 with an embedded order-3 error
estimate, with the analytic Jacobian of (alpha, alpha') (of (alpha, alpha',
Q) with the charge, hasel_ros.model.kernels), so each stage is one
closed-form 2x2 (3x3) solve and no Newton iteration.  It is L-stable and
stiffly accurate: the viscous regime, where the velocity relaxes up to ~1e5
times faster than the stroke moves, takes steps sized by the motion, not by
the relaxation.  Its fourth order keeps the ringing of the inertial regime
in phase at a few steps per period.  Here: the tableau, one step and its
error norm (attempt, attempt_charged), the step-size factor, and the step's
cubic Hermite interpolant with which a crossing is located (crossing,
stop_crossed); hasel_ros.model.stepping drives them.
"""

import math

import numpy as np

from hasel_ros.model.compiled import jit
from hasel_ros.model.kernels import (
    _HIGH,
    _LOW,
    acceleration,
    charged_jacobian,
    charged_rates,
    jacobian,
    PARAM_ATOL,
    PARAM_CHARGE_ATOL,
    PARAM_RTOL,
)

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

CHARGE_RTOL = 100.0
"""
The charge's relative local error target, in units of the step's (PARAM_RTOL).

Looser than alpha's: a charging time near the sample period otherwise costs
resolving each sample's new RC transient to 1e-6; at 1e-4 the stroke still
follows the reference to 1e-5 of its largest value (bench/bench_extensions.py).
"""


@jit
def _stage(r0, r1, c, f_alpha, f_rate, det):
    # Solves [[c, -1], [-f_alpha, c - f_rate]] K = r.
    return ((c - f_rate) * r0 + r1) / det, (f_alpha * r0 + c * r1) / det


@jit
def rodas4_step(alpha, rate, h, k_e, params):
    """
    One RODAS4 step of length ``h`` (s) from (alpha, alpha').

    Returns (alpha, alpha', error of alpha, error of alpha', nu) at the end,
    with nu = |d alpha''/d alpha'| + |d alpha''/d alpha|^(1/2) (1/s), the rate at
    which a velocity error turns into an error of alpha.
    """
    accel, f_alpha, f_rate = jacobian(alpha, rate, k_e, params)
    c = 1.0 / (h * _GAMMA)
    det = c * (c - f_rate) - f_alpha
    inv_h = 1.0 / h
    # stage 1
    a1, b1 = _stage(rate, accel, c, f_alpha, f_rate, det)
    # stage 2
    ya = alpha + _A21 * a1
    yb = rate + _A21 * b1
    a2, b2 = _stage(yb + _C21 * a1 * inv_h,
                    acceleration(ya, yb, k_e, params) + _C21 * b1 * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 3
    ya = alpha + _A31 * a1 + _A32 * a2
    yb = rate + _A31 * b1 + _A32 * b2
    a3, b3 = _stage(yb + (_C31 * a1 + _C32 * a2) * inv_h,
                    acceleration(ya, yb, k_e, params) + (_C31 * b1 + _C32 * b2) * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 4
    ya = alpha + _A41 * a1 + _A42 * a2 + _A43 * a3
    yb = rate + _A41 * b1 + _A42 * b2 + _A43 * b3
    a4, b4 = _stage(yb + (_C41 * a1 + _C42 * a2 + _C43 * a3) * inv_h,
                    acceleration(ya, yb, k_e, params)
                    + (_C41 * b1 + _C42 * b2 + _C43 * b3) * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 5
    ya = alpha + _A51 * a1 + _A52 * a2 + _A53 * a3 + _A54 * a4
    yb = rate + _A51 * b1 + _A52 * b2 + _A53 * b3 + _A54 * b4
    a5, b5 = _stage(yb + (_C51 * a1 + _C52 * a2 + _C53 * a3 + _C54 * a4) * inv_h,
                    acceleration(ya, yb, k_e, params)
                    + (_C51 * b1 + _C52 * b2 + _C53 * b3 + _C54 * b4) * inv_h,
                    c, f_alpha, f_rate, det)
    # stage 6 (stiffly accurate: its state is the embedded solution)
    ya = ya + a5
    yb = yb + b5
    a6, b6 = _stage(yb + (_C61 * a1 + _C62 * a2 + _C63 * a3 + _C64 * a4 + _C65 * a5) * inv_h,
                    acceleration(ya, yb, k_e, params)
                    + (_C61 * b1 + _C62 * b2 + _C63 * b3 + _C64 * b4 + _C65 * b5) * inv_h,
                    c, f_alpha, f_rate, det)
    return ya + a6, yb + b6, a6, b6, abs(f_rate) + math.sqrt(abs(f_alpha))


@jit
def attempt(alpha, rate, h, k_e, params):
    """
    One step of length h (s): (alpha, alpha', error norm; <= 1 to accept).

    The norm measures both errors in radians of alpha: the velocity's divided
    by nu, so that the fast, stiff relaxation of the velocity in the viscous
    regime is not resolved for its own sake, while the ringing inertial
    regime is held to an energy-like norm (alpha, alpha' / omega).
    """
    alpha_new, rate_new, err_alpha, err_rate, nu = rodas4_step(alpha, rate, h, k_e, params)
    scale = params[PARAM_ATOL] + params[PARAM_RTOL] * max(abs(alpha), abs(alpha_new))
    ea = err_alpha / scale
    eb = err_rate / (scale * nu)
    return alpha_new, rate_new, math.sqrt(0.5 * (ea * ea + eb * eb))


@jit
def step_factor(error, after_rejection):
    """Factor on the step length for the next step, from this step's error norm."""
    if not error == error:      # NaN: the step blew up
        return 0.1
    factor = 6.0 if error < 1e-10 else min(6.0, max(0.2, 0.9 * error ** -0.25))
    return min(factor, 1.0) if after_rejection else factor


@jit
def _hermite(alpha, rate, alpha_end, rate_end, h, theta):
    """Return the cubic Hermite interpolant of a step of length h (s) at a fraction theta, rad."""
    t2 = theta * theta
    t3 = t2 * theta
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * alpha + (t3 - 2.0 * t2 + theta) * h * rate
            + (3.0 * t2 - 2.0 * t3) * alpha_end + (t3 - t2) * h * rate_end)


@jit
def interpolated_crossing(alpha, rate, alpha_end, rate_end, h, level, beyond):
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


@jit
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


@jit
def crossing(alpha, rate, alpha_end, rate_end, h, level, beyond, k_e, params):
    """
    Step length (s) from (alpha, rate) to the first crossing of ``level`` (rad).

    The step of length h ends at (alpha_end, rate_end); its interpolant is
    past the level at the fraction ``beyond`` and not at 0.  The root on the
    interpolant is refined by Newton on the step length with the method itself.
    """
    length = interpolated_crossing(alpha, rate, alpha_end, rate_end, h, level, beyond)
    for _ in range(8):
        a, b, _, _, _ = rodas4_step(alpha, rate, length, k_e, params)
        miss = a - level
        if abs(miss) <= 1e-14 or b == 0.0:
            break
        length = min(max(length - miss / b, 1e-3 * length), h)
    return length


@jit
def stop_crossed(alpha, rate, alpha_new, rate_new, h):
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


@jit
def _solve3(r0, r1, r2, c, a_rate, a_charge, g_alpha, d3, det, frozen):
    """Solve (I / (h gamma) - J) K = r for the charged model's Jacobian structure."""
    if frozen:
        return 0.0, 0.0, r2 / d3
    k0 = ((c - a_rate) * r0 + r1 + a_charge * r2 / d3) / det
    return k0, c * k0 - r0, (r2 + g_alpha * k0) / d3


@jit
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


@jit
def attempt_charged(alpha, rate, charge, h, voltage, params, frozen):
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
