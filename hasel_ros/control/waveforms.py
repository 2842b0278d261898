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
Voltage waveforms, V, as functions of time, s (numpy-vectorized), and the Signal a node plays.

Every waveform is zero before ``start_delay`` and, when ``cycles`` > 0,
after that many cycles; ``cycles`` = 0 repeats forever.  A cycle lasts
``1 / frequency``, except for the chirp, whose cycle is one sweep of
``chirp_duration``.  Square and ramped square waves reverse their polarity
every cycle when ``polarity_reversal`` is set (the paper's protocol against
charge build-up), starting positive.

SIGNAL_SETTINGS names every setting of a Signal with its default, unit and
allowed values; Signal validates a whole set of them at once.
"""

import csv
import math
from pathlib import Path

import numpy as np

from hasel_ros.settings import check_settings, Setting

WAVEFORMS = ('square', 'ramped_square', 'sine', 'triangle', 'chirp', 'sequence', 'constant')
"""Waveform names of the interface contract."""


SIGNAL_SETTINGS = {
    'waveform': Setting('square', '', 'signal shape', choices=WAVEFORMS),
    'amplitude': Setting(6000.0, 'V', 'peak voltage; of a constant: the voltage; of a '
                         'sequence: the largest allowed |voltage|', low=0.0),
    'frequency': Setting(1.0, 'Hz', 'cycles per second; of a chirp: the start frequency',
                         low=0.0, low_open=True),
    'duty_cycle': Setting(0.5, '-', 'fraction of a square-wave cycle with the voltage on',
                          low=0.0, high=1.0, low_open=True, high_open=True),
    'polarity_reversal': Setting(True, '', 'reverse the polarity every cycle (square waves)'),
    'cycles': Setting(0, '', 'number of cycles, 0 = forever', low=0),
    'start_delay': Setting(0.0, 's', 'time at 0 V before the first cycle', low=0.0),
    'ramp_up_time': Setting(0.01, 's', 'duration of the linear rise of a ramped square wave',
                            low=0.0),
    'ramp_down_time': Setting(0.01, 's', 'duration of the linear fall of a ramped square wave',
                              low=0.0),
    'offset': Setting(0.0, 'V', 'voltage added to a sine, triangle or chirp'),
    'chirp_f1': Setting(10.0, 'Hz', 'frequency at the end of a chirp sweep',
                        low=0.0, low_open=True),
    'chirp_duration': Setting(10.0, 's', 'duration of one chirp sweep', low=0.0, low_open=True),
    'chirp_method': Setting('linear', '', 'frequency sweep law of the chirp',
                            choices=('linear', 'logarithmic')),
    'sequence_points': Setting((), 's, V', 'sequence as time, voltage pairs, a flat list '
                               't0, v0, t1, v1, ... or pairs; times from the cycle start'),
    'sequence_file': Setting('', '', 'CSV file of the sequence, columns time (s), voltage (V)'),
    'sequence_interpolation': Setting('hold', '', 'between sequence points: hold the last '
                                      'value or interpolate linearly',
                                      choices=('hold', 'linear')),
}
"""Every setting of a Signal: default, unit, meaning and allowed range."""


def _check(**values):
    """Validate keyword arguments against SIGNAL_SETTINGS; return them in order."""
    return [SIGNAL_SETTINGS[name].check(name, value) for name, value in values.items()]


def _cycle_phase(times, rate, cycles, start_delay):
    """Return (cycle index, fraction of the cycle elapsed, running mask) at ``times``."""
    elapsed = (np.asarray(times, dtype=float) - start_delay) * rate
    cycle = np.floor(elapsed)
    running = elapsed >= 0.0
    if cycles > 0:
        running &= cycle < cycles
    return cycle, elapsed - cycle, running


def _alternating_sign(cycle, polarity_reversal):
    """Return -1 on odd cycles when ``polarity_reversal`` is set, else +1."""
    return np.where(polarity_reversal & (cycle % 2 == 1), -1.0, 1.0)


def square(times, amplitude, frequency, duty_cycle=0.5, polarity_reversal=True,
           cycles=0, start_delay=0.0):
    """
    Square wave: ``amplitude`` (V) for the first ``duty_cycle`` of each cycle, then 0 V.

    ``frequency`` in Hz, ``start_delay`` in s.  With ``polarity_reversal``
    the sign alternates from cycle to cycle, starting positive.
    """
    amplitude, frequency, duty_cycle, polarity_reversal, cycles, start_delay = _check(
        amplitude=amplitude, frequency=frequency, duty_cycle=duty_cycle,
        polarity_reversal=polarity_reversal, cycles=cycles, start_delay=start_delay)
    cycle, fraction, running = _cycle_phase(times, frequency, cycles, start_delay)
    on = running & (fraction < duty_cycle)
    return np.where(on, amplitude * _alternating_sign(cycle, polarity_reversal), 0.0)


def _check_ramps(frequency, duty_cycle, ramp_up_time, ramp_down_time):
    on_time = duty_cycle / frequency
    off_time = (1.0 - duty_cycle) / frequency
    if ramp_up_time > on_time:
        raise ValueError(f'ramp_up_time ({ramp_up_time:g} s) must not exceed the on time '
                         f'duty_cycle / frequency = {on_time:g} s')
    if ramp_down_time > off_time:
        raise ValueError(f'ramp_down_time ({ramp_down_time:g} s) must not exceed the off '
                         f'time (1 - duty_cycle) / frequency = {off_time:g} s')


def ramped_square(times, amplitude, frequency, duty_cycle=0.5, ramp_up_time=0.01,
                  ramp_down_time=0.01, polarity_reversal=True, cycles=0, start_delay=0.0):
    """
    Trapezoid wave: a square wave whose edges are linear ramps (limits dV/dt).

    Each cycle rises from 0 to ``amplitude`` (V) over ``ramp_up_time`` (s)
    from the cycle start, holds, and falls back to 0 V over
    ``ramp_down_time`` (s) from the instant the square wave of the same
    ``duty_cycle`` switches off; so the ramps must fit in the on and off times.
    """
    (amplitude, frequency, duty_cycle, ramp_up_time, ramp_down_time, polarity_reversal,
     cycles, start_delay) = _check(
        amplitude=amplitude, frequency=frequency, duty_cycle=duty_cycle,
        ramp_up_time=ramp_up_time, ramp_down_time=ramp_down_time,
        polarity_reversal=polarity_reversal, cycles=cycles, start_delay=start_delay)
    _check_ramps(frequency, duty_cycle, ramp_up_time, ramp_down_time)
    cycle, fraction, running = _cycle_phase(times, frequency, cycles, start_delay)
    into_cycle = fraction / frequency
    on_time = duty_cycle / frequency
    rise = (np.clip(into_cycle / ramp_up_time, 0.0, 1.0) if ramp_up_time > 0.0
            else np.ones_like(into_cycle))
    since_off = into_cycle - on_time
    fall = (np.clip(1.0 - since_off / ramp_down_time, 0.0, 1.0) if ramp_down_time > 0.0
            else np.zeros_like(into_cycle))
    shape = np.where(into_cycle < on_time, rise, fall)
    return np.where(running & (shape > 0.0),
                    amplitude * shape * _alternating_sign(cycle, polarity_reversal), 0.0)


def sine(times, amplitude, frequency, offset=0.0, cycles=0, start_delay=0.0):
    """Sine wave ``offset + amplitude sin(2 pi frequency (t - start_delay))``, V."""
    amplitude, frequency, offset, cycles, start_delay = _check(
        amplitude=amplitude, frequency=frequency, offset=offset, cycles=cycles,
        start_delay=start_delay)
    _, fraction, running = _cycle_phase(times, frequency, cycles, start_delay)
    return np.where(running, offset + amplitude * np.sin(2.0 * math.pi * fraction), 0.0)


def triangle(times, amplitude, frequency, offset=0.0, cycles=0, start_delay=0.0):
    """
    Triangle wave in phase with sine(): from ``offset`` up to ``offset + amplitude``, V.

    It reaches the peak a quarter cycle in, ``offset - amplitude`` at three
    quarters and is linear in between.
    """
    amplitude, frequency, offset, cycles, start_delay = _check(
        amplitude=amplitude, frequency=frequency, offset=offset, cycles=cycles,
        start_delay=start_delay)
    _, fraction, running = _cycle_phase(times, frequency, cycles, start_delay)
    shape = 1.0 - 4.0 * np.abs((fraction + 0.25) % 1.0 - 0.5)
    return np.where(running, offset + amplitude * shape, 0.0)


def chirp(times, amplitude, frequency, chirp_f1, chirp_duration, chirp_method='linear',
          offset=0.0, cycles=0, start_delay=0.0):
    """
    Frequency sweep ``offset + amplitude sin(phase)``, V, from ``frequency`` to ``chirp_f1`` (Hz).

    One cycle is one sweep of ``chirp_duration`` (s), starting at phase 0;
    the instantaneous frequency grows linearly in time (``'linear'``) or
    geometrically (``'logarithmic'``).  The sweep is scipy.signal.chirp's,
    whose cosine a phase of -90 degrees turns into the sine; scipy.signal is
    imported here, on the first call, since it takes 0.3-0.5 s to import.
    """
    from scipy.signal import chirp as scipy_chirp

    (amplitude, f0, f1, duration, method, offset, cycles, start_delay) = _check(
        amplitude=amplitude, frequency=frequency, chirp_f1=chirp_f1,
        chirp_duration=chirp_duration, chirp_method=chirp_method, offset=offset,
        cycles=cycles, start_delay=start_delay)
    _, fraction, running = _cycle_phase(times, 1.0 / duration, cycles, start_delay)
    shape = scipy_chirp(fraction * duration, f0, duration, f1, method=method, phi=-90.0)
    return np.where(running, offset + amplitude * shape, 0.0)


def check_sequence(points, frequency):
    """
    Return ``points`` as an (n, 2) array of (time s, voltage V) rows, validated.

    ``points`` is a list of pairs or a flat list t0, v0, t1, v1, ...; times
    count from the cycle start, strictly increase and lie in [0, 1 / frequency].
    """
    values = np.asarray(SIGNAL_SETTINGS['sequence_points'].check('sequence_points', points))
    if values.size == 0 or values.size % 2:
        raise ValueError(f'sequence_points must hold one or more (time, voltage) pairs, '
                         f'got {values.size} number(s)')
    table = values.reshape(-1, 2)
    period = 1.0 / frequency
    if table[0, 0] < 0.0 or table[-1, 0] > period:
        raise ValueError(f'sequence times must lie in [0, 1 / frequency] = [0, {period:g}] s, '
                         f'got {table[0, 0]:g} .. {table[-1, 0]:g} s')
    if np.any(np.diff(table[:, 0]) <= 0.0):
        raise ValueError('sequence times must strictly increase')
    return table


def read_sequence_file(path):
    """
    Read a CSV sequence file and return its (time s, voltage V) rows as an (n, 2) array.

    Either a header row names the columns (``time`` and ``voltage`` are
    used, others ignored, so a ``simulate`` output file replays), or every
    row is two numbers: time, voltage.  Blank lines and lines starting with
    ``#`` are skipped.  Raises ValueError if the file is unreadable or malformed.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ValueError(f'sequence_file {str(path)!r} cannot be read: '
                         f'{error.strerror or error}') from None
    except UnicodeDecodeError:
        raise ValueError(f'sequence_file {str(path)!r} is not a text (CSV) file') from None
    rows = [(number, row) for number, row in enumerate(csv.reader(text.splitlines()), start=1)
            if row and any(cell.strip() for cell in row) and not row[0].lstrip().startswith('#')]
    if not rows:
        raise ValueError(f'sequence_file {str(path)!r} holds no (time, voltage) rows')
    columns = (0, 1)
    width = 2
    header = [cell.strip().lower() for cell in rows[0][1]]
    if not _is_number(header[0]):
        if 'time' not in header or 'voltage' not in header:
            raise ValueError(f'sequence_file {str(path)!r}: the header {rows[0][1]} must '
                             f'name the columns time and voltage')
        columns = (header.index('time'), header.index('voltage'))
        width = len(header)
        rows = rows[1:]
        if not rows:
            raise ValueError(f'sequence_file {str(path)!r} holds a header but no rows')
    table = []
    for number, row in rows:
        cells = [cell.strip() for cell in row]
        if len(cells) != width or not all(_is_number(cells[c]) for c in columns):
            raise ValueError(f'sequence_file {str(path)!r} line {number}: expected '
                             f'{width} comma-separated values with numeric time and voltage, '
                             f'got {",".join(row)!r}')
        table.append([float(cells[c]) for c in columns])
    table = np.array(table)
    if not np.all(np.isfinite(table)):
        raise ValueError(f'sequence_file {str(path)!r} holds a non-finite time or voltage')
    return table


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def sequence(times, points, frequency, sequence_interpolation='hold', cycles=0,
             start_delay=0.0):
    """
    Play (time s, voltage V) ``points`` once per cycle of ``1 / frequency`` s.

    Between points the voltage is held (``'hold'``, zero-order) or
    interpolated linearly (``'linear'``); it is 0 V before the first point
    of a cycle and holds the last point's voltage to the end of the cycle.
    """
    frequency, interpolation, cycles, start_delay = _check(
        frequency=frequency, sequence_interpolation=sequence_interpolation, cycles=cycles,
        start_delay=start_delay)
    return _play_sequence(times, check_sequence(points, frequency), frequency, interpolation,
                          cycles, start_delay)


