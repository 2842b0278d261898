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

"""simulate plays every waveform of the command node, and replays a voltage file."""

import math

import numpy as np
import pytest

from hasel_ros.cli import simulate
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control import waveforms
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.model.actuator import PouchStack

PRESET = load_parameters(preset_path('fig3_viscous'))

SIGNALS = {
    'square': {'frequency': 0.5, 'duty_cycle': 0.3, 'cycles': 2},
    'ramped_square': {'frequency': 0.5, 'ramp_up_time': 0.2, 'ramp_down_time': 0.1,
                      'cycles': 2, 'polarity_reversal': False},
    'sine': {'frequency': 0.5, 'amplitude': 4000.0, 'offset': 2000.0, 'cycles': 2},
    'triangle': {'frequency': 0.5, 'amplitude': 3000.0, 'offset': 3000.0, 'cycles': 1},
    'chirp': {'frequency': 0.5, 'chirp_f1': 5.0, 'chirp_duration': 3.0,
              'chirp_method': 'logarithmic', 'cycles': 1},
    'sequence': {'frequency': 0.5, 'sequence_points': [0.1, 1000.0, 0.5, 5000.0, 1.5, -2000.0],
                 'sequence_interpolation': 'linear', 'cycles': 2},
    'constant': {'frequency': 1.0, 'amplitude': 2500.0, 'cycles': 2},
}
"""Settings of one run per waveform (on the preset's start_delay of 0.5 s)."""


def run(capsys, *argv):
    """Run simulate in-process; return (status, stdout, stderr)."""
    capsys.readouterr()
    try:
        status = simulate.main(['--preset', 'fig3_viscous', *argv])
    except SystemExit as error:         # argparse refuses an option
        status = error.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def table(text):
    rows = text.splitlines()
    assert rows[0] == 'time,voltage,stroke,strain'
    return np.loadtxt(rows[1:], delimiter=',', ndmin=2)


def yaml(value):
    return str(value).lower() if isinstance(value, bool) else str(value)


@pytest.mark.parametrize('waveform', waveforms.WAVEFORMS)
def test_every_waveform_plays_as_the_command_node_would(capsys, waveform):
    settings = SIGNALS[waveform]
    sets = [f'--set={name}={yaml(value)}' for name, value in settings.items()]
    status, out, err = run(capsys, '--set', f'waveform={waveform}', *sets, '--rate', '200')
    assert status == 0, err
    result = table(out)
    signal = waveforms.Signal(waveform, **{
        name: PRESET[name] for name in waveforms.SIGNAL_SETTINGS
        if name in PRESET and name != 'waveform'} | settings)
    # The signal's own end: start delay + cycles, both ends sampled.
    assert result[-1, 0] == pytest.approx(signal.end_time)
    np.testing.assert_allclose(result[:, 1], signal.value(result[:, 0]), rtol=1e-8, atol=1e-6)
    assert np.ptp(result[:, 1]) > 0.0 and np.ptp(result[:, 2]) > 0.0


def test_the_issue_example_runs_20_s_of_a_sine_at_10_khz(capsys, tmp_path):
    output = tmp_path / 'out.csv'
    status, _, err = run(capsys, '--set', 'waveform=sine', '--set', 'amplitude=6000',
                         '--set', 'offset=3000', '--set', 'frequency=0.1', '--duration', '20',
                         '--rate', '10000', '--output', str(output))
    assert status == 0, err
    result = table(output.read_text())
    assert len(result) == 200_001 and result[-1, 0] == pytest.approx(20.0)
    expected = waveforms.Signal('sine', amplitude=6000.0, offset=3000.0, frequency=0.1,
                                start_delay=0.5).value(result[:, 0])
    np.testing.assert_allclose(result[:, 1], expected, rtol=1e-8, atol=1e-6)


def test_a_duration_runs_a_forever_signal_past_three_cycles(capsys):
    status, out, _ = run(capsys, '--cycles', '0', '--duration', '13', '--rate', '50')
    result = table(out)
    assert status == 0 and result[-1, 0] == pytest.approx(13.0)
    # 0.25 Hz from 0.5 s: the fourth cycle, odd so negative, is on from 12.5 s.
    assert result[np.searchsorted(result[:, 0], 12.6), 1] == -6000.0


def test_the_summary_tabulates_square_cycles_and_notes_other_waveforms(capsys, tmp_path):
    output = str(tmp_path / 'run.csv')
    status, out, _ = run(capsys, '--cycles', '2', '--summary', '--output', output)
    assert status == 0 and 't_R (ms)' in out
    assert len([line for line in out.splitlines() if line.startswith('      ')]) == 2
    status, out, _ = run(capsys, '--set', 'waveform=triangle', '--cycles', '1', '--summary',
                         '--output', output)
    assert status == 0 and 'no per-cycle t_R and t_F' in out and 'peak strain' in out


