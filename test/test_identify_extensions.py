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

"""identify with the model's extensions: a 14-pouch stack with a series resistance and a spring."""

from dataclasses import replace
import json

import numpy as np
import pytest

from hasel_ros.analysis import identification
from hasel_ros.cli import identify, predict
from hasel_ros.cli import simulate as simulate_cli
from hasel_ros.config.paramfile import load_parameters, write_parameters
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.model.simulator import simulate

TRUTH = Actuator(width=0.09025, length=0.00986, film_thickness=15e-6, relative_permittivity=3.15,
                 viscosity=0.06, load_mass=0.17, amplitude=5500.0, series_resistance=3.5e7,
                 stiffness=50.0)
"""One pouch of a 14-pouch stack like the issue's, with a charging and a spring to find."""

UNITS = 14
FIT = ('viscosity', 'relative_permittivity', 'series_resistance', 'stiffness')
START = TRUTH.with_values(viscosity=0.05, series_resistance=0.0, stiffness=0.0)
"""What a user knows: the geometry, film and load, an oil's viscosity; extensions off."""


def recording(times, voltages, seed, noise=5e-6):
    """Return the stack's stroke, m, with noise (seeded)."""
    stroke = UNITS * simulate(PouchStack(TRUTH, UNITS).model_pouch, times, voltages).stroke
    return stroke + np.random.default_rng(seed).normal(0.0, noise, times.size)


def step():
    times = np.arange(12000) * 1e-3
    return times, np.where((times >= 1.0) & (times < 10.0), 5500.0, 0.0)


def staircase():
    levels = np.geomspace(250.0, 8000.0, 8)
    times = np.arange(15000) * 1e-3
    index = (times // 1.5).astype(int)
    return times, np.where(index < levels.size, levels[np.minimum(index, levels.size - 1)], 0.0)


@pytest.fixture(scope='module')
def fitted():
    times, voltages = step()
    strokes = recording(times, voltages, 1)
    return identification.identify(START, times, voltages, strokes, fit=FIT,
                                   units_in_series=UNITS)


def test_one_step_fits_the_resistance_and_the_spring_and_the_times(fitted):
    assert fitted.rms_residual <= 0.025 and not fitted.misfit_phases
    for key in ('t_rise', 't_fall'):
        assert fitted.model[key] == pytest.approx(fitted.measured[key], rel=0.1)
    for name in FIT:
        assert abs(fitted.fitted[name] - getattr(TRUTH, name)) <= 3.0 * fitted.standard_error[name]
    assert set(fitted.correlation) == {(a, b) for i, a in enumerate(FIT) for b in FIT[i + 1:]}
    strong = [pair for pair, value in fitted.correlation.items() if abs(value) >= 0.99]
    assert fitted.unidentifiable == strong


def test_one_step_cannot_tell_the_permittivity_from_the_spring(fitted):
    pair = ('relative_permittivity', 'stiffness')
    assert abs(fitted.correlation[pair]) >= identification.CORRELATION_LIMIT
    assert pair in fitted.unidentifiable
    assert 'pulse train' in fitted.as_dict()['separated_by'][' '.join(pair)]


def test_the_paper_model_cannot_follow_the_same_step():
    times, voltages = step()
    result = identification.identify(START, times, voltages, recording(times, voltages, 1),
                                     units_in_series=UNITS)
    assert result.poor and result.rms_residual > 0.025
    assert result.fitted['viscosity'] > 10.0 * TRUTH.viscosity      # imitating the charging


def test_the_fitted_model_predicts_a_staircase_unfitted(fitted):
    times, voltages = staircase()
    check = identification.validate(fitted.actuator, times, voltages,
                                    recording(times, voltages, 2), units_in_series=UNITS)
    assert check.rms_residual <= 0.04
    plain = identification.validate(START, times, voltages, recording(times, voltages, 2),
                                     units_in_series=UNITS)
    assert plain.rms_residual > 2.0 * check.rms_residual


@pytest.mark.parametrize('seed', [11, 12, 13])
def test_known_resistance_and_stiffness_are_recovered_within_two_standard_errors(seed):
    times, voltages = step()
    result = identification.identify(START, times, voltages, recording(times, voltages, seed),
                                     fit=FIT, units_in_series=UNITS)
    for name in ('series_resistance', 'stiffness'):
        assert abs(result.fitted[name] - getattr(TRUTH, name)) <= 2.0 * result.standard_error[name]


def test_a_correlation_alone_flags_a_pair_whatever_the_errors(fitted):
    pair = ('viscosity', 'series_resistance')
    others = {key: 0.0 for key in fitted.correlation}
    weak = replace(fitted, correlation={**others, pair: 0.989})
    assert weak.unidentifiable == []
    strong = replace(weak, correlation={**others, pair: -0.99})
    assert strong.unidentifiable == [pair]      # however small the standard errors
    assert 'several voltages' in strong.as_dict()['separated_by']['viscosity series_resistance']
    assert strong.as_dict()['unidentifiable'] == [list(pair)]


def write_csv(path, times, voltages, strokes):
    np.savetxt(path, np.column_stack((times, voltages, strokes)), delimiter=',',
               header='time,voltage,stroke', comments='', fmt='%.10g')
    return str(path)


@pytest.fixture
def stack_file(tmp_path):
    path = tmp_path / 'stack.yaml'
    write_parameters(path, {**START.as_dict(), 'units_in_series': UNITS})
    return str(path)


def test_the_cli_fits_writes_and_validates(tmp_path, stack_file, capsys):
    run = write_csv(tmp_path / 'step.csv', *step(), recording(*step(), 1))
    other = write_csv(tmp_path / 'stairs.csv', *staircase(), recording(*staircase(), 2))
    output = tmp_path / 'fitted.yaml'
    assert identify.main([run, '--params', stack_file, '--fit', *FIT, '--output', str(output),
                          '--validate', other]) == 0
    text = capsys.readouterr().out
    assert 'series_resistance (Ohm)' in text and 'correlation viscosity / stiffness' in text
    assert 'validation on' in text and 'stairs.csv' in text
    written = load_parameters(output)
    assert written['series_resistance'] == pytest.approx(TRUTH.series_resistance, rel=0.05)
    assert written['units_in_series'] == UNITS
    assert identify.main([run, '--params', str(output), '--json', '--fit', 'viscosity',
                          '--validate', other]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document['validation']['rms_residual'] < 0.04
    assert set(document) >= {'correlation', 'unidentifiable', 'model', 'measured'}


def test_the_cli_refuses_bad_extensions_with_status_2(tmp_path, stack_file, capsys):
    run = write_csv(tmp_path / 'step.csv', *step(), recording(*step(), 1))
    assert identify.main([run, '--params', stack_file, '--set', 'series_resistance=-1']) == 2
    assert 'series_resistance' in capsys.readouterr().err
    assert predict.main(['--preset', 'fig3_viscous', '--set', 'current_limit=1e-6',
                         '--set', 'leakage_resistance=1e8']) == 2
    assert 'cannot move' in capsys.readouterr().err
    assert simulate_cli.main(['--preset', 'fig3_viscous', '--set', 'stiffness=1e6',
                              '--set', 'load_mass=0.01', '--duration', '1']) == 2
    assert 'cannot move' in capsys.readouterr().err
    assert predict.main(['--preset', 'fig3_viscous', '--set', 'series_resistance=1e12',
                         '--set', 'current_limit=1e-8']) == 2
    assert 'charging time' in capsys.readouterr().err
    assert predict.main(['--preset', 'fig3_viscous', '--set', 'stiffness=nan']) == 2
