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

"""The model's extensions: charging, stiffness, leakage; off, they leave the paper's model."""

import math
from pathlib import Path

from lsoda_reference import capacitance, charged_reference_strokes, reference_strokes
import numpy as np
import pytest

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.model import charging, geometry, integrator, transitions
from hasel_ros.model.actuator import Actuator, ParameterError, PouchStack
from hasel_ros.model.prediction import OutsideModelRange, predict
from hasel_ros.model.simulator import ActuatorSimulator, simulate

BASELINE = Path(__file__).with_name('data') / 'fig3_baseline.npz'


@pytest.mark.parametrize('preset', ['fig3_viscous', 'fig3_inertial'])
def test_with_the_extensions_off_the_presets_give_the_trajectories_of_the_paper_model(preset):
    baseline = np.load(BASELINE)
    parameters = load_parameters(preset_path(preset))
    for actuator in (Actuator.from_mapping(parameters),
                     Actuator.from_mapping({**parameters, 'series_resistance': 0.0,
                                            'current_limit': 0, 'stiffness': 0.0,
                                            'leakage_resistance': 0.0})):
        stroke = simulate(actuator, baseline['times'], baseline['voltages']).stroke
        reference = baseline[preset]
        assert np.max(np.abs(stroke - reference)) <= 1e-9 * np.max(reference)
        assert not actuator.charging and actuator.equilibrium_strain() == \
            geometry.equilibrium_strain(actuator.phi())


@pytest.mark.parametrize('alpha', [0.2416, 0.5, 1.0, 1.5])
def test_the_compiled_capacitance_is_the_documented_one_and_its_slope_is_right(viscous, alpha):
    params = integrator.parameters(viscous.with_values(series_resistance=1e6))
    value, slope = integrator.capacitance(alpha, params)
    assert value == pytest.approx(capacitance(viscous, alpha), rel=1e-12)
    step = 1e-6
    assert slope == pytest.approx((capacitance(viscous, alpha + step)
                                   - capacitance(viscous, alpha - step)) / (2 * step), rel=1e-6)


def test_capacitance_grows_as_the_pouch_zips_to_the_zipped_films(viscous):
    alphas = np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, 50)
    values = np.array([charging.pouch_capacitance(viscous, a) for a in alphas])
    assert np.all(np.diff(values) > 0.0)
    assert values[-1] == pytest.approx(viscous.zipped_capacitance, rel=1e-12)
    assert 0.01 < values[0] / values[-1] < 0.05       # the unzipped electrodes' wedge


@pytest.mark.parametrize('frozen', [False, True])
@pytest.mark.parametrize('alpha, rate, voltage', [(0.3, 1.0, 6000.0), (1.1, -3.0, 0.0),
                                                  (0.8, 0.5, -4000.0)])
def test_the_charged_jacobian_matches_finite_differences(viscous, alpha, rate, voltage, frozen):
    params = integrator.parameters(viscous.with_values(series_resistance=2e7, stiffness=150.0,
                                                       leakage_resistance=1e9))
    charge = 3000.0 * integrator.capacitance(alpha, params)[0]
    rates = integrator.charged_jacobian(alpha, rate, charge, voltage, params, frozen)
    assert rates[:3] == pytest.approx(integrator.charged_rates(alpha, rate, charge, voltage,
                                                               params, frozen), rel=1e-12)

    def derivative(index, component, step):
        state = [alpha, rate, charge]
        above, below = list(state), list(state)
        above[index] += step
        below[index] -= step
        difference = (integrator.charged_rates(*above, voltage, params, frozen)[component]
                      - integrator.charged_rates(*below, voltage, params, frozen)[component])
        return difference / (2 * step)

    expected = [derivative(0, 1, 1e-6), derivative(1, 1, 1e-6), derivative(2, 1, charge * 1e-6),
                derivative(0, 2, 1e-6), derivative(2, 2, charge * 1e-6)]
    assert rates[3:] == pytest.approx(expected, rel=1e-5, abs=1e-9 * max(map(abs, expected)))


CASES = {
    'viscous, series resistance': ({'series_resistance': 1e8}, 0.96),
    'inertial, series resistance': ({'series_resistance': 1e7}, 4.6e-3),
    'viscous, current limit': ({'current_limit': 2e-5}, 0.96),
    'inertial, stiffness': ({'stiffness': 300.0}, 4.6e-3),
    'viscous, all four': ({'series_resistance': 5e7, 'stiffness': 300.0,
                           'leakage_resistance': 2e9, 'current_limit': 1e-4}, 0.96),
}


