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

"""Waveforms against their analytic definitions, and the validated Signal."""

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from hasel_ros.control import waveforms
from hasel_ros.control.waveforms import Signal

RATE = 10000.0


def sample_times(duration, rate=RATE):
    return np.arange(int(round(duration * rate)) + 1) / rate


def on_phases(voltages):
    """Return (start, stop) sample indices of each run of nonzero voltage."""
    on = np.concatenate(([False], voltages != 0.0, [False]))
    edges = np.flatnonzero(np.diff(on.astype(int)))
    return list(zip(edges[::2], edges[1::2]))


# --- square and ramped square -------------------------------------------------------------

def test_square_at_known_instants():
    # 2 Hz, 25 % duty, 0.3 s delay: on for 0.125 s from 0.3, 0.8, 1.3 s
    def v(t, **kw):
        return float(waveforms.square(t, 6000.0, 2.0, duty_cycle=0.25, start_delay=0.3, **kw))

    assert v(0.29) == 0.0
    assert v(0.35) == 6000.0 and v(0.42) == 6000.0
    assert v(0.43) == 0.0 and v(0.79) == 0.0
    assert v(0.85) == -6000.0                      # second cycle: reversed
    assert v(1.35) == 6000.0
    assert v(0.85, polarity_reversal=False) == 6000.0
    assert v(1.35, cycles=2) == 0.0                 # the third cycle does not happen


@pytest.mark.parametrize('function', ['square', 'ramped_square'])
@pytest.mark.parametrize('reversal', [True, False])
def test_polarity_reverses_cycle_by_cycle(function, reversal):
    frequency, cycles, delay = 4.0, 5, 0.1
    times = sample_times(delay + (cycles + 1) / frequency)
    voltages = getattr(waveforms, function)(times, 500.0, frequency, duty_cycle=0.4,
                                            polarity_reversal=reversal, cycles=cycles,
                                            start_delay=delay)
    phases = on_phases(voltages)
    assert len(phases) == cycles
    for k, (start, stop) in enumerate(phases):
        signs = np.sign(voltages[start:stop])
        expected = (-1.0) ** k if reversal else 1.0
        assert np.all(signs == expected)
        # each phase starts at its cycle's beginning (the ramp leaves its first sample at 0 V)
        assert times[start] == pytest.approx(delay + k / frequency, abs=1.5 / RATE)
        assert np.max(np.abs(voltages[start:stop])) == 500.0


def test_start_delay_and_cycle_count_bound_every_waveform():
    frequency, cycles, delay = 2.0, 3, 0.7
    end = delay + cycles / frequency
    times = sample_times(end + 1.0)
    settings = dict(frequency=frequency, cycles=cycles, start_delay=delay, amplitude=100.0,
                    offset=20.0, chirp_duration=0.5, chirp_f1=8.0,
                    sequence_points=[0.0, 50.0, 0.25, 80.0])
    for name in waveforms.WAVEFORMS:
        signal = Signal(name, **settings)
        voltages = signal.value(times)
        assert signal.end_time == pytest.approx(end, rel=1e-12)
        assert np.all(voltages[times < delay] == 0.0), name
        assert np.all(voltages[times >= end] == 0.0), name
        assert np.any(voltages[(times >= delay) & (times < end)] != 0.0), name
        assert np.any(voltages[(times >= end - 0.5) & (times < end)] != 0.0), name


def trapezoid_reference(times, amplitude, frequency, duty, up, down, delay, cycles):
    """Build the trapezoid from its corner points, cycle by cycle (np.interp)."""
    period = 1.0 / frequency
    result = np.zeros_like(times)
    for k in range(cycles):
        t0 = delay + k * period
        corners = t0 + np.array([0.0, up, duty * period, duty * period + down, period])
        inside = (times >= t0) & (times < t0 + period)
        shape = np.interp(times[inside], corners, [0.0, 1.0, 1.0, 0.0, 0.0])
        result[inside] = amplitude * (-1.0) ** k * shape
    return result


