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

"""analysis.identification: parameters recovered from synthetic recordings, misfits flagged."""

import math

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from std_srvs.srv import Trigger
from test_observer_node import (
    Feeder,
    joint_state,
    make_observer,
    square_trajectory,
)

from hasel_ros.analysis import cycle_analysis, identification
from hasel_ros.analysis.identification import IdentificationError, identify
from hasel_ros.cli.identify import format_report
from hasel_ros.config import paramfile
from hasel_ros.config.paramfile import load_parameters
from hasel_ros.model import prediction
from hasel_ros.model.simulator import simulate
from hasel_ros.testing.probe import latest_status

VISCOSITY_RANGE = (4.6e-3, 9.5)
"""The paper's oils, Pa s."""

PERMITTIVITY_RANGE = (2.5, 4.5)

COVERAGE_SE = 2.0
"""|fit - truth| <= this many standard errors counts as covered."""


def square_recording(truth, rng, noise=0.01, units=1, span=1.5):
    """One square cycle of ``truth`` at 1 kHz, each phase ``span`` x its transition time."""
    model = prediction.predict(truth)
    on, off = max(span * model.t_rise, 0.3), max(span * model.t_fall, 0.3)
    times = np.arange(int((0.05 + on + off) * 1000.0)) / 1000.0
    voltages = np.where((times >= 0.05) & (times < 0.05 + on), truth.amplitude, 0.0)
    stroke = units * simulate(truth, times, voltages).stroke
    return times, voltages, stroke + rng.normal(0.0, noise * np.ptp(stroke), stroke.size)


def test_recovers_random_actuators_in_both_regimes_with_covering_errors(make_fig3):
    start = make_fig3(0.96)
    rng = np.random.default_rng(2026)
    errors = {'viscous': [], 'inertial': []}
    covered = checks = 0
    for _ in range(50):
        truth = start.with_values(
            viscosity=float(np.exp(rng.uniform(*np.log(VISCOSITY_RANGE)))),
            relative_permittivity=float(rng.uniform(*PERMITTIVITY_RANGE)))
        result = identify(start, *square_recording(truth, rng))
        for name, value in result.fitted.items():
            true = getattr(truth, name)
            errors[prediction.predict(truth).regime].append(abs(value / true - 1.0))
            covered += abs(value - true) <= COVERAGE_SE * result.standard_error[name]
            checks += 1
        assert not result.poor, result.phase_rms
    assert len(errors['viscous']) >= 20 and len(errors['inertial']) >= 10
    assert max(errors['viscous']) < 0.01
    assert max(errors['inertial']) < 0.02
    assert covered >= 0.9 * checks


@pytest.mark.parametrize('viscosity_factor, permittivity_factor', [(10.0, 1.0), (0.1, 1.0),
                                                                   (10.0, 10.0), (0.1, 2.0)])
def test_a_start_off_by_ten_converges(make_fig3, viscosity_factor, permittivity_factor):
    truth = make_fig3(0.96)
    start = truth.with_values(viscosity=truth.viscosity * viscosity_factor,
                              relative_permittivity=truth.relative_permittivity
                              * permittivity_factor)
    result = identify(start, *square_recording(truth, np.random.default_rng(3)))
    assert result.fitted['viscosity'] == pytest.approx(truth.viscosity, rel=0.01)
    assert result.fitted['relative_permittivity'] == pytest.approx(
        truth.relative_permittivity, rel=0.01)


def test_a_rise_and_a_fall_of_different_viscosities_are_flagged(make_fig3):
    times = np.arange(12000) / 1000.0
    voltages = np.where((times >= 0.05) & (times < 4.05), 6000.0, 0.0)
    rise = simulate(make_fig3(0.3), times, voltages).stroke
    fall = simulate(make_fig3(3.0), times, voltages).stroke
    stroke = np.where(times < 4.05, rise, fall)      # both settled at 4.05 s: continuous
    stroke += np.random.default_rng(5).normal(0.0, 0.01 * np.ptp(stroke), stroke.size)
    result = identify(make_fig3(0.96), times, voltages, stroke)
    assert result.poor
    assert set(result.misfit_phases) == {'rise', 'fall'}
    assert result.phase_rms['rise'] > identification.MISFIT_THRESHOLD
    assert result.phase_rms['plateau'] < identification.MISFIT_THRESHOLD


