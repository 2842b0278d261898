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

"""The compiled integrator against the LSODA reference, its invariants and its cache."""

import json
import os
from pathlib import Path
import subprocess
import sys

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from lsoda_reference import LsodaSimulator, mechanical_energy, reference_strokes
import numpy as np
import pytest
from voltage_histories import history

from hasel_ros.model import dynamics, geometry, integrator, transitions
from hasel_ros.model.actuator import compose, FILMS, SHELLS
from hasel_ros.model.simulator import ActuatorSimulator, simulate

REPO = Path(__file__).resolve().parent.parent


def _params(k_g, k_v, restoring=(0.0, 0.0, 0.0)):
    """Return a parameter array with k_g, k_v (1/s^2, 1/s) and the restoring c_1..c_3."""
    params = np.zeros(integrator.PARAM_SIZE)
    params[integrator.PARAM_GRAVITY] = k_g
    params[integrator.PARAM_VISCOUS] = k_v
    params[integrator.PARAM_RESTORING:integrator.PARAM_CONDUCTANCE] = restoring
    return params


@pytest.mark.parametrize('restoring', [(0.0, 0.0, 0.0), (800.0, 0.0, 0.0), (800.0, -3e3, 5e4)])
@pytest.mark.parametrize('alpha', [0.25, 0.6, 1.2, 1.55])
def test_analytic_jacobian_and_shape_match_finite_differences(alpha, restoring):
    k_e, k_g, k_v, rate = 300.0, 245.0, 50.0, -2.0
    params = _params(k_g, k_v, restoring)
    step = 1e-6
    x1, x2, x3, z1, z2, s, s1 = integrator.shape(alpha)
    assert (x1, x2, z1) == pytest.approx(geometry.derivatives(alpha), rel=1e-12)
    assert s == pytest.approx(float(geometry.dissipation_shape(alpha)), rel=1e-12)
    above, below = integrator.shape(alpha + step), integrator.shape(alpha - step)
    assert (x3, z2, s1) == pytest.approx(
        [(above[i] - below[i]) / (2 * step) for i in (1, 3, 5)], rel=1e-6)
    accel, f_alpha, f_rate = integrator.jacobian(alpha, rate, k_e, params)
    coefficients = dynamics.Coefficients(k_g, k_e, k_v)
    stroke = float(geometry.stroke(alpha))
    spring = sum(c * stroke ** n for n, c in enumerate(restoring, 1))
    assert accel == pytest.approx(dynamics.acceleration(alpha, rate, coefficients)
                                  - spring / geometry.derivatives(alpha)[0], rel=1e-12)

    def acceleration(a, r):
        return integrator.acceleration(a, r, k_e, params)

    assert f_alpha == pytest.approx((acceleration(alpha + step, rate)
                                     - acceleration(alpha - step, rate)) / (2 * step), rel=1e-5)
    assert f_rate == pytest.approx((acceleration(alpha, rate + step)
                                    - acceleration(alpha, rate - step)) / (2 * step), rel=1e-5)


def test_rodas4_converges_with_fourth_order():
    def end(steps):
        alpha, rate = 1.05, 0.0
        for _ in range(steps):
            alpha, rate, *_ = integrator.rodas4_step(alpha, rate, 0.1 / steps, 300.0,
                                                   _params(245.0, 0.5))
        return alpha

    exact = end(20000)
    errors = [abs(end(n) - exact) for n in (20, 40, 80)]
    assert 14.0 < errors[0] / errors[1] < 18.0 and 14.0 < errors[1] / errors[2] < 18.0


def _crossings(times, strain, level):
    """Upward crossings of ``level``, interpolated linearly, s."""
    above = strain >= level
    k = np.flatnonzero(~above[:-1] & above[1:])
    return times[k] + (level - strain[k]) / (strain[k + 1] - strain[k]) * (times[k + 1] - times[k])


@pytest.mark.parametrize('viscosity', [0.96, 4.6e-3])
def test_square_wave_transitions_and_ringing_match_the_reference(make_fig3, viscosity):
    actuator = make_fig3(viscosity)
    times, voltages = history('square', 3.4, 1000.0)
    ours = simulate(actuator, times, voltages)
    reference, _ = reference_strokes(actuator, times, voltages)
    e_eq = actuator.equilibrium_strain()
    reference_strain = reference / actuator.rest_length
    for strain_of in (ours.strain, reference_strain):
        assert transitions.rise_time(times, strain_of, 0.5, e_eq) is not None
    assert transitions.rise_time(times, ours.strain, 0.5, e_eq) == pytest.approx(
        transitions.rise_time(times, reference_strain, 0.5, e_eq), rel=1e-3)
    assert transitions.fall_time(times, ours.strain, 2.5, e_eq) == pytest.approx(
        transitions.fall_time(times, reference_strain, 2.5, e_eq), rel=1e-3)
    scale = e_eq * actuator.rest_length
    assert np.sqrt(np.mean((ours.stroke - reference) ** 2)) < 1e-3 * scale
    if viscosity < 0.01:
        # The inertial response rings at 14.6 Hz: the first 10 periods stay in phase.
        ring, ring_reference = (_crossings(times, s, e_eq) for s in (ours.strain,
                                                                     reference_strain))
        assert ring.size >= 11 and ring.size == ring_reference.size
        period = np.mean(np.diff(ring_reference[:11]))
        assert np.max(np.abs(ring[:11] - ring_reference[:11])) < 1e-3 * period