def test_ramped_square_is_the_trapezoid():
    args = dict(amplitude=4000.0, frequency=2.5, duty=0.6, up=0.05, down=0.12, delay=0.2,
                cycles=3)
    times = sample_times(2.0)
    voltages = waveforms.ramped_square(
        times, args['amplitude'], args['frequency'], duty_cycle=args['duty'],
        ramp_up_time=args['up'], ramp_down_time=args['down'], cycles=args['cycles'],
        start_delay=args['delay'])
    np.testing.assert_allclose(voltages, trapezoid_reference(times, **args), atol=1e-6)
    # dV/dt is limited to amplitude / ramp time
    slope = np.abs(np.diff(voltages)) * RATE
    assert slope.max() <= 4000.0 / 0.05 * (1 + 1e-6)


def test_ramped_square_without_ramps_is_the_square_wave():
    times = sample_times(3.0)
    settings = dict(duty_cycle=0.3, cycles=4, start_delay=0.25)
    np.testing.assert_array_equal(
        waveforms.ramped_square(times, 700.0, 1.5, ramp_up_time=0.0, ramp_down_time=0.0,
                                **settings),
        waveforms.square(times, 700.0, 1.5, **settings))


def test_ramps_must_fit_in_the_on_and_off_times():
    with pytest.raises(ValueError, match='ramp_up_time'):
        Signal('ramped_square', frequency=1.0, duty_cycle=0.2, ramp_up_time=0.25)
    with pytest.raises(ValueError, match='ramp_down_time'):
        Signal('ramped_square', frequency=1.0, duty_cycle=0.9, ramp_down_time=0.11)
    # the unused waveform does not care
    Signal('square', frequency=1.0, duty_cycle=0.2, ramp_up_time=0.25)


# --- sine, triangle, chirp, constant ------------------------------------------------------

def test_sine_and_triangle_with_offset():
    amplitude, frequency, offset, delay = 300.0, 3.0, 1000.0, 0.4
    times = sample_times(2.0)
    running = times >= delay
    phase = 2.0 * math.pi * frequency * (times - delay)
    sine = waveforms.sine(times, amplitude, frequency, offset=offset, start_delay=delay)
    np.testing.assert_allclose(sine[running], offset + amplitude * np.sin(phase[running]),
                               atol=1e-9)
    assert np.all(sine[~running] == 0.0)
    triangle = waveforms.triangle(times, amplitude, frequency, offset=offset, start_delay=delay)
    reference = offset + amplitude * 2.0 / math.pi * np.arcsin(np.sin(phase))
    np.testing.assert_allclose(triangle[running], reference[running], atol=1e-6)
    assert np.all(triangle[~running] == 0.0)
    assert triangle.max() == pytest.approx(offset + amplitude)
    assert triangle[running].min() == pytest.approx(offset - amplitude)


def sweep_frequency(t, method, f0, f1, duration):
    """Instantaneous frequency, Hz, ``t`` s into a sweep: linear or geometric in time."""
    if method == 'linear':
        return f0 + (f1 - f0) * t / duration
    return f0 * (f1 / f0) ** (t / duration)


@pytest.mark.parametrize('method, f0, f1', [('linear', 1.0, 20.0), ('logarithmic', 0.5, 40.0),
                                            ('linear', 30.0, 2.0), ('logarithmic', 8.0, 8.0)])
def test_chirp_is_the_sine_of_the_integrated_frequency(method, f0, f1):
    # times exact in binary, so that no sample straddles the sweep boundary by rounding
    duration, delay, amplitude = 2.0, 0.25, 1200.0
    times = sample_times(delay + 2 * duration)
    voltages = waveforms.chirp(times, amplitude, f0, f1, duration, chirp_method=method,
                               cycles=2, start_delay=delay)
    first = (times >= delay) & (times < delay + duration)
    # phase = 2 pi times the integral of the frequency from the sweep's start, integrated
    # numerically on a grid ten times finer than the samples (exact for the linear law)
    fine = sample_times(duration, rate=10 * RATE)
    phase = 2.0 * math.pi * cumulative_trapezoid(
        sweep_frequency(fine, method, f0, f1, duration), fine, initial=0.0)
    reference = amplitude * np.sin(np.interp(times[first] - delay, fine, phase))
    np.testing.assert_allclose(voltages[first], reference, atol=1e-6 * amplitude)
    # the second cycle is the same sweep again
    second = (times >= delay + duration) & (times < delay + 2 * duration)
    np.testing.assert_allclose(voltages[second], reference[:second.sum()],
                               atol=1e-6 * amplitude)


