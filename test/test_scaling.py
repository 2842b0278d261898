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

"""The scaling collapse of Fig. 4 and the model's two asymptotes."""

import math

import numpy as np
import pytest

from hasel_ros.model import geometry, prediction, transitions
from hasel_ros.model.actuator import Actuator
from hasel_ros.model.simulator import simulate


def twin(actuator, width, length, film_thickness, relative_permittivity, load_mass):
    """Return an actuator of other w, L, h, eps_r, M with the same phi and tau_v / tau_i."""
    draft = Actuator(width=width, length=length, film_thickness=film_thickness,
                     relative_permittivity=relative_permittivity, viscosity=1.0,
                     load_mass=load_mass)
    viscosity = actuator.tau_ratio / draft.tau_ratio  # tau_ratio is linear in mu
    return draft.with_values(viscosity=viscosity,
                             amplitude=draft.voltage_for_phi(actuator.phi()))


def normalized_times(actuator, on_periods):
    """t_R / tau_i and t_F / tau_i of a sampled step response, 500 samples per tau_i."""
    tau = actuator.tau_inertial
    times = np.arange(0.0, 2 * on_periods, 2e-3) * tau
    trajectory = simulate(actuator, times,
                          np.where(times < on_periods * tau, actuator.amplitude, 0.0))
    e_eq = actuator.equilibrium_strain()
    rise = transitions.rise_time(times, trajectory.strain, 0.0, e_eq)
    fall = transitions.fall_time(times, trajectory.strain, on_periods * tau, e_eq)
    return rise / tau, fall / tau


@pytest.mark.parametrize('viscosity, on_periods', [(0.96, 40.0), (4.6e-3, 20.0)])
def test_same_phi_and_tau_ratio_give_the_same_normalized_times(make_fig3, viscosity,
                                                               on_periods):
    base = make_fig3(viscosity)
    other = twin(base, width=0.06, length=0.015, film_thickness=12.0e-6,
                 relative_permittivity=3.7, load_mass=0.25)
    assert other.phi() == pytest.approx(base.phi(), rel=1e-12)
    assert other.tau_ratio == pytest.approx(base.tau_ratio, rel=1e-12)
    assert other.tau_inertial != pytest.approx(base.tau_inertial, rel=0.1)
    for a, b in zip(normalized_times(base, on_periods), normalized_times(other, on_periods)):
        assert a == pytest.approx(b, rel=1e-3)


def test_different_tau_ratio_does_not_collapse(make_fig3):
    # The same test must be able to fail: only phi kept, tau_v / tau_i halved.
    base = make_fig3(0.96)
    other = base.with_values(viscosity=0.48)
    assert normalized_times(base, 40.0)[1] != pytest.approx(
        normalized_times(other, 40.0)[1], rel=0.1)


def test_inertial_asymptote_is_free_fall():
    # Without damping the fall is a free fall of the load by 0.9 x_eq:
    # t_F / tau_i = sqrt(2 * 0.9 * e_eq * l0 / L)  (the paper's eq. 4, exactly).
    for phi in (0.5, 1.13, 4.0):
        e_eq = float(geometry.equilibrium_strain(phi))
        free_fall = math.sqrt(2 * 0.9 * e_eq * geometry.REST_LENGTH)
        assert prediction.inertial_limit(phi)[1] == pytest.approx(free_fall, rel=1e-7)


@pytest.mark.parametrize('phi', [0.5, 1.13, 4.0])
def test_fall_time_tends_to_the_inertial_constant(phi):
    constant = prediction.inertial_limit(phi)[1]
    for damping in (1e-8, 1e-7):
        assert prediction.normalized_transition_times(phi, damping)[1] == pytest.approx(
            constant, rel=1e-4)
    assert prediction.normalized_transition_times(phi, 1e-2)[1] > 1.1 * constant


@pytest.mark.parametrize('phi', [0.5, 1.13, 4.0])
def test_fall_time_over_tau_v_tends_to_the_viscous_constant(phi):
    eta = 2.85
    # quadrature of the inertia-free equation, independent of the ODE solver
    rise_constant, fall_constant = prediction.viscous_limit(phi, eta)
    for tau_ratio in (1e2, 1e3):
        rise, fall = prediction.normalized_transition_times(phi, eta * tau_ratio)
        assert fall / tau_ratio == pytest.approx(fall_constant, rel=1e-4)
        assert rise / tau_ratio == pytest.approx(rise_constant, rel=1e-4)
    assert prediction.normalized_transition_times(phi, eta * 1e-4)[1] / 1e-4 > (
        1.1 * fall_constant)


def test_regime_boundary_is_where_the_asymptotes_meet():
    phi, eta = 1.13, 2.85
    boundary = prediction.regime_boundary(phi, eta)
    inertial = prediction.inertial_limit(phi)[1]
    viscous = prediction.viscous_limit(phi, eta)[1]
    assert inertial == pytest.approx(viscous * boundary, rel=1e-12)
    # The paper measured the transition near 4e-4; the model's is the same order.
    assert 1e-4 < boundary < 1e-3
