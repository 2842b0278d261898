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

"""Model predictions: the shipped table, its accuracy, predict() and the regime."""

import dataclasses

import numpy as np
import pytest
from transition_reference import reference_transition_times

from hasel_ros.model import ensemble, geometry, integrator, prediction

COMPILED_RTOL = 100 * integrator.RTOL
"""
Relative accuracy asserted of the compiled transition times against the reference.

A hundred times the integrator's local error target, for the global error
that many steps accumulate; measured over the whole range of predict()
(phi in (threshold, PHI_MAX], damping in [0, DAMPING_MAX]) it is <= 9e-6
(near the zipping threshold, with the tolerance taken on the travel), and it
is far below the shipped table's own interpolation error (<= 5e-3), which
predict() accepts inside the table.
"""


def test_shipped_table_matches_the_model_at_its_nodes():
    # A table computed from an older model would fail here.
    table = prediction.shipped_table()
    rng = np.random.default_rng(7)
    for i, j in zip(rng.integers(0, table.phi.size, 6), rng.integers(0, table.damping.size, 6)):
        rise, fall = reference_transition_times(table.phi[i], table.damping[j])
        assert table.rise[i, j] == pytest.approx(rise, rel=1e-7)
        assert table.fall[i, j] == pytest.approx(fall, rel=1e-7)


def test_compiled_transition_times_match_the_reference():
    # Over the whole range of predict(), its ends and the zipping threshold included.
    rng = np.random.default_rng(3)
    phi = np.exp(rng.uniform(np.log(0.13), np.log(prediction.PHI_MAX), 10))
    damping = np.exp(rng.uniform(np.log(1e-9), np.log(prediction.DAMPING_MAX), 10))
    threshold = geometry.PHI_ZIPPING_THRESHOLD
    points = list(zip(phi, damping)) + [
        (prediction.PHI_MAX, 0.0), (prediction.PHI_MAX, prediction.DAMPING_MAX),
        (1.0001 * threshold, 0.0), (1.0001 * threshold, 1e-3),
        (1.0001 * threshold, prediction.DAMPING_MAX), (1.13, 2.85e-3)]
    rise, fall = ensemble.normalized_transition_times(*np.transpose(points))
    for k, point in enumerate(points):
        assert (rise[k], fall[k]) == pytest.approx(reference_transition_times(*point),
                                                   rel=COMPILED_RTOL)
        assert prediction.normalized_transition_times(*point) == (rise[k], fall[k])


@pytest.mark.parametrize('viscosity', [0.96, 4.6e-3, 9.5])
def test_transition_times_of_actuators_match_the_reference(make_fig3, viscosity):
    actuator = make_fig3(viscosity)
    rise, fall = ensemble.transition_times([actuator])
    reference = np.array(reference_transition_times(
        actuator.phi(), actuator.eta * actuator.tau_ratio)) * actuator.tau_inertial
    assert (rise[0], fall[0]) == pytest.approx(reference, rel=COMPILED_RTOL)


def test_lookup_between_nodes_is_within_one_percent():
    table = prediction.shipped_table()
    rng = np.random.default_rng(11)
    for _ in range(12):
        phi = float(np.exp(rng.uniform(np.log(0.3), np.log(5.0))))
        damping = 2.85 * float(np.exp(rng.uniform(np.log(1e-6), np.log(1e-1))))
        direct = prediction.normalized_transition_times(phi, damping)
        for looked_up, simulated in zip(table.lookup(phi, damping), direct):
            assert looked_up == pytest.approx(simulated, rel=1e-2)


def test_lookup_outside_the_table_is_refused():
    table = prediction.shipped_table()
    assert not table.covers(100.0, 1e-3)
    with pytest.raises(ValueError, match='outside'):
        table.lookup(100.0, 1e-3)