def test_chirp_at_known_instants():
    # 1 -> 20 Hz over 2 s: t + 4.75 t^2 cycles swept, 5.75 at 1 s and 21 at the end
    def v(t):
        return float(waveforms.chirp(t, 1000.0, 1.0, 20.0, 2.0, start_delay=0.5))

    assert v(0.5) == pytest.approx(0.0, abs=1e-9)
    assert v(1.5) == pytest.approx(-1000.0)
    quarter = (math.sqrt(5.75) - 1.0) / 9.5        # t + 4.75 t^2 = 1/4: the first peak
    assert v(0.5 + quarter) == pytest.approx(1000.0)
    assert v(2.5 - 1e-9) == pytest.approx(0.0, abs=1e-3)


def test_chirp_offset_and_instantaneous_frequency():
    # Linear sweep 2 -> 10 Hz over 4 s: zero crossings of (v - offset) get closer linearly.
    times = sample_times(4.0, rate=100000.0)
    voltages = waveforms.chirp(times, 100.0, 2.0, 10.0, 4.0, offset=50.0)
    assert voltages.max() == pytest.approx(150.0, abs=1e-3)
    above = voltages - 50.0 > 0.0
    upward = times[1:][~above[:-1] & above[1:]]
    frequency = 1.0 / np.diff(upward)
    middle = 0.5 * (upward[1:] + upward[:-1])
    np.testing.assert_allclose(frequency, 2.0 + 2.0 * middle, rtol=2e-2)


def test_constant():
    times = sample_times(3.0)
    voltages = waveforms.constant(times, 2500.0, 0.5, cycles=1, start_delay=0.5)
    assert np.all(voltages[(times >= 0.5) & (times < 2.5)] == 2500.0)
    assert np.all(voltages[(times < 0.5) | (times >= 2.5)] == 0.0)
    assert np.all(waveforms.constant(times, 2500.0, 0.5) == 2500.0)


# --- sequence ----------------------------------------------------------------------------

POINTS = [(0.1, 100.0), (0.2, 300.0), (0.5, -200.0)]


@pytest.mark.parametrize('t, held, linear', [
    (0.05, 0.0, 0.0),          # before the first point: 0 V
    (0.15, 100.0, 200.0),
    (0.35, 300.0, 50.0),
    (0.8, -200.0, -200.0),     # after the last point: its voltage to the end of the cycle
    (1.15, 100.0, 200.0),      # the next cycle plays it again
])
def test_sequence_hold_and_linear(t, held, linear):
    assert float(waveforms.sequence(t, POINTS, 1.0)) == pytest.approx(held)
    assert float(waveforms.sequence(t, POINTS, 1.0, sequence_interpolation='linear')) == (
        pytest.approx(linear))


def test_sequence_points_as_a_flat_list():
    times = sample_times(2.0)
    flat = [value for point in POINTS for value in point]
    np.testing.assert_array_equal(waveforms.sequence(times, flat, 1.0),
                                  waveforms.sequence(times, POINTS, 1.0))


@pytest.mark.parametrize('points, match', [
    ([], 'pairs'),
    ([0.0, 1.0, 2.0], 'pairs'),
    ([(0.0, 1.0), (0.0, 2.0)], 'strictly increase'),
    ([(0.5, 1.0), (0.2, 2.0)], 'strictly increase'),
    ([(-0.1, 1.0)], r'\[0, 1 / frequency\]'),
    ([(0.0, 1.0), (1.5, 2.0)], r'\[0, 1 / frequency\]'),
    ([(0.0, float('nan'))], 'sequence_points'),
    (['a', 'b'], 'sequence_points'),
])
def test_bad_sequence_points_are_refused(points, match):
    with pytest.raises(ValueError, match=match):
        waveforms.sequence(0.0, points, 1.0)