def test_a_good_fit_reports_the_side_by_side_numbers(make_fig3):
    truth = make_fig3(1.3)
    result = identify(make_fig3(0.96), *square_recording(truth, np.random.default_rng(4),
                                                         noise=0.002, span=3.0))
    assert not result.poor and result.misfit_phases == ()
    assert result.noise == pytest.approx(0.002, rel=0.2)
    model = prediction.predict(truth)
    assert result.model['t_rise'] == pytest.approx(model.t_rise, rel=0.01)
    assert result.model['t_fall'] == pytest.approx(model.t_fall, rel=0.01)
    assert result.measured['e_eq'] == pytest.approx(model.e_eq, rel=0.01)
    assert result.model['e_eq'] == pytest.approx(model.e_eq, rel=0.01)
    assert result.rms_residual == pytest.approx(0.002, rel=0.2)
    assert set(result.as_dict()) >= {'fitted', 'standard_error', 'rms_residual', 'measured',
                                     'model'}


def test_load_mass_and_the_units_in_series(make_fig3):
    truth = make_fig3(0.96).with_values(load_mass=0.8)
    rng = np.random.default_rng(6)
    recording = square_recording(truth, rng, units=3)
    result = identify(make_fig3(0.96), *recording, fit=['load_mass', 'units_in_series'])
    assert result.fitted['units_in_series'] == 3 and result.units_in_series == 3
    assert result.standard_error['units_in_series'] is None
    assert result.fitted['load_mass'] == pytest.approx(0.8, rel=0.01)
    assert abs(result.fitted['load_mass'] - 0.8) <= 3.0 * result.standard_error['load_mass']


def test_isolated_nan_strokes_are_left_out(make_fig3):
    truth = make_fig3(1.3)
    times, voltages, stroke = square_recording(truth, np.random.default_rng(7))
    stroke[100:103] = np.nan
    stroke[900] = np.nan
    result = identify(make_fig3(0.96), times, voltages, stroke)
    assert result.fitted['viscosity'] == pytest.approx(1.3, rel=0.01)


def test_the_fitted_parameter_file_loads_with_the_fitted_values(tmp_path, make_fig3):
    truth = make_fig3(1.3)
    result = identify(make_fig3(0.96), *square_recording(truth, np.random.default_rng(8)))
    given = {'joint_name': 'hasel', 'frequency': 0.25, **make_fig3(0.96).as_dict()}
    path = tmp_path / 'fitted.yaml'
    paramfile.write_parameters(path, identification.fitted_parameters(given, result),
                               comment='fitted\nby a test')
    loaded = load_parameters(path)
    assert loaded['viscosity'] == result.fitted['viscosity'] != 0.96
    assert loaded['frequency'] == 0.25 and loaded['width'] == 0.12
    assert path.read_text().startswith('# fitted\n# by a test\n/**:\n  ros__parameters:\n')


def _recording(make_fig3):
    return square_recording(make_fig3(0.96), np.random.default_rng(9))


@pytest.mark.parametrize('change, message', [
    (lambda t, v, x: (t, 0.0 * v, x), 'no voltage edge'),
    (lambda t, v, x: (t, np.full_like(v, 6000.0), x), 'no voltage edge'),
    (lambda t, v, x: (t, v, np.full_like(x, 1e-3)), 'the stroke is constant'),
    (lambda t, v, x: (t, v, np.where((t > 0.2) & (t < 0.3), np.nan, x)),
     'NaN for 99 samples in a row'),
    (lambda t, v, x: (t, np.where(t > 0.2, np.nan, v), x), 'non-finite voltage'),
    (lambda t, v, x: (np.where(t > 0.2, 0.0, t), v, x), 'times must strictly increase'),
])
def test_bad_recordings_are_refused_with_the_reason(make_fig3, change, message):
    with pytest.raises(IdentificationError, match=message):
        identify(make_fig3(0.96), *change(*_recording(make_fig3)))


