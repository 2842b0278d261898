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
from test_analyze_cli import write_bag
from test_calibration import GAIN, RESISTANCE, rig_recording, rig_stack, STRAY

from hasel_ros.cli import identify
from hasel_ros.config.paramfile import load_parameters
from hasel_ros.model.actuator import Actuator
from hasel_ros.model.simulator import simulate
from hasel_ros.sensing.calibration import CalibrationFit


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


def spliced_run(tmp_path, make_fig3):
    """Return a recording whose rise is a faster oil's than its fall: no viscosity fits both."""
    times, voltages, rise = square(make_fig3(0.3), seconds=12.0, on=(0.05, 4.05))
    _, _, fall = square(make_fig3(3.0), seconds=12.0, on=(0.05, 4.05))
    return write_csv(tmp_path / 'spliced.csv', times, voltages,
                     np.where(times < 4.05, rise, fall))


def test_a_poor_fit_exits_0_and_writes_its_verdict_in_the_file(tmp_path, make_fig3, capsys):
    path = spliced_run(tmp_path, make_fig3)
    output = tmp_path / 'fitted.yaml'
    assert identify.main([path, '--preset', 'fig3_viscous', '--output', str(output)]) == 0
    captured = capsys.readouterr()
    assert 'poor fit: the model cannot follow the rise, fall' in captured.out
    header = output.read_text().splitlines()[0]
    assert 'Verdict: poor: the model cannot follow the rise, fall' in header
    assert 'misfit phases: rise, fall' in header
    assert load_parameters(output)['viscosity'] > 0.0
    assert identify.main([path, '--preset', 'fig3_viscous', '--json']) == 0
    document = json.loads(capsys.readouterr().out)
    assert document['poor'] and document['verdict'].startswith('poor')
    assert document['misfit_phases'] == ['rise', 'fall']


def test_strict_makes_a_poor_fit_exit_1_without_the_file(tmp_path, make_fig3, capsys):
    path = spliced_run(tmp_path, make_fig3)
    output = tmp_path / 'fitted.yaml'
    assert identify.main([path, '--preset', 'fig3_viscous', '--output', str(output),
                          '--strict']) == 1
    captured = capsys.readouterr()
    assert 'poor fit' in captured.out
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


def test_a_bag_without_the_topic_or_joint_lists_what_it_has(tmp_path, make_fig3, capsys):
    csv_path = write_csv(tmp_path / 'run.csv', *square(make_fig3(1.4)))
    bag = write_bag(tmp_path / 'run1', csv_path, joint='finger1', others=('/finger1/strain',))
    assert identify.main([str(bag), '--preset', 'fig3_viscous', '--joint', 'finger1',
                          '--topic', '/finger1/joint_states']) == 2
    error = capsys.readouterr().err
    assert ("has no topic '/finger1/joint_states'; it has: /joint_states "
            '(sensor_msgs/msg/JointState), /finger1/strain (std_msgs/msg/Float64)') in error
    assert identify.main([str(bag), '--preset', 'fig3_viscous']) == 2
    error = capsys.readouterr().err
    assert "has joint 'hasel'; its joints: finger1 (--joint NAME chooses one)" in error
    assert 'Traceback' not in error


# the capacitance calibration ----------------------------------------------------------


def write_with_current(path, times, voltages, strokes, currents):
    np.savetxt(path, np.column_stack((times, voltages, strokes, currents)), delimiter=',',
               header='time,voltage,stroke,current', comments='', fmt='%.10g')
    return str(path)


@pytest.fixture(scope='module')
def rig_run(tmp_path_factory):
    """Write a staircase on the rig of test_calibration (gain 0.8, 200 pF stray) with a current."""
    times, voltages, currents, strokes = rig_recording(rig_stack())
    strokes += np.random.default_rng(2).normal(0.0, 1e-6, strokes.size)
    return write_with_current(tmp_path_factory.mktemp('rig') / 'rig.csv', times, voltages,
                              strokes, currents)


RIG = ['--preset', 'fig3_viscous', '--fit', 'viscosity', '--set',
       f'series_resistance={RESISTANCE}']


def test_the_calibration_is_fitted_reported_and_written(rig_run, tmp_path, capsys):
    output = tmp_path / 'fitted.yaml'
    assert identify.main([rig_run, *RIG, '--output', str(output), '--json']) == 0
    calibration = json.loads(capsys.readouterr().out)['calibration']
    errors = calibration['standard_error']
    fitted = load_parameters(output)
    assert fitted['capacitance_gain'] == pytest.approx(calibration['capacitance_gain'])
    assert abs(fitted['capacitance_gain'] - GAIN) < 2 * errors['capacitance_gain']
    assert abs(fitted['capacitance_offset'] - STRAY) < 2 * errors['capacitance_offset']
    assert calibration['holds'] == 10 and 0.0 < calibration['rms_strain'] < 2e-3
    assert f'capacitance_gain {fitted["capacitance_gain"]:.6g}' in output.read_text()  # comment


def test_the_calibration_table_gives_values_and_errors():
    fit = CalibrationFit(0.91, 7.6e-11, 0.017, 2.2e-11, np.arange(10), np.ones(10),
                         np.ones(10), np.ones(10), 6e-4)
    lines = identify.format_calibration(fit, '').splitlines()
    assert lines[0] == 'capacitance calibration of self-sensing, from 10 settled holds:'
    assert lines[1].split() == ['capacitance_gain', '0.91', '0.017']
    assert lines[2].split() == ['capacitance_offset', '(F)', '7.6e-11', '2.2e-11']
    assert lines[3] == '  rms residual 0.06 % strain'


def test_the_calibration_is_skipped_with_the_reason(rig_run, tmp_path, make_fig3, capsys):
    table = np.loadtxt(rig_run, delimiter=',', skiprows=1)
    times, voltages, currents, strokes = rig_recording(rig_stack(), levels=(6000.0,) * 4)
    output = tmp_path / 'fitted.yaml'
    for path, arguments, reason in (
            (write_csv(tmp_path / 'no_current.csv', *table[:, :3].T), RIG,
             'the recording has no current'),
            (write_with_current(tmp_path / 'ideal.csv', *square(make_fig3(0.96)),
                                np.zeros(4000)), RIG[:-2], 'the actuator is an ideal source'),
            (write_with_current(tmp_path / 'one_level.csv', times, voltages, strokes, currents),
             RIG, 'the 4 settled holds span strains')):
        assert identify.main([path, *arguments, '--output', str(output)]) == 0
        assert f'capacitance calibration skipped: {reason}' in capsys.readouterr().out
        assert 'capacitance_gain' not in load_parameters(output)


def test_a_fit_that_does_not_converge_exits_1_without_the_file(tmp_path, good_run, capsys,
                                                               monkeypatch):
    from hasel_ros.analysis import identification

    def one_step(*args, **kwargs):
        return least_squares(*args, **{**kwargs, 'max_nfev': 1})
    least_squares = identification.least_squares
    monkeypatch.setattr(identification, 'least_squares', one_step)
    output = tmp_path / 'fitted.yaml'
    assert identify.main([good_run, '--preset', 'fig3_viscous', '--output', str(output),
                          '--json']) == 1
    assert json.loads(capsys.readouterr().out)['converged'] is False
    assert not output.exists()