def test_sequence_from_a_csv_file(tmp_path):
    with_header = tmp_path / 'with_header.csv'
    with_header.write_text('time,voltage\n0.1,100\n0.2,300\n\n# a comment\n0.5,-200\n')
    bare = tmp_path / 'bare.csv'
    bare.write_text('0.1, 100\n0.2, 300\n0.5, -200\n')
    # a simulate output file: extra columns are ignored
    simulated = tmp_path / 'simulated.csv'
    simulated.write_text('time,voltage,stroke,strain\n0.1,100,0,0\n0.2,300,1e-3,0.02\n'
                         '0.5,-200,0,0\n')
    times = sample_times(2.0)
    expected = waveforms.sequence(times, POINTS, 1.0, sequence_interpolation='linear')
    for path in (with_header, bare, simulated):
        np.testing.assert_array_equal(waveforms.read_sequence_file(path), np.array(POINTS))
        signal = Signal('sequence', sequence_file=str(path), frequency=1.0, amplitude=300.0,
                        sequence_interpolation='linear')
        np.testing.assert_array_equal(signal.value(times), expected)


@pytest.mark.parametrize('content, match', [
    ('', 'no \\(time, voltage\\) rows'),
    ('time,voltage\n', 'header but no rows'),
    ('time,volts\n0,1\n', 'name the columns time and voltage'),
    ('0.0,100\n0.1,abc\n', 'line 2'),
    ('0.0,100\n0.1\n', 'line 2'),
    ('0.0,100,7\n', 'line 1'),
    ('time,voltage\n0.0,100\n0.1,inf\n', 'non-finite'),
])
def test_malformed_csv_is_refused(tmp_path, content, match):
    path = tmp_path / 'sequence.csv'
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        Signal('sequence', sequence_file=str(path))


def test_unreadable_csv_is_refused(tmp_path):
    with pytest.raises(ValueError, match='cannot be read'):
        Signal('sequence', sequence_file=str(tmp_path / 'missing.csv'))
    with pytest.raises(ValueError, match='cannot be read'):
        Signal('sequence', sequence_file=str(tmp_path))          # a directory
    binary = tmp_path / 'binary.csv'
    binary.write_bytes(b'\xff\xfe\x00\x81')
    with pytest.raises(ValueError, match='not a text'):
        Signal('sequence', sequence_file=str(binary))


def test_sequence_must_be_given_once_and_within_amplitude(tmp_path):
    path = tmp_path / 'sequence.csv'
    path.write_text('0,100\n')
    with pytest.raises(ValueError, match='neither'):
        Signal('sequence')
    with pytest.raises(ValueError, match='both'):
        Signal('sequence', sequence_file=str(path), sequence_points=[0.0, 100.0])
    with pytest.raises(ValueError, match='beyond amplitude'):
        Signal('sequence', sequence_points=[0.0, 100.0, 0.1, -7000.0], amplitude=6000.0)


# --- the Signal ---------------------------------------------------------------------------

def test_signal_plays_the_waveform_functions():
    times = sample_times(3.0)
    signal = Signal('ramped_square', amplitude=800.0, frequency=1.0, duty_cycle=0.5,
                    ramp_up_time=0.1, ramp_down_time=0.2, cycles=2, start_delay=0.5)
    np.testing.assert_array_equal(
        signal.value(times),
        waveforms.ramped_square(times, 800.0, 1.0, 0.5, 0.1, 0.2, True, 2, 0.5))
    assert isinstance(signal.value(1.0), float)
    assert signal.value(0.6) == pytest.approx(800.0)
    assert signal.value(1.6) == pytest.approx(-800.0)


