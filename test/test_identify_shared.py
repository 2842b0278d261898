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
A rig's recordings: a step and a pulse train through a known measurement chain, fitted at once.

The step is simulated at 2 kHz, interpolated to 10 kHz and averaged to 1
kHz, as a rig's acquisition may have done; the pulse train is at 100 Hz.
Both see the same stack through the same chain (window, lag, delay,
offset) with a liquid layer and a spring, and the noise of the acquisition.
"""

import json
import math

import numpy as np
import pytest

from hasel_ros.analysis import identification
from hasel_ros.cli import identify
from hasel_ros.config.paramfile import load_parameters, write_parameters
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.model.simulator import simulate

UNITS = 14
TRUTH = Actuator(width=0.09025, length=0.00986, film_thickness=15e-6, relative_permittivity=3.15,
                 viscosity=0.05, load_mass=0.17, amplitude=5500.0, liquid_layer=30e-6,
                 stiffness=50.0, sensor_window=0.3, sensor_time_constant=0.02,
                 sensor_delay=0.01, stroke_offset=4e-5)
"""One pouch of the stack, its liquid layer and spring, and the rig's measurement chain."""

FIT = ('liquid_layer', 'stiffness', 'sensor_window', 'sensor_time_constant', 'sensor_delay',
       'stroke_offset')
START = TRUTH.with_values(**{name: 0.0 for name in FIT})
"""What the lab knows: the geometry, the film's permittivity, the load and the oil."""

NOISE = 2e-5
"""The acquisition's noise, m (0.2 % of the stroke range)."""


def reported(times, voltages):
    """Return the stack's stroke as the rig's sensor reports it, m, without noise."""
    stack = PouchStack(TRUTH, UNITS)
    return stack.reported_stroke(times, simulate(stack.model_pouch, times, voltages).stroke)


def step(seed):
    """Return a 5.5 kV step, 1.5 s on: at 2 kHz, interpolated to 10 kHz, averaged to 1 kHz."""
    coarse = np.arange(6000) / 2000.0
    volts = np.where((coarse >= 0.5) & (coarse < 2.0), 5500.0, 0.0)
    fine = np.arange(29995) / 10000.0
    stroke = np.interp(fine, coarse, reported(coarse, volts))
    assert np.mean(np.abs(np.diff(stroke, 2)) < 1e-15) > 0.5      # the interpolation shows
    averaged = np.convolve(stroke, np.ones(10) / 10.0, mode='same')      # centred, 1 ms
    keep = slice(10, -10, 10)
    times, voltages = fine[keep], volts[np.searchsorted(coarse, fine[keep], side='right') - 1]
    return times, voltages, averaged[keep] + np.random.default_rng(seed).normal(
        0.0, NOISE, times.size)