def test_a_charging_model_writes_the_monitored_current(capsys):
    """The plant's current: SimulatedBackend's through the monitor of the same settings."""
    charging = ['--cycles', '1', '--set', 'series_resistance=2e7', '--set', 'units_in_series=2']
    status, out, err = run(capsys, *charging)
    rows = out.splitlines()
    assert status == 0 and rows[0] == 'time,voltage,stroke,strain,pouch_stroke,current', err
    exact = np.loadtxt(rows[1:], delimiter=',')
    stack = PouchStack.from_mapping({**PRESET, 'series_resistance': 2e7, 'units_in_series': 2})
    backend = SimulatedBackend(stack.pouch, 2)
    current = []
    for time, voltage in exact[:, :2]:
        current.append(backend.read(time).current)
        backend.apply(voltage)
    np.testing.assert_allclose(exact[:, 5], current, rtol=1e-8, atol=1e-15)
    noise, offset = 3e-6, 1e-6
    status, out, _ = run(capsys, *charging, '--set', f'current_noise={noise}', '--set',
                         f'current_offset={offset}', '--set', 'seed=4')
    error = np.loadtxt(out.splitlines()[1:], delimiter=',')[:, 5] - exact[:, 5]
    assert status == 0 and error.std() == pytest.approx(noise, rel=0.05)
    assert error.mean() == pytest.approx(offset, abs=4 * noise / math.sqrt(error.size))
    status, out, _ = run(capsys, *charging, '--set', 'current_full_scale=1e-4')
    assert status == 0 and np.loadtxt(out.splitlines()[1:], delimiter=',')[:, 5].max() == 1e-4


def write(path, text, encoding='utf-8'):
    path.write_text(text, encoding=encoding)
    return str(path)


def test_a_voltage_file_is_replayed_with_hold(capsys, tmp_path):
    history = write(tmp_path / 'monitor.csv', 'time,current,voltage\n'
                    '0.05,0.0,1000\n0.2,1e-6,5000.5\n# a comment\n\n0.5,0,-3000\n',
                    encoding='utf-8-sig')      # with a byte order mark
    status, out, err = run(capsys, '--voltage-file', history, '--rate', '100')
    assert status == 0, err
    result = table(out)
    assert result[-1, 0] == pytest.approx(0.5)     # the file's last time
    expected = np.select([result[:, 0] >= 0.5 - 1e-12, result[:, 0] >= 0.2 - 1e-12,
                          result[:, 0] >= 0.05 - 1e-12], [-3000.0, 5000.5, 1000.0], 0.0)
    np.testing.assert_array_equal(result[:, 1], expected)
    status, out, _ = run(capsys, '--voltage-file', history, '--rate', '100', '--duration', '1')
    assert status == 0 and table(out)[-1, 1] == -3000.0 and len(table(out)) == 101


def test_a_simulate_output_replays_to_the_same_strain(capsys, tmp_path):
    first = tmp_path / 'first.csv'
    assert run(capsys, '--cycles', '1', '--rate', '200', '--output', str(first))[0] == 0
    status, out, _ = run(capsys, '--voltage-file', str(first), '--rate', '200')
    assert status == 0
    np.testing.assert_allclose(table(out), table(first.read_text()), rtol=1e-6, atol=1e-12)


@pytest.mark.parametrize('argv, message', [
    (['--set', 'waveform=sawtooth'], 'waveform must be one of'),
    (['--set', 'wavefrom=sine'], 'did you mean waveform'),
    (['--set', 'offset=abc'], 'offset must be a finite number'),
    (['--set', 'cycles=1.5'], 'cycles must be an integer'),
    (['--set', 'waveform=sequence'], 'exactly one of sequence_points and sequence_file'),
    (['--set', 'waveform=sequence', '--set', 'sequence_points=[0, 7000]'], 'beyond amplitude'),
    (['--set', 'waveform=ramped_square', '--set', 'ramp_up_time=5'], 'ramp_up_time'),
    (['--set', 'waveform=sine', '--set', 'frequency=300', '--rate', '1000'], 'fewer than 2'),
    (['--set', 'waveform=sine', '--set', 'offset=1e200'], "outside the model's range"),
    (['--duration', '0'], 'duration must be finite and positive'),
    (['--duration', 'nan'], 'duration must be finite and positive'),
    (['--duration', '1e9'], 'more than the limit'),
    (['--set', 'sequence_points={a: 1}'], 'is a mapping'),
    (['--set', 'width'], 'NAME=VALUE'),
])
def test_bad_signal_options_exit_2_with_the_reason(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2 and message in err and out == ''


@pytest.mark.parametrize('text, message', [
    ('0,0\n1,6000\n', 'header naming the columns time and voltage'),
    ('time,voltage\n', 'a header but no rows'),
    ('time,voltage\n0,0\n0,1000\n', 'strictly increase'),
    ('time,voltage\n1,0\n0.5,1000\n', 'strictly increase'),
    ('time,voltage\n-1,0\n', '>= 0 s'),
    ('time,voltage\n0,x\n', 'line 2'),
    ('time,voltage\n0,1,2\n', 'line 2'),
    ('time,voltage\n0,nan\n', 'not finite'),
    ('time,voltage\n0,1e100\n', "outside the model's range"),
    ('time,voltage\n1e12,0\n', 'more than the limit'),
])
def test_bad_voltage_files_exit_2_with_the_reason(capsys, tmp_path, text, message):
    status, out, err = run(capsys, '--voltage-file', write(tmp_path / 'v.csv', text))
    assert status == 2 and message in err and out == ''


def test_a_voltage_file_refuses_signal_options_and_missing_files(capsys, tmp_path):
    history = write(tmp_path / 'v.csv', 'time,voltage\n0,0\n')
    status, _, err = run(capsys, '--voltage-file', history, '--frequency', '2')
    assert status == 2 and '--frequency' in err
    status, _, err = run(capsys, '--voltage-file', str(tmp_path / 'none.csv'))
    assert status == 2 and 'none.csv' in err
    (tmp_path / 'binary.csv').write_bytes(b'\xff\xfe\x00\x01')
    status, _, err = run(capsys, '--voltage-file', str(tmp_path / 'binary.csv'))
    assert status == 2 and 'not a text' in err