@pytest.mark.parametrize('names, message', [
    (['viscosity', 'spring_rate'], 'spring_rate: is not a parameter of the model'),
    (['width'], 'width: is fixed'),
    (['viscosity', 'eta'], 'cannot fit viscosity, eta together'),
    (['viscosity', 'relative_permittivity', 'load_mass'], 'cannot fit'),
    (['viscosity', 'viscosity'], 'more than once'),
    ([], 'at least one'),
])
def test_bad_fit_names_are_refused(names, message):
    with pytest.raises(IdentificationError, match=message):
        identification.check_fit_names(names)


def test_standard_errors_shrink_with_less_noise(make_fig3):
    truth = make_fig3(0.5)
    errors = []
    for noise in (0.02, 0.005):
        result = identify(make_fig3(0.96), *square_recording(truth, np.random.default_rng(10),
                                                             noise=noise))
        errors.append(result.standard_error['viscosity'])
    assert errors[1] < 0.5 * errors[0]
    assert all(math.isfinite(e) and e > 0.0 for e in errors)


def test_the_observer_fits_its_recent_cycles_on_request(harness, make_fig3, tmp_path):
    output = tmp_path / 'fitted.yaml'
    observer = make_observer(harness, identify_output=str(output))
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    client = harness.node.create_client(Trigger, '/observer/identify')
    assert client.wait_for_service(timeout_sec=5.0)

    def call():
        future = client.call_async(Trigger.Request())
        harness.spin_until(future.done, 5.0)
        return future.result()

    early = call()
    assert not early.success and 'no completed cycle' in early.message
    trajectory = square_trajectory(make_fig3(1.3), cycles=2, frequency=0.25)
    Feeder(harness, observer).feed([joint_state(t, x, v) for t, x, v in zip(
        trajectory.time, trajectory.stroke, trajectory.voltage)])
    answer = call()
    assert answer.success and 'started on 1 cycles' in answer.message

    def fitted():
        """Return whether the diagnostics report a finished fit."""
        status, values = latest_status(arrays, 'identification')
        return status is not None and values.get('state') == 'done'
    harness.spin_until(fitted, 30.0)
    status, values = latest_status(arrays, 'identification')
    assert status.level == status.OK
    assert float(values['viscosity']) == pytest.approx(1.3, rel=1e-3)
    assert load_parameters(output)['viscosity'] == pytest.approx(1.3, rel=1e-3)


def test_the_fitted_models_times_are_given_when_the_recording_cuts_the_fall(make_fig3):
    truth = make_fig3(0.96)
    model = prediction.predict(truth)
    times = np.arange(int(3.2 * 1000.0)) / 1000.0      # ends 0.15 s after voltage-off
    voltages = np.where((times >= 0.05) & (times < 3.05), truth.amplitude, 0.0)
    stroke = simulate(truth, times, voltages).stroke
    stroke = stroke + np.random.default_rng(12).normal(0.0, 0.002 * np.ptp(stroke), stroke.size)
    result = identify(truth.with_values(viscosity=0.5), times, voltages, stroke)
    assert result.measured['t_fall'] is None
    assert result.model['t_fall'] == pytest.approx(model.t_fall, rel=0.02)
    assert result.model_basis['t_fall'].startswith('a step from rest to 6000 V')
    assert 'the recording ends' in result.model_basis['t_fall']
    assert result.model_basis['t_rise'] == identification.UNDER_RECORDING
    report = format_report('cut.csv', times.size, truth.as_dict(), result)
    fall, = [line.split() for line in report.splitlines() if line.strip().startswith('t_F')]
    assert fall[2:] == ['n/a', f'{result.model["t_fall"] * 1e3:.5g}*']
    assert report.splitlines()[-1].startswith('  * model: a step from rest to 6000 V')


def test_a_fitted_model_that_does_not_zip_says_why_it_has_no_times(make_fig3):
    heavy = make_fig3(0.96).with_values(load_mass=100.0)
    times = np.arange(3000) / 1000.0
    voltages = np.where((times >= 0.05) & (times < 2.0), heavy.amplitude, 0.0)
    analyzed = cycle_analysis.analyze(heavy, times, voltages, np.zeros(times.size))
    values, basis = identification.model_times(heavy, analyzed, heavy.amplitude)
    assert values['t_rise'] is None and values['t_fall'] is None
    assert basis['t_rise'].startswith('none: the fitted model does not zip at 6000 V')