def test_predict_fig3(viscous, inertial):
    for actuator, regime in ((viscous, 'viscous'), (inertial, 'inertial')):
        result = prediction.predict(actuator)
        assert {'phi', 'tau_i', 'tau_v', 'tau_ratio', 'regime', 'e_eq', 't_rise',
                't_fall'} <= set(result.as_dict())
        assert result.as_dict()['t_rise'] == result.t_rise
        with pytest.raises(dataclasses.FrozenInstanceError):
            result.phi = 0.0
        assert result.regime == regime and result.source == 'table'
        rise, fall = prediction.normalized_transition_times(
            actuator.phi(), actuator.eta * actuator.tau_ratio)
        assert result.t_rise == pytest.approx(rise * actuator.tau_inertial, rel=1e-3)
        assert result.t_fall == pytest.approx(fall * actuator.tau_inertial, rel=1e-3)
        assert result.e_eq == pytest.approx(geometry.equilibrium_strain(actuator.phi()))


def test_predict_outside_the_table_simulates(viscous):
    result = prediction.predict(viscous, voltage=viscous.voltage_for_phi(20.0))
    assert result.source == 'simulation' and result.t_rise > 0.0


def test_predict_below_the_zipping_threshold(viscous):
    result = prediction.predict(viscous, voltage=100.0)
    assert result.e_eq == 0.0 and result.regime == 'unknown'
    assert result.t_rise is None and result.t_fall is None
    with pytest.raises(prediction.BelowZippingThreshold):
        prediction.normalized_transition_times(0.1, 1e-3)


def test_regime_follows_the_boundary(viscous):
    phi = viscous.phi()
    boundary = prediction.regime_boundary(phi, viscous.eta)
    scale = viscous.viscosity / viscous.tau_ratio
    just_viscous = viscous.with_values(viscosity=1.05 * boundary * scale)
    just_inertial = viscous.with_values(viscosity=0.95 * boundary * scale)
    assert prediction.predict(just_viscous).regime == 'viscous'
    assert prediction.predict(just_inertial).regime == 'inertial'


def test_predict_refuses_voltages_beyond_the_model_range(viscous):
    with pytest.raises(prediction.OutsideModelRange, match=r'phi = 3\.112e\+192 .* at most 1000'):
        prediction.predict(viscous, voltage=1e100)
    for voltage in (float('nan'), float('inf')):
        with pytest.raises(prediction.OutsideModelRange, match='phi'):
            prediction.predict(viscous, voltage=voltage)
    just_beyond = viscous.voltage_for_phi(1.01 * prediction.PHI_MAX)
    with pytest.raises(prediction.OutsideModelRange, match='phi'):
        prediction.predict(viscous, voltage=just_beyond)
    # At the limit the direct simulation still answers.
    at_limit = prediction.predict(viscous, voltage=viscous.voltage_for_phi(prediction.PHI_MAX))
    assert at_limit.source == 'simulation' and 0.0 < at_limit.t_rise < at_limit.t_fall


def test_predict_refuses_damping_beyond_the_model_range(viscous):
    # eta tau_v / tau_i = 2.85 * 1e3 * 1 * 1 / (1e-3 * sqrt(0.1)) ~ 9e6
    treacle = viscous.with_values(viscosity=1e3, width=1.0, length=1.0, load_mass=1e-3,
                                  gravity=0.1)
    with pytest.raises(prediction.OutsideModelRange, match=r'tau_v / tau_i = 9\.0\d*e\+06'):
        prediction.predict(treacle, voltage=treacle.voltage_for_phi(1.0))
    below_the_table = viscous.with_values(viscosity=1e-5, eta=1e-3)     # damping 1.3e-10
    result = prediction.predict(below_the_table)
    assert result.source == 'simulation' and result.regime == 'inertial'


def test_direct_simulation_has_a_time_limit(monkeypatch, viscous):
    # The bound is on simulated time, which the integrator respects.
    assert prediction.normalized_transition_times(20.0, 0.1)[1] < 10.0
    monkeypatch.setattr(ensemble, 'TIME_LIMIT', 1e-3)
    with pytest.raises(prediction.OutsideModelRange,
                       match=r'did not finish the rise within 0\.0034 tau_i of simulated time'):
        prediction.normalized_transition_times(20.0, 0.1)
    with pytest.raises(prediction.OutsideModelRange, match='simulated time'):
        prediction.predict(viscous, voltage=viscous.voltage_for_phi(20.0))