def test_signal_cycle_index_and_end_time():
    signal = Signal('square', frequency=2.0, cycles=3, start_delay=1.0)
    assert signal.period == 0.5
    assert signal.end_time == 2.5
    assert [signal.cycle(t) for t in (0.9, 1.0, 1.4, 1.6, 2.4, 2.5, 9.0)] == [
        None, 0, 0, 1, 2, None, None]
    forever = Signal('sine', frequency=2.0)
    assert forever.end_time is None
    assert forever.cycle(1000.2) == 2000
    sweep = Signal('chirp', frequency=1.0, chirp_duration=4.0, cycles=2)
    assert (sweep.period, sweep.end_time, sweep.cycle(5.0)) == (4.0, 8.0, 1)


def test_signal_defaults_and_settings():
    signal = Signal()
    assert signal.waveform == 'square'
    assert signal.settings == {name: spec.default
                               for name, spec in waveforms.SIGNAL_SETTINGS.items()}
    # ints are accepted for floats, and come back as floats
    assert Signal('sine', amplitude=100, frequency=2).settings['amplitude'] == 100.0


@pytest.mark.parametrize('settings, name', [
    ({'waveform': 'sqaure'}, 'waveform'),
    ({'frequency': 0.0}, 'frequency'),
    ({'frequency': -1.0}, 'frequency'),
    ({'frequency': float('inf')}, 'frequency'),
    ({'frequency': '1'}, 'frequency'),
    ({'duty_cycle': 0.0}, 'duty_cycle'),
    ({'duty_cycle': 1.0}, 'duty_cycle'),
    ({'duty_cycle': float('nan')}, 'duty_cycle'),
    ({'amplitude': -5.0}, 'amplitude'),
    ({'amplitude': float('nan')}, 'amplitude'),
    ({'amplitude': True}, 'amplitude'),
    ({'cycles': -1}, 'cycles'),
    ({'cycles': 1.5}, 'cycles'),
    ({'start_delay': -0.1}, 'start_delay'),
    ({'polarity_reversal': 'yes'}, 'polarity_reversal'),
    ({'ramp_up_time': -0.01}, 'ramp_up_time'),
    ({'offset': float('inf')}, 'offset'),
    ({'chirp_f1': 0.0}, 'chirp_f1'),
    ({'chirp_duration': 0.0}, 'chirp_duration'),
    ({'chirp_method': 'cubic'}, 'chirp_method'),
    ({'sequence_interpolation': 'spline'}, 'sequence_interpolation'),
    ({'sequence_points': 'abc'}, 'sequence_points'),
    ({'frequncy': 1.0}, 'frequncy'),
])
def test_bad_settings_are_refused_by_name(settings, name):
    with pytest.raises(ValueError, match=name):
        Signal(**settings)


def test_the_message_gives_the_allowed_range():
    with pytest.raises(ValueError, match=r'duty_cycle must be a finite number in \(0, 1\)'):
        Signal('square', duty_cycle=1.5)
    with pytest.raises(ValueError, match=r'frequency must be a finite number > 0 Hz'):
        Signal('square', frequency=-2.0)


def test_with_settings_is_all_or_nothing():
    signal = Signal('square', frequency=1.0, cycles=2)
    changed = signal.with_settings(frequency=2.0, waveform='sine')
    assert (changed.waveform, changed.end_time) == ('sine', 1.0)
    with pytest.raises(ValueError, match='duty_cycle'):
        signal.with_settings(frequency=4.0, duty_cycle=2.0)
    assert signal.settings['frequency'] == 1.0 and signal.end_time == 2.0


def test_scipy_signal_is_imported_by_the_first_chirp_only(repo):
    # scipy.signal takes 0.3-0.5 s to import: not at every node's and tool's start.
    code = ('import sys\nfrom hasel_ros.control import waveforms\n'
            'waveforms.Signal(waveform="square").value(0.0)\n'
            'before = "scipy.signal" in sys.modules\n'
            'waveforms.Signal(waveform="chirp").value(0.0)\n'
            'print(before, "scipy.signal" in sys.modules)')
    result = subprocess.run([sys.executable, '-c', code], cwd=repo, capture_output=True,
                            text=True, timeout=120)
    assert result.stdout.split() == ['False', 'True'], result.stderr