@pytest.mark.parametrize('viscosity, name', [
    (v, n) for v in (0.96, 4.6e-3, 9.5) for n in ('sine', 'chirp', 'random')])
def test_voltage_changing_every_sample_matches_the_reference(make_fig3, viscosity, name):
    actuator = make_fig3(viscosity)
    times, voltages = history(name, 0.5, 1000.0)
    ours = simulate(actuator, times, voltages)
    reference, _ = reference_strokes(actuator, times, voltages)
    scale = actuator.equilibrium_strain() * actuator.rest_length
    assert ours.stroke.max() > 0.005 * scale
    # Within 0.1 % of e_eq l0, and of the largest stroke reached (the 9.5 Pa s
    # oil gets only about 1 % of e_eq in 0.5 s).
    error = np.sqrt(np.mean((ours.stroke - reference) ** 2))
    assert error < 1e-3 * min(scale, ours.stroke.max())


def test_a_grazing_impact_within_a_step_is_located(inertial):
    # Falling fast onto the unzipped stop while a voltage turns it round:
    # the free solution dips below alpha0 and comes back within one sample.
    times, voltages = history('random', 1.8, 1000.0)
    # Checking only where a step ends misses it (off by 5e-3 rad afterwards).
    simulator, reference = ActuatorSimulator(inertial), LsodaSimulator(inertial)
    turned = 0
    rate = 0.0
    for k in range(times.size - 1):
        ours, theirs = simulator.advance(1e-3, voltages[k]), reference.advance(1e-3, voltages[k])
        assert ours.alpha == pytest.approx(theirs.alpha, abs=1e-6)
        turned += rate < -10.0 and ours.alpha_rate > 0.0
        rate = ours.alpha_rate
    assert turned > 0


# The paper's range (Materials and Methods): films L0WS and Mylar, shells
# 12x4, 6x2 and 6x1.5 cm, oils 4.6 mPa s - 9.5 Pa s, loads 0.05-2 kg, 0.5-10 kV.
actuators = st.builds(
    lambda film, shell, viscosity, mass: compose(
        film, shell, '0.96Pas', load_mass=mass).with_values(viscosity=viscosity),
    film=st.sampled_from(sorted(FILMS)), shell=st.sampled_from(sorted(SHELLS)),
    viscosity=st.floats(np.log(4.6e-3), np.log(9.5)).map(np.exp),
    mass=st.floats(0.05, 2.0))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actuator=actuators, seed=st.integers(0, 2 ** 32 - 1), on_samples=st.integers(1, 400),
       rate=st.sampled_from([1000.0, 10000.0]))
def test_any_voltage_history_keeps_the_state_physical(actuator, seed, on_samples, rate):
    # A new voltage in 0.5-10 kV (either sign) at every sample, then 0 V.
    rng = np.random.default_rng(seed)
    voltages = rng.uniform(500.0, 10000.0, on_samples) * rng.choice([-1.0, 1.0], on_samples)
    simulator = ActuatorSimulator(actuator)
    energy = []
    for k in range(on_samples + 600):
        state = simulator.advance(1.0 / rate, voltages[k] if k < on_samples else 0.0)
        assert np.isfinite([state.alpha, state.alpha_rate, state.stroke, state.velocity]).all()
        assert geometry.ALPHA_UNZIPPED <= state.alpha <= geometry.ALPHA_ZIPPED
        if k >= on_samples - 1:
            energy.append(mechanical_energy(state.stroke, state.velocity,
                                            actuator.load_mass, actuator.gravity))
    scale = actuator.load_mass * actuator.gravity * actuator.rest_length
    assert np.all(np.diff(energy) <= 1e-9 * scale)


_CACHE_RUN = """
import json, sys
import numpy as np
from hasel_ros.model import integrator
from hasel_ros.model.simulator import simulate
from hasel_ros.model.actuator import compose
integrator.warm_up()
actuator = compose('L0WS', '12x4cm', '4.6mPas', load_mass=0.6)
times = np.arange(500) * 1e-3
voltages = np.random.default_rng(3).uniform(0.0, 8000.0, times.size)
stroke = simulate(actuator, times, voltages).stroke
print(json.dumps({'stroke': stroke.tolist(),
                  'hits': sum(integrator.run_history.stats.cache_hits.values()),
                  'misses': sum(integrator.run_history.stats.cache_misses.values())}))
"""


def test_cold_and_warm_compiled_code_caches_give_identical_results(tmp_path):
    environment = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / 'cache'),
                       PYTHONPATH=str(REPO))
    runs = [json.loads(subprocess.run([sys.executable, '-c', _CACHE_RUN], env=environment,
                                      capture_output=True, text=True, check=True,
                                      timeout=300).stdout) for _ in range(2)]
    cold, warm = runs
    assert cold['misses'] >= 1 and cold['hits'] == 0
    assert warm['hits'] >= 1 and warm['misses'] == 0
    assert warm['stroke'] == cold['stroke'] and max(cold['stroke']) > 0.0
