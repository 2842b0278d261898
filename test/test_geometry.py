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

"""Geometry and statics against doc/model.md and the paper."""

import math

import numpy as np
import pytest

from hasel_ros.model import geometry


def test_unzipped_state():
    assert geometry.ALPHA_UNZIPPED == pytest.approx(0.241535, abs=1e-6)
    assert float(geometry.zipped_length(geometry.ALPHA_UNZIPPED)) == pytest.approx(0, abs=1e-12)
    assert geometry.REST_LENGTH == pytest.approx(0.990305, abs=1e-6)
    assert float(geometry.stroke(geometry.ALPHA_UNZIPPED)) == pytest.approx(0, abs=1e-12)


def test_fully_zipped_state_is_a_circle():
    alpha = geometry.ALPHA_ZIPPED
    assert float(geometry.zipped_length(alpha)) == pytest.approx(0.5, abs=1e-12)
    # two half circles of circumference L/2 each: diameter L / pi
    assert float(geometry.actuator_length(alpha)) == pytest.approx(0.5 + 1 / math.pi, abs=1e-12)
    assert geometry.MAX_STRAIN == pytest.approx(0.1737, abs=5e-5)


def test_fill_volume_matches_the_two_arcs():
    # Area of two circular segments of arc length l subtending 2 alpha each
    # equals L^2 / (4 pi) at every alpha (incompressible liquid).
    for alpha in np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, 7):
        radius = geometry.arc_length(alpha) / (2 * alpha)
        area = radius ** 2 * (2 * alpha - math.sin(2 * alpha))
        assert area == pytest.approx(1 / (4 * math.pi), rel=1e-12)


@pytest.mark.parametrize('phi, strain_percent', [
    (0.5, 1.751), (1.0, 3.355), (1.13, 3.704), (2.0, 5.593), (4.0, 8.334), (8.0, 11.145)])
def test_equilibrium_strain_checked_values(phi, strain_percent):
    assert 100 * geometry.equilibrium_strain(phi) == pytest.approx(strain_percent, abs=6e-4)


def test_closed_form_solves_the_static_balance():
    # M g x'(alpha) = eps0 eps_r w Phi^2 / (4 h) z'(alpha)  <=>  X' = phi / 4 Z'
    for phi in (0.2, 1.13, 3.0, 20.0):
        x1, _, z1 = geometry.derivatives(geometry.equilibrium_alpha(phi))
        assert x1 == pytest.approx(phi / 4 * z1, rel=1e-12)


def test_zipping_threshold():
    assert geometry.PHI_ZIPPING_THRESHOLD == pytest.approx(0.1196, abs=1e-4)
    assert geometry.equilibrium_alpha(0.1) == geometry.ALPHA_UNZIPPED
    assert geometry.equilibrium_strain(0.11) == 0.0
    assert geometry.equilibrium_strain(0.13) > 0.0


def test_derivatives_match_finite_differences():
    step = 1e-5
    for alpha in np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED - step, 9):
        x1, x2, z1 = geometry.derivatives(alpha)
        x = [float(geometry.stroke(alpha + k * step)) for k in (-1, 0, 1)]
        z = [float(geometry.zipped_length(alpha + k * step)) for k in (-1, 1)]
        assert x1 == pytest.approx((x[2] - x[0]) / (2 * step), rel=1e-7)
        assert x2 == pytest.approx((x[2] - 2 * x[1] + x[0]) / step ** 2, rel=1e-4, abs=1e-5)
        assert z1 == pytest.approx((z[1] - z[0]) / (2 * step), rel=1e-7, abs=1e-9)


def test_strain_increases_with_alpha():
    alpha = np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, 200)
    assert np.all(np.diff(geometry.strain(alpha)) > 0)


def test_phi_for_strain_inverts_the_equilibrium():
    for phi in (0.2, 1.13, 5.0, 30.0):
        assert geometry.phi_for_strain(geometry.equilibrium_strain(phi)) == pytest.approx(
            phi, rel=1e-9)
    assert geometry.phi_for_strain(0.0) == 0.0
    with pytest.raises(ValueError, match='reachable'):
        geometry.phi_for_strain(0.2)
    with pytest.raises(ValueError, match='reachable'):
        geometry.phi_for_strain(-0.01)


def test_alpha_at_strain_inverts_the_strain():
    strains = np.linspace(0.0, geometry.MAX_STRAIN, 2001)
    alpha = geometry.alpha_at_strain(strains)
    np.testing.assert_allclose(geometry.strain(alpha), strains, rtol=0.0, atol=1e-12)
    assert alpha[0] == geometry.ALPHA_UNZIPPED and alpha[-1] == geometry.ALPHA_ZIPPED
    assert np.all(np.diff(alpha) > 0.0)
    for k in (0, 1, 777, 2000):     # a float gives a float, the array's value
        assert geometry.alpha_at_strain(float(strains[k])) == alpha[k]
        assert isinstance(geometry.alpha_at_strain(float(strains[k])), float)
    assert geometry.alpha_at_strain(strains.reshape(23, 87)).shape == (23, 87)
    for outside in (-1e-9, geometry.MAX_STRAIN * (1 + 1e-12), math.nan):
        with pytest.raises(ValueError, match='outside the reachable range'):
            geometry.alpha_at_strain(outside)


def test_a_float_gives_what_an_array_gives():
    """The math path of one Python float computes what numpy computes on an array."""
    alphas = np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, 101)[1:-1]
    kappa = (0.5, 2.0)
    for function in (geometry.arc_length, geometry.actuator_length, geometry.strain,
                     lambda a: geometry.elastic_phi(a, kappa),
                     lambda a: geometry.elastic_phi(a, 0.0)):
        values = function(alphas)
        for alpha, value in zip(alphas.tolist(), values):
            assert type(function(alpha)) is float
            assert function(alpha) == pytest.approx(float(value), rel=1e-15)
    strains = geometry.strain(alphas)
    assert np.array_equal([geometry.alpha_at_strain(float(e)) for e in strains],
                          geometry.alpha_at_strain(strains))