def pulse_train(seed, levels=(2000.0, 3000.0, 4000.0, 5000.0, 6000.0)):
    """Return pulses 0 -> V -> 0 at ``levels`` (V), 1.5 s on, 1 s off, at 100 Hz."""
    times = np.arange(int(len(levels) * 250)) / 100.0
    phase = np.round(times % 2.5, 6)
    index = np.minimum((times // 2.5).astype(int), len(levels) - 1)
    voltages = np.where((phase >= 0.5) & (phase < 2.0), np.take(levels, index), 0.0)
    return times, voltages, reported(times, voltages) + np.random.default_rng(seed).normal(
        0.0, NOISE, times.size)


def write_csv(path, times, voltages, strokes):
    np.savetxt(path, np.column_stack((times, voltages, strokes)), delimiter=',',
               header='time,voltage,stroke', comments='', fmt='%.10g')
    return str(path)


SEEDS = range(1, 11)
"""The noise of the synthetic recordings: the first ten seeds, none left out."""


@pytest.fixture(scope='module')
def shared_fits():
    """Return the shared fit of a step and a pulse train for each of SEEDS."""
    return {seed: identification.identify_shared(
        START, [('step', *step(seed)), ('train', *pulse_train(seed + 100))], fit=FIT,
        units_in_series=UNITS) for seed in SEEDS}


@pytest.mark.parametrize('seed', SEEDS)
def test_a_shared_fit_of_a_step_and_a_pulse_train_through_a_known_chain_is_good(
        shared_fits, seed):
    result = shared_fits[seed]
    for name in FIT:
        error = result.standard_error[name]
        assert 0.0 < error < 0.05 * abs(getattr(TRUTH, name)), name
        assert abs(result.fitted[name] - getattr(TRUTH, name)) <= 4.0 * error, name
    assert [fit.file for fit in result.recordings] == ['step', 'train']
    for fit in result.recordings:
        assert fit.rms_residual < 2.0 * NOISE / 0.01 and not fit.misfit_phases
        for key in ('t_rise', 't_fall'):
            assert fit.model[key] == pytest.approx(fit.measured[key], rel=0.05)
    assert result.rms_residual == pytest.approx(
        math.sqrt(np.mean([fit.rms_residual ** 2 for fit in result.recordings])))
    assert not result.poor and result.verdict == 'good'


def test_the_shared_fit_recovers_the_chain_and_the_statics_within_two_standard_errors(
        shared_fits):
    """
    Over every seed and fitted parameter, the errors are those the standard errors say.

    For a calibrated fit 95 % of the z-scores lie within 2 (measured: 56 of
    60); an underestimated standard error gives more beyond, and a biased
    chain or static term puts one parameter beyond for every seed.
    """
    scores = np.array([[(fit.fitted[name] - getattr(TRUTH, name)) / fit.standard_error[name]
                        for name in FIT] for fit in shared_fits.values()])
    assert np.mean(np.abs(scores) <= 2.0) >= 0.9
    assert 0.5 < math.sqrt(np.mean(scores ** 2)) < 1.5
    assert np.all(np.mean(np.abs(scores) <= 2.0, axis=0) >= 0.8), dict(zip(FIT, scores.T))


def test_one_step_alone_cannot_tell_the_liquid_layer_from_the_spring():
    times, voltages, strokes = step(2)
    result = identification.identify(START, times, voltages, strokes,
                                     fit=('liquid_layer', 'stiffness', 'sensor_window'),
                                     units_in_series=UNITS)
    pair = ('liquid_layer', 'stiffness')
    assert pair in result.unidentifiable
    assert 'pulse train' in identification.separating_recording(pair)


def test_the_film_permittivity_and_the_liquid_layer_are_not_fitted_together():
    with pytest.raises(identification.IdentificationError, match='liquid_layer'):
        identification.check_fit_names(('relative_permittivity', 'liquid_layer'))


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    """Return the rig's parameter file (what the lab knows) and its two recordings, as CSV."""
    folder = tmp_path_factory.mktemp('rig')
    params = folder / 'rig.yaml'
    write_parameters(params, {**START.as_dict(), 'units_in_series': UNITS})
    return (str(params), write_csv(folder / 'step.csv', *step(5)),
            write_csv(folder / 'train.csv', *pulse_train(105)))


def test_identify_shared_prints_json_per_recording_and_writes_one_file(rig, tmp_path, capsys):
    params, step_csv, train_csv = rig
    output = tmp_path / 'fitted.yaml'
    assert identify.main([step_csv, train_csv, '--shared', '--params', params, '--fit', *FIT,
                          '--json', '--output', str(output)]) == 0
    document = json.loads(capsys.readouterr().out)
    files = [entry['file'] for entry in document['recordings']]
    assert files == [step_csv, train_csv]
    for entry in document['recordings']:
        assert set(entry) >= {'file', 'rms_residual', 'measured', 'model'}
        assert entry['measured']['t_rise'] == pytest.approx(entry['model']['t_rise'], rel=0.05)
    assert document['rms_residual'] == pytest.approx(math.sqrt(np.mean(
        [entry['rms_residual'] ** 2 for entry in document['recordings']])))
    assert document['verdict'] == 'good'
    fitted = load_parameters(output)
    assert fitted['sensor_window'] == pytest.approx(document['fitted']['sensor_window'])
    assert fitted['units_in_series'] == UNITS
    assert 'step.csv + ' in output.read_text().splitlines()[0]


@pytest.mark.parametrize('extra, message', [
    ([], 'two recordings or more'),
    (['--csv'], '--csv belongs to a campaign'),
    (['--workers', '2'], '--workers belongs to a campaign'),
])
def test_bad_shared_fits_exit_2_with_the_reason(rig, capsys, extra, message):
    params, step_csv, train_csv = rig
    recordings = [step_csv] if not extra else [step_csv, train_csv]
    assert identify.main([*recordings, '--shared', '--params', params, *extra]) == 2
    assert message in capsys.readouterr().err


def test_a_leakage_fit_of_a_stack_runs_within_its_bounds(tmp_path, capsys):
    pouch = TRUTH.with_values(sensor_window=0.0, sensor_time_constant=0.0, sensor_delay=0.0,
                              stroke_offset=0.0, liquid_layer=0.0, stiffness=0.0,
                              series_resistance=3.5e7)
    times = np.arange(6000) * 1e-3
    voltages = np.where((times >= 0.5) & (times < 4.0), 5500.0, 0.0)
    strokes = UNITS * simulate(PouchStack(pouch, UNITS).model_pouch, times, voltages).stroke
    params = tmp_path / 'rig.yaml'
    write_parameters(params, {**pouch.with_values(series_resistance=0.0).as_dict(),
                              'units_in_series': UNITS})
    path = write_csv(tmp_path / 'step.csv', times, voltages, strokes)
    assert identify.main([path, '--params', str(params), '--fit', 'viscosity',
                          'series_resistance', 'leakage_resistance', '--json']) == 0
    fitted = json.loads(capsys.readouterr().out)['fitted']
    assert 1e5 <= fitted['leakage_resistance'] * UNITS <= 1e16
    assert fitted['series_resistance'] == pytest.approx(3.5e7, rel=0.05)
