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
Bad input to predict, simulate and analyze: exit 0 or 2, never a traceback, never unbounded.

The hypothesis cases call each tool's main(argv) in-process; a few cases run
the installed executables for the exact exit status and for a closed pipe.
The observer's diagnostics get the same treatment for an absurd voltage.
"""

import json
import math
import subprocess

from hypothesis import event, given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from hasel_ros.cli import analyze, predict, simulate
from hasel_ros.model import prediction
from hasel_ros.model.actuator import ACTUATOR_SETTINGS, MEASUREMENT_CHAIN
from hasel_ros.model.simulator import simulate as simulate_model
from hasel_ros.nodes import diagnostics
from hasel_ros.nodes.observer import ObserverNode

BUDGET = 2000
"""Sample budget of simulate in the in-process cases (its MAX_SAMPLES, patched)."""

SPECIAL = ['0', '-0', '1', '-1', '-5', 'nan', 'inf', '-inf', '1e308', '-1e308', '1e-320',
           '1e9', '1e12', '1e-12', '1e100', '1e-100', '', ' ', 'x', '1e', '0x10', '6 kV']

numbers = st.one_of(
    st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True).map(repr),
              st.integers(-10 ** 15, 10 ** 15).map(str), st.text(max_size=8)),
    st.one_of(st.floats(0.05, 50.0).map(repr), st.integers(0, 5).map(str)))
"""Option values: huge, tiny, negative, nan, inf and plain strings, or (half) modest numbers."""

CASES = settings(max_examples=60, deadline=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])


def options(names):
    """Strategy: a list of ``--name=value`` for a random subset of ``names``."""
    return st.lists(st.tuples(st.sampled_from(names), numbers), max_size=4).map(
        lambda pairs: [f'--{name}={value}' for name, value in pairs])


overrides = st.lists(st.tuples(st.sampled_from(sorted(ACTUATOR_SETTINGS) + ['bogus']), numbers),
                     max_size=2).map(
    lambda pairs: [argument for name, value in pairs for argument in ('--set',
                                                                      f'{name}={value}')])


def call(main, argv, capsys):
    """Run ``main(argv)`` in-process; return (status, stdout, stderr)."""
    capsys.readouterr()
    try:
        status = main(argv)
    except SystemExit as error:          # argparse refuses an option
        status = error.code
    captured = capsys.readouterr()
    assert status in (0, 2), (argv, status, captured.err)
    assert 'Traceback' not in captured.err
    if status == 2:
        assert captured.err.strip(), argv
    return status, captured.out, captured.err


@pytest.fixture
def small_budget(monkeypatch):
    monkeypatch.setattr(simulate, 'MAX_SAMPLES', BUDGET)


@CASES
@given(arguments=options(['rate', 'frequency', 'cycles', 'start-delay', 'duty-cycle',
                          'voltage']),
       actuator=overrides, summary=st.booleans(), preset=st.sampled_from(
           ['fig3_viscous', 'fig3_inertial']))
def test_simulate_exits_0_or_2_within_the_budget(capsys, small_budget, arguments, actuator,
                                                 summary, preset):
    # A run of 450 samples, within the budget, that the arguments may change.
    argv = ['--preset', preset, '--rate=100', '--cycles=1', *actuator, *arguments]
    argv += ['--summary'] if summary else []
    status, out, err = call(simulate.main, argv, capsys)
    event(f'exit {status}')
    if status == 0:
        rows = out.splitlines()
        sensed = 'time,voltage,stroke,strain' + (',actuator_stroke' if any(
            name in MEASUREMENT_CHAIN and float(value) != 0.0
            for name, value in (setting.split('=') for setting in actuator[1::2])) else '')
        assert rows[0] in (sensed, sensed + ',current')
        assert 2 <= len(rows) - 1 <= BUDGET
        assert np.all(np.isfinite(np.loadtxt(rows[1:], delimiter=',', ndmin=2)))
        assert not summary or 't_R (ms)' in err


def decades(low, high):
    """Strategy: floats spread evenly over the decades 10**low to 10**high."""
    return st.floats(low, high).map(lambda exponent: 10.0 ** exponent)


@CASES
@given(rate=st.one_of(decades(1, 3), decades(1, 3), decades(-6, 308)),
       frequency=st.one_of(decades(-1, 1), decades(-1, 1), decades(-300, 12)),
       cycles=st.one_of(st.integers(0, 3), st.integers(0, 3), st.integers(0, 10 ** 12)),
       delay=st.one_of(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1e300)),
       duty=st.floats(0.01, 0.99))
def test_simulate_runs_within_the_budget_or_names_the_limit(capsys, small_budget, rate,
                                                            frequency, cycles, delay, duty):
    argv = ['--preset', 'fig3_viscous', f'--rate={rate!r}', f'--frequency={frequency!r}',
            f'--cycles={cycles}', f'--start-delay={delay!r}', f'--duty-cycle={duty!r}']
    status, out, err = call(simulate.main, argv, capsys)
    samples = (delay + (cycles or 3) / frequency) * rate
    shortest_phase = min(duty, 1.0 - duty) / frequency * rate
    event(f'exit {status}')
    if samples >= BUDGET:
        assert status == 2 and f'more than the limit of {BUDGET}' in err
    elif shortest_phase < 2:
        assert status == 2 and 'fewer than 2' in err
    else:
        assert status == 0 and len(out.splitlines()) - 1 == math.floor(samples) + 1


@CASES
@given(arguments=options(['voltage']), actuator=overrides, as_json=st.booleans())
def test_predict_exits_0_or_2(capsys, arguments, actuator, as_json):
    argv = ['--preset', 'fig3_viscous', *actuator, *arguments] + (['--json'] if as_json else [])
    status, out, err = call(predict.main, argv, capsys)
    event(f'exit {status}')
    if status == 0 and as_json:
        result = json.loads(out)
        assert result['phi'] <= prediction.PHI_MAX
        assert result['t_rise'] is None or math.isfinite(result['t_rise'])
    elif status == 2:
        assert err.startswith(('error: ', 'usage: '))


@pytest.fixture(scope='module')
def recordings(tmp_path_factory):
    """Name -> path of good and bad recordings."""
    directory = tmp_path_factory.mktemp('recordings')
    good = directory / 'good.csv'
    assert simulate.main(['--preset', 'fig3_viscous', '--cycles', '2', '--rate', '200',
                          '--output', str(good)]) == 0
    text = good.read_text()
    lines = text.splitlines()
    files = {'good': text, 'bom': '\ufeff' + text,
             'reversed': '\n'.join([lines[0], *lines[:0:-1]]) + '\n',
             'header only': lines[0] + '\n', 'empty': '',
             'no stroke': 'time,voltage\n0,0\n', 'words': 'time,voltage,stroke\na,b,c\n',
             'huge': lines[0] + '\n' + ''.join(f'{k},1e300,1e300,0\n' for k in range(50))}
    paths = {}
    for name, content in files.items():
        paths[name] = directory / f'{name.replace(" ", "_")}.csv'
        paths[name].write_text(content)
    paths['binary'] = directory / 'binary.csv'
    paths['binary'].write_bytes(bytes(range(256)) * 4)
    paths['missing'] = directory / 'missing.csv'
    paths['directory'] = directory
    paths['bag without metadata'] = directory / 'bag'
    paths['bag without metadata'].mkdir()
    return paths


@CASES
@given(name=st.sampled_from(['good', 'good', 'bom', 'reversed', 'header only', 'empty',
                             'no stroke', 'words', 'huge', 'binary', 'missing', 'directory',
                             'bag without metadata']),
       arguments=options(['filter-window', 'window', 'rest-length', 'voltage-threshold',
                          'topic', 'joint']),
       as_json=st.booleans())
def test_analyze_exits_0_1_or_2(capsys, recordings, name, arguments, as_json):
    argv = [str(recordings[name]), '--preset', 'fig3_viscous', *arguments]
    argv += ['--json'] if as_json else []
    capsys.readouterr()
    try:
        status = analyze.main(argv)
    except SystemExit as error:
        status = error.code
    captured = capsys.readouterr()
    event(f'exit {status}')
    assert status in (0, 1, 2) and 'Traceback' not in captured.err, (argv, captured.err)
    if status == 0 and as_json:
        assert len(json.loads(captured.out)) >= 1
    if name in ('good', 'bom') and not arguments:
        assert status == 0
    if name == 'reversed' and not arguments:
        assert status == 2 and 'times are not increasing' in captured.err


# --- the installed executables ----------------------------------------------

def run(install_tree, name, *args, **kwargs):
    return subprocess.run([str(install_tree / 'lib' / 'hasel_ros' / name), *args],
                          capture_output=True, text=True, timeout=120, **kwargs)


@pytest.mark.parametrize('name, args, message', [
    ('predict', ['--voltage', '1e100'], 'phi = 3.112e+192 is outside the model'),
    ('simulate', ['--rate', '1e9'], 'more than the limit of 1e+07'),
    ('simulate', ['--rate', '1e308'], 'inf samples, more than the limit'),
    ('simulate', ['--frequency', '1e-12'], 'more than the limit of 1e+07'),
    ('simulate', ['--start-delay', '1e12'], 'more than the limit of 1e+07'),
    ('simulate', ['--cycles', '-5'], 'cycles must be an integer >= 0'),
    ('simulate', ['--cycles', '1e9'], "invalid int value: '1e9'"),
    ('simulate', ['--output', '/'], 'is a directory'),
])
def test_installed_tools_exit_2_with_the_reason(install_tree, name, args, message):
    result = run(install_tree, name, '--preset', 'fig3_viscous', *args)
    assert result.returncode == 2 and message in result.stderr
    assert 'Traceback' not in result.stderr and result.stdout == ''


def test_simulate_validates_the_summary_before_writing(install_tree, tmp_path):
    output = tmp_path / 'run.csv'
    result = run(install_tree, 'simulate', '--preset', 'fig3_viscous', '--frequency', '1e9',
                 '--summary', '--output', str(output))
    assert result.returncode == 2 and 'fewer than 2' in result.stderr
    assert not output.exists()


def closed_pipe(install_tree, name, *args):
    """Run ``name``, read a little of its output, close the pipe; return (status, stderr)."""
    process = subprocess.Popen([str(install_tree / 'lib' / 'hasel_ros' / name), *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout.read(100)
    process.stdout.close()
    try:
        _, err = process.communicate(timeout=120)
    finally:
        process.kill()
    return process.returncode, err.decode()


def test_a_closed_pipe_ends_the_tools_quietly(install_tree, tmp_path):
    # 1200 short cycles: analyze prints far more than the 64 KiB that a pipe holds.
    times = np.arange(48_000) / 1000.0
    voltages = np.where((times % 0.04) < 0.02, 6000.0, 0.0)
    strokes = np.where(voltages > 0.0, 1e-3, 0.0)
    recording = tmp_path / 'many.csv'
    np.savetxt(recording, np.column_stack((times, voltages, strokes)), delimiter=',',
               header='time,voltage,stroke', comments='')
    for name, args in (('simulate', ['--preset', 'fig3_viscous']),
                       ('analyze', [str(recording), '--preset', 'fig3_viscous']),
                       ('analyze', [str(recording), '--preset', 'fig3_viscous', '--json'])):
        status, err = closed_pipe(install_tree, name, *args)
        assert status == 141 and err == '', (name, args, err)


# --- the observer's diagnostics ---------------------------------------------

def feed_one_cycle(observer, actuator, voltage):
    """Feed one square-wave cycle at ``voltage`` (V) and the start of the next, at 200 Hz."""
    times = np.arange(1000) / 200.0
    on = ((times >= 0.5) & (times < 2.5)) | (times >= 4.5)
    trajectory = simulate_model(actuator, times, np.where(on, actuator.amplitude, 0.0))
    for time, is_on, stroke in zip(times, on, trajectory.stroke):
        observer.analyzer.feed(100.0 + time, voltage if is_on else 0.0, stroke)
    assert observer.analyzer.cycles and observer.analyzer.cycles[-1].voltage == voltage


def test_observer_predicts_once_per_actuator_and_voltage(harness, viscous, monkeypatch):
    observer = harness.add(ObserverNode(context=harness.context))
    calls = []

    def counted(actuator, voltage=None, rest_length=None):
        calls.append((actuator, voltage))
        return real(actuator, voltage, rest_length)

    real = prediction.predict
    monkeypatch.setattr(prediction, 'predict', counted)
    voltage = viscous.voltage_for_phi(20.0)       # outside the table: simulated, 60 ms
    feed_one_cycle(observer, viscous, voltage)
    for _ in range(3):
        status = diagnostics.Status()
        observer._joints[0].cycles_status(status)
        observer._joints[0].regime_status(diagnostics.Status())
    assert calls.count((observer.analyzer.actuator, voltage)) <= 1
    assert calls.count((observer.analyzer.actuator, None)) <= 1
    assert float(status.values['model t_rise (s)']) > 0.0


def test_observer_predicts_what_its_stroke_sensor_would_see(harness, viscous):
    from rclpy.parameter import Parameter
    observer = harness.add(ObserverNode(context=harness.context, parameter_overrides=[
        Parameter('sensor_window', value=0.4)]))
    feed_one_cycle(observer, viscous, viscous.amplitude)
    status = diagnostics.Status()
    observer._joints[0].cycles_status(status)
    assert 'the measurement chain' in status.values['model seen through']
    own = prediction.predict(viscous, viscous.amplitude)
    assert float(status.values['model t_rise (s)']) == pytest.approx(prediction.predict(
        viscous.with_values(sensor_window=0.4), viscous.amplitude).t_rise)
    assert float(status.values['model t_rise (s)']) > own.t_rise


def test_observer_diagnostics_say_why_there_is_no_prediction(harness, viscous):
    limit = f'at most {prediction.PHI_MAX:g}'
    observer = harness.add(ObserverNode(context=harness.context))
    feed_one_cycle(observer, viscous, 1e100)
    status, regime = diagnostics.Status(), diagnostics.Status()
    observer._joints[0].cycles_status(status)
    observer._joints[0].regime_status(regime)
    assert status.level >= diagnostics.WARN
    assert 'no model prediction at 1e+100 V' in status.message and limit in status.message
    assert 'no model prediction' not in regime.message


YAML_VALUES = st.one_of(
    st.sampled_from(['0.96', '1e-3', '"1e-3"', '-1', 'nan', '.inf', '1e400', 'true', 'null',
                     '[]', '[1, 2]', '{a: 1}', "'x'", '""', '0x10', '6000']),
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=6).map(repr))
"""YAML scalars and collections of every kind, as text."""

YAML_NAMES = st.sampled_from(sorted(ACTUATOR_SETTINGS) + [
    'viscocity', 'joint_name', 'rate', 'sample_rate', 'waveform', 'frequency', 'cycles',
    'bogus', 'qos_overrides', 'use_sim_time', ''])


@CASES
@given(pairs=st.lists(st.tuples(YAML_NAMES, YAML_VALUES), max_size=6),
       layout=st.sampled_from(['wildcard', 'node', 'bare', 'empty', 'list', 'broken']))
def test_parameter_files_exit_0_or_2_with_a_reason(tmp_path_factory, capsys, pairs, layout):
    body = ''.join(f'    {name or "x"}: {value}\n' for name, value in pairs)
    text = {'wildcard': f'/**:\n  ros__parameters:\n{body}',
            'node': f'/**:\n  ros__parameters:\n    viscosity: 0.96\nplant:\n'
                    f'  ros__parameters:\n{body}',
            'bare': body, 'empty': '', 'list': '- 1\n- 2\n',
            'broken': '/**:\n  ros__parameters: [\n'}[layout]
    path = tmp_path_factory.mktemp('params') / 'actuator.yaml'
    path.write_text(text)
    event(layout)
    call(predict.main, ['--params', str(path)], capsys)


@pytest.mark.parametrize('joints, message', [
    (['a1', 'a1'], "names 'a1' more than once: two actuators for one joint"),
    (['a1', '/a1/'], "'/a1/' is not a joint name"),
    (['1st'], "'1st' is not a joint name")])
def test_bringup_refuses_bad_and_repeated_joints(capsys, joints, message):
    from hasel_ros.nodes import bringup
    with pytest.raises(SystemExit) as exit_status:
        bringup.parse(['bringup', '--preset', 'fig3_viscous', '--actuators', *joints])
    assert exit_status.value.code == 2
    assert message in capsys.readouterr().err
