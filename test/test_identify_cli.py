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

"""The identify tool in-process: table, JSON, parameter file, plot, exit statuses."""

import json

import numpy as np
import pytest

from hasel_ros.cli import identify
from hasel_ros.config.paramfile import load_parameters
from hasel_ros.model.actuator import Actuator
from hasel_ros.model.simulator import simulate


def write_csv(path, times, voltages, strokes):
    np.savetxt(path, np.column_stack((times, voltages, strokes)), delimiter=',',
               header='time,voltage,stroke', comments='', fmt='%.10g')
    return str(path)


def square(actuator, seconds=4.0, on=(0.05, 1.8), noise=0.005, seed=1):
    times = np.arange(int(seconds * 1000)) / 1000.0
    voltages = np.where((times >= on[0]) & (times < on[1]), 6000.0, 0.0)
    stroke = simulate(actuator, times, voltages).stroke
    stroke += np.random.default_rng(seed).normal(0.0, noise * np.ptp(stroke), stroke.size)
    return times, voltages, stroke


@pytest.fixture
def good_run(tmp_path, make_fig3):
    return write_csv(tmp_path / 'run.csv', *square(make_fig3(1.4)))


def test_a_good_fit_prints_the_table_and_writes_a_file_every_tool_takes(tmp_path, good_run,
                                                                        capsys):
    output = tmp_path / 'fitted.yaml'
    assert identify.main([good_run, '--preset', 'fig3_viscous', '--output', str(output)]) == 0
    text = capsys.readouterr().out
    assert 'viscosity (Pa s)' in text and 't_R (ms)' in text and 'poor' not in text
    fitted = load_parameters(output)
    assert fitted['viscosity'] == pytest.approx(1.4, rel=0.01)
    assert fitted['frequency'] == 0.25        # the preset's other parameters are kept
    assert Actuator.from_mapping(fitted).viscosity == fitted['viscosity']


def test_json_has_the_contract_keys(good_run, capsys):
    assert identify.main([good_run, '--preset', 'fig3_viscous', '--json', '--fit',
                          'viscosity']) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result['fitted']) == set(result['standard_error']) == {'viscosity'}
    assert result['fitted']['viscosity'] == pytest.approx(1.4, rel=0.01)
    assert 0.0 < result['rms_residual'] < 0.01
    for key in ('measured', 'model'):
        assert set(result[key]) == {'t_rise', 't_fall', 'e_eq'}
    assert result['model']['t_rise'] == pytest.approx(result['measured']['t_rise'], rel=0.05)


def test_plot_writes_a_png(tmp_path, good_run, capsys):
    path = tmp_path / 'fit.png'
    assert identify.main([good_run, '--preset', 'fig3_viscous', '--plot', str(path)]) == 0
    assert path.read_bytes().startswith(b'\x89PNG')


def test_a_poor_fit_exits_1_with_the_table_and_no_file(tmp_path, make_fig3, capsys):
    times, voltages, rise = square(make_fig3(0.3), seconds=12.0, on=(0.05, 4.05))
    _, _, fall = square(make_fig3(3.0), seconds=12.0, on=(0.05, 4.05))
    path = write_csv(tmp_path / 'spliced.csv', times, voltages,
                     np.where(times < 4.05, rise, fall))
    output = tmp_path / 'fitted.yaml'
    assert identify.main([path, '--preset', 'fig3_viscous', '--output', str(output)]) == 1
    captured = capsys.readouterr()
    assert 'poor fit: the model cannot follow the rise, fall' in captured.out
    assert 'not written' in captured.err and not output.exists()


@pytest.mark.parametrize('edit, arguments, message', [
    (lambda t, v, x: (t, 0 * v, x), [], 'no voltage edge'),
    (lambda t, v, x: (t, v, 0 * x + 1e-3), [], 'the stroke is constant'),
    (lambda t, v, x: (t, v, np.where((t > 1) & (t < 1.5), np.nan, x)), [], 'NaN for'),
    (None, ['--fit', 'viscosity', 'colour'], 'colour: is not a parameter of the model'),
    (None, ['--fit', 'viscosity', 'eta'], 'cannot fit viscosity, eta'),
    (None, ['--output', '/nonexistent/fitted.yaml'], 'does not exist'),
])
def test_bad_input_exits_2_with_the_reason(tmp_path, make_fig3, capsys, edit, arguments,
                                           message):
    samples = square(make_fig3(1.4))
    path = write_csv(tmp_path / 'run.csv', *(edit(*samples) if edit else samples))
    assert identify.main([path, '--preset', 'fig3_viscous', *arguments]) == 2
    error = capsys.readouterr().err
    assert message in error and 'Traceback' not in error
