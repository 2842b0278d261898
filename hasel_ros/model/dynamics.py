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
Equation of motion of a Peano-HASEL actuator (eqs. 6-8 of the paper).

With the generalized coordinate alpha (rad) and lengths in units of the shell
length L, Lagrange's equation with the viscous generalized force reads

    X'^2 alpha'' + X' X'' alpha'^2 + k_g X' - k_e Z' + k_v s(alpha) Z'^2 alpha' = 0

with ``k_g = g / L`` (1/s^2), ``k_e = eps0 eps_r w Phi^2 / (4 h M L)`` (1/s^2) and
``k_v = 24 eta mu w / M`` (1/s).  In units of tau_i = sqrt(L / g) these become
1, phi / 4 and 24 eta tau_v / tau_i, which is why the normalized transition
times depend only on (phi, tau_v / tau_i, eta).
"""

from dataclasses import dataclass
import math

from hasel_ros.model import geometry

VACUUM_PERMITTIVITY = 8.8541878128e-12
"""eps0, F/m."""


@dataclass(frozen=True)
class Coefficients:
    """The three rate constants of the equation of motion for one voltage."""

    gravity: float
    """k_g = g / L, 1/s^2."""

    electrostatic: float
    """k_e = eps0 eps_r w Phi^2 / (4 h M L), 1/s^2."""

    viscous: float
    """k_v = 24 eta mu w / M, 1/s."""


def acceleration(alpha, alpha_rate, coefficients):
    """
    Return alpha'' in rad/s^2 for the state (alpha in rad, alpha_rate in rad/s).

    Scalar floats only: the reference form of the paper's equation of motion,
    which the scipy references integrate (tools/make_transition_table.py, the
    tests' LSODA reference); hasel_ros.model.integrator has the compiled copy
    with the extensions, and test/test_integrator.py checks that they agree.
    """
    x1, x2, z1 = geometry.derivatives(alpha)
    s = math.sin(alpha) ** 2 / (alpha - 0.5 * math.sin(2.0 * alpha))
    force = (coefficients.electrostatic * z1 - coefficients.gravity * x1
             - x1 * x2 * alpha_rate * alpha_rate
             - coefficients.viscous * s * z1 * z1 * alpha_rate)
    return force / (x1 * x1)
