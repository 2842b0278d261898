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
Geometry and statics of a Peano-HASEL pouch (Rothemund et al., PNAS 2020).

The liquid-filled part of the shell is two circular arcs of equal length,
each subtending ``2 alpha``; the fill volume is ``w L^2 / (4 pi)``, so the
shell is a circle when fully zipped.  Every length here is given as a
fraction of the shell length ``L`` (multiply by ``L`` for metres); the
generalized coordinate ``alpha`` is in radians and is confined to
``[ALPHA_UNZIPPED, ALPHA_ZIPPED]``.

Functions take floats or numpy arrays; a Python float is computed with ``math``
(the controller's per-sample work), an array with numpy.
"""

import math

import numpy as np

ALPHA_ZIPPED = 0.5 * math.pi
"""Half-angle of the fully zipped shell (circular cross-section), rad."""


def _unzipped_residual(alpha):
    # z(alpha) = 0  <=>  alpha^2 = pi (2 alpha - sin 2 alpha)
    return alpha * alpha - math.pi * (2.0 * alpha - math.sin(2.0 * alpha))


def _bisect(function, low, high):
    """Return the root of ``function`` between ``low`` and ``high`` (a sign change), to 1 ulp."""
    low_sign = function(low) > 0.0
    while True:
        middle = 0.5 * (low + high)
        if middle in (low, high):
            return middle
        if (function(middle) > 0.0) == low_sign:
            low = middle
        else:
            high = middle


ALPHA_UNZIPPED = _bisect(_unzipped_residual, 0.1, 1.0)
"""Half-angle of the taut, unzipped shell (z = 0), rad (0.241535...)."""

REST_LENGTH = math.sin(ALPHA_UNZIPPED) / ALPHA_UNZIPPED
"""Rest length l0 of the unzipped actuator along the load, in units of L."""

PHI_ZIPPING_THRESHOLD = 4.0 * (1.0 - math.cos(ALPHA_UNZIPPED)) / math.cos(ALPHA_UNZIPPED)
"""Dimensionless voltage below which the electrodes do not zip (0.11958)."""


def _library(alpha):
    """Return math for a Python float (no numpy overhead on one number), else numpy."""
    return math if type(alpha) is float else np


def arc_length(alpha):
    """Unzipped arc length l(alpha) per film, in units of L."""
    library = _library(alpha)
    return alpha / library.sqrt(math.pi * (2.0 * alpha - library.sin(2.0 * alpha)))


def zipped_length(alpha):
    """Zipped length z(alpha) = L - l(alpha), in units of L."""
    return 1.0 - arc_length(alpha)


def actuator_length(alpha):
    """Length lambda(alpha) of the actuator along the load, in units of L."""
    return zipped_length(alpha) + arc_length(alpha) * _library(alpha).sin(alpha) / alpha


def stroke(alpha):
    """Stroke x = l0 - lambda(alpha), in units of L (positive = contraction)."""
    return REST_LENGTH - actuator_length(alpha)


def strain(alpha):
    """Actuation strain e = x / l0 (dimensionless)."""
    return stroke(alpha) / REST_LENGTH


def _float_strain(alpha):
    """strain(alpha) of one Python float: its operations in its order, inlined with math."""
    length = alpha / math.sqrt(math.pi * (2.0 * alpha - math.sin(2.0 * alpha)))
    return (REST_LENGTH - ((1.0 - length) + length * math.sin(alpha) / alpha)) / REST_LENGTH


MAX_STRAIN = float(strain(ALPHA_ZIPPED))
"""Strain of the fully zipped actuator (0.1737)."""


def derivatives(alpha):
    """
    Return ``(x', x'', z')``, the alpha-derivatives that the equation of motion needs.

    All in units of L per radian (x'' per radian squared).  Scalar floats only:
    this is the inner loop of the integrator.
    """
    sin_a = math.sin(alpha)
    cos_a = math.cos(alpha)
    sin_2a = 2.0 * sin_a * cos_a
    d = 2.0 * alpha - sin_2a                  # D(alpha); l = alpha / sqrt(pi D)
    d1 = 4.0 * sin_a * sin_a                  # D'
    d2 = 4.0 * sin_2a                         # D''
    inv_sqrt = 1.0 / math.sqrt(math.pi * d)
    # p = l / L and its derivatives
    p = alpha * inv_sqrt
    p1 = inv_sqrt * (1.0 - 0.5 * alpha * d1 / d)
    p2 = inv_sqrt * (-d1 / d + alpha * (0.75 * d1 * d1 / (d * d) - 0.5 * d2 / d))
    # q = 1 - sin(alpha)/alpha, so that x = p q + const
    q = 1.0 - sin_a / alpha
    q1 = (sin_a - alpha * cos_a) / (alpha * alpha)
    q2 = (alpha * alpha * sin_a - 2.0 * sin_a + 2.0 * alpha * cos_a) / alpha ** 3
    x1 = p1 * q + p * q1
    x2 = p2 * q + 2.0 * p1 * q1 + p * q2
    return x1, x2, -p1


def dissipation_shape(alpha):
    """Shape factor s(alpha) = sin^2(alpha) / (alpha - sin(2 alpha)/2) of eq. 8."""
    return np.sin(alpha) ** 2 / (alpha - 0.5 * np.sin(2.0 * alpha))


def elastic_phi(alpha, kappa):
    """
    Return the phi whose equilibrium is at ``alpha`` (rad), stiffness ratio ``kappa``.

    phi = 4 (x' / z') (1 + sum_n kappa_n (x / L)^n) with x' / z' = (1 - cos alpha) / cos alpha:
    the load and the restoring force against the electrostatic force.  ``kappa``:
    one ratio (kappa_1 = stiffness L / (M g)) or a sequence (kappa_1, kappa_2,
    ...) of the mechanical terms' powers (Actuator.elastic_ratio).  kappa = 0
    gives the paper's closed form.
    """
    if type(alpha) is not float:
        alpha = np.asarray(alpha, dtype=float)
    library = _library(alpha)
    closed = 4.0 * (1.0 - library.cos(alpha)) / library.cos(alpha)
    ratios = kappa if type(kappa) is tuple else tuple(np.atleast_1d(kappa).tolist())
    if not any(ratios):
        return closed
    x = stroke(alpha)
    restoring = sum(ratio * x ** power for power, ratio in enumerate(ratios, 1) if ratio)
    return closed * (1.0 + restoring)


def equilibrium_alpha(phi, kappa=0.0):
    """
    Zipped equilibrium alpha_eq for dimensionless voltage phi, stiffness ratio ``kappa``.

    kappa = 0 (no stiffness): the closed form arccos(4 / (4 + phi)); otherwise
    the root of elastic_phi(alpha, kappa) = phi, by bisection to the last bit.
    Below the zipping threshold (the same with stiffness: the stroke is zero
    there) the shell stays at ALPHA_UNZIPPED.
    """
    phi = np.asarray(phi, dtype=float)
    if np.any(kappa):
        low = np.full(phi.shape, ALPHA_UNZIPPED)
        high = np.full(phi.shape, ALPHA_ZIPPED * (1.0 - 1e-15))
        for _ in range(64):
            middle = 0.5 * (low + high)
            above = elastic_phi(middle, kappa) > phi
            high = np.where(above, middle, high)
            low = np.where(above, low, middle)
        alpha = 0.5 * (low + high)
    else:
        alpha = np.arccos(4.0 / (4.0 + np.maximum(phi, 0.0)))
    result = np.where(phi < PHI_ZIPPING_THRESHOLD, ALPHA_UNZIPPED, alpha)
    return float(result) if result.ndim == 0 else result


def equilibrium_strain(phi, kappa=0.0):
    """Zipped equilibrium strain e_eq(phi) (dimensionless), stiffness ratio ``kappa``."""
    return strain(equilibrium_alpha(phi, kappa))


def alpha_at_strain(target_strain):
    """
    Inverse of strain on [ALPHA_UNZIPPED, ALPHA_ZIPPED]: the alpha (rad) of a strain.

    Takes a float or a numpy array of strains in [0, MAX_STRAIN] (else
    ValueError); 0 and MAX_STRAIN map to the ends exactly.  Bisection, not
    scipy (whose import takes 0.15-0.5 s), to the last bit: strain(alpha)
    increases monotonically; a float's inner loop is _float_strain (about 1 us a step).
    """
    target = np.asarray(target_strain, dtype=float)
    if not np.all((target >= 0.0) & (target <= MAX_STRAIN)):
        raise ValueError(
            f'strain {target_strain!r} is outside the reachable range [0, {MAX_STRAIN:.4f}]')
    if target.ndim == 0 and 0.0 < target < MAX_STRAIN:     # a float: 3x faster unvectorised
        value = float(target)
        return _bisect(lambda a: _float_strain(a) - value, ALPHA_UNZIPPED, ALPHA_ZIPPED)
    low = np.full(target.shape, ALPHA_UNZIPPED)
    high = np.full(target.shape, ALPHA_ZIPPED)
    while True:
        middle = 0.5 * (low + high)
        if np.all((middle == low) | (middle == high)):
            break
        above = strain(middle) > target
        high = np.where(above, middle, high)
        low = np.where(above, low, middle)
    alpha = np.where(target == 0.0, ALPHA_UNZIPPED,
                     np.where(target == MAX_STRAIN, ALPHA_ZIPPED, middle))
    return float(alpha) if alpha.ndim == 0 else alpha


def phi_for_strain(target_strain, kappa=0.0):
    """
    Inverse of equilibrium_strain: the dimensionless voltage giving ``target_strain``.

    ``kappa``: the stiffness ratio (elastic_phi).  Raises ValueError outside
    [0, MAX_STRAIN).  A zero strain maps to zero.
    """
    target = float(target_strain)
    if not 0.0 <= target < MAX_STRAIN:
        raise ValueError(
            f'strain {target!r} is outside the reachable range [0, {MAX_STRAIN:.4f})')
    if target == 0.0:
        return 0.0
    alpha = alpha_at_strain(target)
    if np.any(kappa):
        return float(elastic_phi(alpha, kappa))
    return 4.0 * (1.0 - math.cos(alpha)) / math.cos(alpha)