def _play_sequence(times, table, frequency, sequence_interpolation, cycles, start_delay):
    """sequence() on an already validated (n, 2) table."""
    _, fraction, running = _cycle_phase(times, frequency, cycles, start_delay)
    into_cycle = fraction / frequency
    if sequence_interpolation == 'hold':
        index = np.searchsorted(table[:, 0], into_cycle, side='right') - 1
        shape = table[np.maximum(index, 0), 1]
    else:
        shape = np.interp(into_cycle, table[:, 0], table[:, 1])
    return np.where(running & (into_cycle >= table[0, 0]), shape, 0.0)


def constant(times, amplitude, frequency, cycles=0, start_delay=0.0):
    """Constant ``amplitude`` (V) from ``start_delay`` (s) on, for ``cycles`` of 1/frequency s."""
    amplitude, frequency, cycles, start_delay = _check(
        amplitude=amplitude, frequency=frequency, cycles=cycles, start_delay=start_delay)
    _, _, running = _cycle_phase(times, frequency, cycles, start_delay)
    return np.where(running, amplitude, 0.0)


class Signal:
    """
    A validated waveform with its settings, as the command node plays it.

    ``Signal(waveform, **settings)`` takes the names of SIGNAL_SETTINGS;
    omitted ones take their defaults and settings that the waveform does not
    use are still validated.  Any bad value, a ramp that does not fit, or a
    sequence that is missing, unreadable, outside the cycle or beyond
    ``amplitude`` raises ValueError naming the setting; no Signal is made.
    Exactly one of ``sequence_points`` and ``sequence_file`` describes a
    sequence.  A Signal never changes; with_settings() makes a new one.
    """

    def __init__(self, waveform='square', **settings):
        """Validate ``settings`` (SIGNAL_SETTINGS names) for ``waveform``; ValueError if bad."""
        values = check_settings(SIGNAL_SETTINGS, dict(settings, waveform=waveform))
        if values['waveform'] == 'ramped_square':
            _check_ramps(values['frequency'], values['duty_cycle'], values['ramp_up_time'],
                         values['ramp_down_time'])
        if values['waveform'] == 'sequence':
            leading = self._load_sequence(values)
        else:
            leading = values['amplitude']
        function, shape_settings = _PLAYERS[values['waveform']]
        arguments = {name: values[name] for name in shape_settings + ('cycles', 'start_delay')}
        self._play = lambda t: function(t, leading, values['frequency'], **arguments)
        self._settings = values
        self._rate = (1.0 / values['chirp_duration'] if values['waveform'] == 'chirp'
                      else values['frequency'])
        self._end_time = (None if values['cycles'] == 0
                          else values['start_delay'] + values['cycles'] / self._rate)

    @staticmethod
    def _load_sequence(values):
        given_points = len(values['sequence_points']) > 0
        given_file = values['sequence_file'] != ''
        if given_points == given_file:
            raise ValueError('a sequence needs exactly one of sequence_points and '
                             'sequence_file, got ' + ('both' if given_points else 'neither'))
        points = (values['sequence_points'] if given_points
                  else read_sequence_file(values['sequence_file']))
        table = check_sequence(points, values['frequency'])
        peak = float(np.max(np.abs(table[:, 1])))
        if peak > values['amplitude']:
            raise ValueError(f'the sequence reaches {peak:g} V, beyond amplitude = '
                             f'{values["amplitude"]:g} V (the largest allowed |voltage|)')
        return table

    @property
    def waveform(self):
        """The waveform name."""
        return self._settings['waveform']

    @property
    def settings(self):
        """Every validated setting, defaults included, as a new dict."""
        return dict(self._settings)

    @property
    def period(self):
        """Duration of one cycle, s (a chirp: one sweep)."""
        return 1.0 / self._rate

    @property
    def end_time(self):
        """Time, s, from which the signal is 0 V for good; None if it runs forever."""
        return self._end_time

    def with_settings(self, **changes):
        """Return a new Signal with some settings changed; ValueError (self unchanged) if bad."""
        return Signal(**dict(self._settings, **changes))

    def value(self, t):
        """Voltage, V, at time ``t`` (s, float or array; the origin of start_delay)."""
        voltage = self._play(t)
        return float(voltage) if np.ndim(voltage) == 0 else voltage

    def cycle(self, t):
        """Index (from 0) of the cycle running at time ``t`` (s); None before or after."""
        cycle, _, running = _cycle_phase(float(t), self._rate, self._settings['cycles'],
                                         self._settings['start_delay'])
        return int(cycle) if running else None


_PLAYERS = {
    'square': (square, ('duty_cycle', 'polarity_reversal')),
    'ramped_square': (ramped_square, ('duty_cycle', 'ramp_up_time', 'ramp_down_time',
                                      'polarity_reversal')),
    'sine': (sine, ('offset',)),
    'triangle': (triangle, ('offset',)),
    'chirp': (chirp, ('chirp_f1', 'chirp_duration', 'chirp_method', 'offset')),
    'sequence': (_play_sequence, ('sequence_interpolation',)),
    'constant': (constant, ()),
}
"""Per waveform: its function and the settings it takes beyond amplitude and frequency."""