@pytest.mark.parametrize('case', CASES)
def test_the_extended_model_matches_the_lsoda_reference(make_fig3, case):
    changes, viscosity = CASES[case]
    actuator = make_fig3(viscosity).with_values(**changes)
    times = np.arange(0.0, 1.2, 1e-3)
    voltages = np.where((times >= 0.05) & (times < 0.7), 6000.0, 0.0)
    voltages[(times >= 0.3) & (times < 0.4)] = -4500.0     # a polarity reversal, too
    stroke = simulate(actuator, times, voltages).stroke
    reference = (charged_reference_strokes if actuator.charging else reference_strokes)(
        actuator, times, voltages, rtol=1e-9)[0]
    assert np.max(np.abs(stroke - reference)) <= 1e-3 * np.max(reference)
    assert np.max(reference) > 0.1 * np.max(simulate(make_fig3(viscosity), times,
                                                     voltages).stroke)


def test_a_small_series_resistance_gives_the_ideal_source(viscous):
    times = np.arange(0.0, 2.0, 1e-3)
    voltages = np.where(times < 1.0, 6000.0, 0.0)
    ideal = simulate(viscous, times, voltages).stroke
    charged = simulate(viscous.with_values(series_resistance=1.0), times, voltages).stroke
    assert np.max(np.abs(charged - ideal)) < 1e-6 * np.max(ideal)
    slow = simulate(viscous.with_values(series_resistance=1e8), times, voltages).stroke
    assert np.max(np.abs(slow - ideal)) > 0.1 * np.max(ideal)


def test_the_shell_rests_unzipped_until_its_own_voltage_reaches_the_threshold(viscous):
    actuator = viscous.with_values(series_resistance=3e9)
    params = integrator.parameters(actuator)
    rest_capacitance = integrator.capacitance(geometry.ALPHA_UNZIPPED, params)[0]
    threshold = actuator.voltage_for_phi(geometry.PHI_ZIPPING_THRESHOLD)
    release = -3e9 * rest_capacitance * math.log(1.0 - threshold / 6000.0)
    simulator = ActuatorSimulator(actuator)
    simulator.advance(0.999 * release, 6000.0)
    assert simulator.state().alpha == geometry.ALPHA_UNZIPPED
    state = simulator.advance(0.002 * release, 6000.0)
    assert state.alpha > geometry.ALPHA_UNZIPPED and state.alpha_rate > 0.0


@pytest.mark.parametrize('changes', [{'stiffness': 250.0},
                                     {'series_resistance': 1e8, 'leakage_resistance': 3e9},
                                     {'current_limit': 3e-6, 'leakage_resistance': 1.5e9,
                                      'stiffness': 100.0}])
def test_the_response_settles_at_the_extended_equilibrium(viscous, changes):
    actuator = viscous.with_values(**changes)
    settled = simulate(actuator, np.linspace(0.0, 80.0, 801), np.full(801, 6000.0)).strain[-1]
    assert settled == pytest.approx(actuator.equilibrium_strain(), rel=1e-6)
    assert 0.0 < actuator.equilibrium_strain() < 0.99 * viscous.equilibrium_strain()
    # the inverse: unique unless the current limit caps the pouch's voltage (at 4500 V
    # here, which the amplifier reaches a regulation band above it)
    expected = (4500.0 * (1.0 + actuator.source_resistance / actuator.leakage_resistance)
                if actuator.current_limit else 6000.0)
    assert actuator.voltage_for_strain(settled) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize('changes', [{'stiffness': 250.0}, {'series_resistance': 1e8},
                                     {'current_limit': 1e-5, 'leakage_resistance': 2e9}])
def test_predict_gives_the_simulated_step_times(viscous, changes):
    actuator = viscous.with_values(**changes)
    prediction = predict(actuator)
    assert prediction.source == 'simulation'
    times = np.arange(0.0, 16.0, 2e-4)
    voltages = np.where(times < 8.0, 6000.0, 0.0)
    strain = simulate(actuator, times, voltages).strain
    assert strain[times < 8.0][-1] == pytest.approx(prediction.e_eq, rel=1e-5)
    assert prediction.t_rise == pytest.approx(
        transitions.rise_time(times, strain, 0.0, prediction.e_eq), rel=1e-3)
    assert prediction.t_fall == pytest.approx(
        transitions.fall_time(times, strain, 8.0, prediction.e_eq), rel=1e-3)
    paper = predict(viscous)
    assert (prediction.t_rise, prediction.t_fall) != pytest.approx((paper.t_rise, paper.t_fall),
                                                                   rel=1e-3)


def test_a_stack_is_wired_in_parallel_and_its_pouches_share_the_current(viscous):
    pouch = viscous.with_values(series_resistance=2e7, current_limit=1e-4, stiffness=100.0,
                                leakage_resistance=1e10)
    model = PouchStack(pouch, 4).model_pouch
    assert (model.series_resistance, model.current_limit, model.stiffness,
            model.leakage_resistance) == pytest.approx((8e7, 2.5e-5, 400.0, 4e10))
    assert PouchStack(viscous, 4).model_pouch is viscous
    backend = SimulatedBackend(pouch, units_in_series=4)
    backend.apply(6000.0)
    reading = backend.read(0.05)
    single = ActuatorSimulator(model).advance(0.05, 6000.0)
    assert reading.stroke == pytest.approx(4 * single.stroke, rel=1e-12)
    state = backend.simulator._states[0]
    pouch_voltage = backend.simulator.electrical()[0][0]
    assert pouch_voltage == pytest.approx(
        state[integrator.STATE_CHARGE] / charging.pouch_capacitance(model, single.alpha))
    assert reading.current == pytest.approx(4 * min((6000.0 - pouch_voltage) / 8e7, 2.5e-5))


def test_the_simulated_monitor_reads_the_charging_current_of_the_pouch_voltage(viscous):
    backend = SimulatedBackend(viscous.with_values(series_resistance=2e7))
    assert math.isnan(SimulatedBackend(viscous).read(0.0).current)     # an ideal source
    backend.apply(6000.0)
    dt, readings, voltage = 1e-3, [], []
    for k in range(1, 1501):
        readings.append(backend.read(k * dt))
        voltage.append(backend.simulator.electrical()[0][0])
        if k == 800:
            backend.apply(0.0)
    assert all(math.isnan(r.voltage) for r in readings)    # the plant's own voltage is exact
    voltage = np.array(voltage)
    current = np.array([r.current for r in readings])
    # fast on the unzipped pouch's small capacitance, then a sag as zipping grows it
    assert 0.0 < voltage[0] < voltage[10] and np.min(voltage[10:300]) < 0.99 * voltage[10]
    assert np.all(voltage < 6000.0) and voltage[790] == pytest.approx(6000.0, rel=1e-3)
    assert current[0] > 0.0 > current[801]
    applied = np.where(np.arange(1, 1501) <= 800, 6000.0, 0.0)
    assert current == pytest.approx((applied - voltage) / 2e7, rel=1e-9, abs=1e-15)


def test_a_live_change_to_a_series_resistance_keeps_the_motion(viscous):
    backend = SimulatedBackend(viscous)
    backend.apply(6000.0)
    before = backend.read(1.0)
    backend.set_actuator(viscous.with_values(series_resistance=1e6), reset=False)
    after = backend.read(1.001)
    assert after.stroke == pytest.approx(before.stroke, rel=1e-3)
    assert backend.simulator.electrical()[0][0] == pytest.approx(6000.0, rel=1e-3)


@pytest.mark.parametrize('name, value', [('series_resistance', -1.0), ('current_limit', math.nan),
                                         ('stiffness', math.inf), ('leakage_resistance', -5.0),
                                         ('stiffness', -0.1)])
def test_bad_extension_values_are_refused(viscous, name, value):
    with pytest.raises(ParameterError, match=name):
        viscous.with_values(**{name: value})


def test_an_actuator_that_cannot_move_is_refused_not_simulated(viscous):
    held = viscous.with_values(current_limit=1e-6, leakage_resistance=1e8)
    with pytest.raises(charging.CannotMove, match='current limit'):
        predict(held)
    with pytest.raises(charging.CannotMove, match='leakage'):
        predict(viscous.with_values(series_resistance=1e9, leakage_resistance=1e7))
    with pytest.raises(charging.CannotMove, match='stiffness'):
        predict(viscous.with_values(stiffness=1e6, load_mass=0.01))
    charging.check_can_move(viscous.with_values(stiffness=1e3))


def test_a_charging_time_beyond_the_budget_is_refused(viscous):
    with pytest.raises(OutsideModelRange, match='charging time'):
        predict(viscous.with_values(series_resistance=1e12, current_limit=1e-8))
