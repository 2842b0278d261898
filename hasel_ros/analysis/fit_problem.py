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
The least-squares problem of a fit: recordings checked, residuals simulated in batches.

check_recording refuses a recording the fit cannot take; Problem is the
residual of one choice of fitted names and units over one or several
recordings (the model of hasel_ros.model.ensemble.simulate_batch, a stack
as its measurement chain reports it), with its bounds and evaluation count;
noise_level, plateau and cycle_means measure a recording.
"""

import math

import numpy as np

from hasel_ros.analysis import cycle_analysis
from hasel_ros.analysis.fit_names import (
    EXTENSION_BOUNDS,
    IdentificationError,
    LINEAR,
    STACK_SCALED,
)
from hasel_ros.model.actuator import ACTUATOR_SETTINGS, PouchStack
from hasel_ros.model.ensemble import simulate_batch
from hasel_ros.model.simulator import check_history, SimulationError

MAX_NAN_RUN = 5
"""Longest run of consecutive non-finite strokes left out of the fit, samples; longer: refused."""

MAX_SAMPLES = 2_000_000
"""Most samples one fit takes (about 30 MB for each simulated parameter set at a time)."""

STEP = 1e-3
"""Finite-difference step of the Jacobian, in log parameter (0.1 %)."""


def check_recording(actuator, times, voltages, strokes):
    """
    Return (times, voltages, strokes, usable) as float arrays, or IdentificationError.

    Times must strictly increase and times and voltages be finite (the model
    needs the whole voltage history); runs of up to MAX_NAN_RUN non-finite
    strokes are left out (``usable`` is False there).  The voltage must turn
    on (|V| from below the analysis's off level to its on level) and the stroke
    must change.
    """
    times = np.asarray(times, dtype=float)
    voltages = np.asarray(voltages, dtype=float)
    strokes = np.asarray(strokes, dtype=float)
    if not times.shape == voltages.shape == strokes.shape or times.ndim != 1:
        raise IdentificationError('time, voltage and stroke must be 1-D and of one length')
    if times.size < 10:
        raise IdentificationError(f'{times.size} samples are too few to fit (at least 10)')
    if times.size > MAX_SAMPLES:
        raise IdentificationError(f'{times.size} samples are more than the {MAX_SAMPLES} '
                                  'one fit takes; fit a part of the recording')
    for name, values in (('time', times), ('voltage', voltages)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise IdentificationError(f'{bad.size} samples have a non-finite {name} (the '
                                      f'first is sample {bad[0]}): the model needs the '
                                      'voltage at every sample')
    try:
        check_history(times, voltages)
    except ValueError:
        step = int(np.flatnonzero(np.diff(times) <= 0.0)[0])
        raise IdentificationError(f'times must strictly increase; sample {step + 1} '
                                  f'({times[step + 1]:.6g} s) is not after the one before')
    usable = np.isfinite(strokes)
    longest, start = _longest_run(~usable)
    if longest > MAX_NAN_RUN:
        raise IdentificationError(
            f'the stroke is NaN for {longest} samples in a row from {times[start]:.6g} s '
            f'(at most {MAX_NAN_RUN} are left out): the fit would not see that stretch')
    if not usable.any() or np.ptp(strokes[usable]) == 0.0:
        level = strokes[usable][0] if usable.any() else math.nan
        raise IdentificationError(f'the stroke is constant ({level:.6g} m): nothing to fit')
    on, off = cycle_analysis.CycleAnalyzer(actuator).voltage_levels
    magnitude = np.abs(voltages)
    first_off = np.flatnonzero(magnitude < off)
    if not first_off.size or not np.any(magnitude[first_off[0]:] >= on):
        raise IdentificationError(
            f'no voltage edge: |V| never rises from below {off:g} V to {on:g} V or more; '
            'the fit needs the response to a voltage step')
    return times, voltages, strokes, usable


def _longest_run(flags):
    """Return (length, start index) of the longest run of True in ``flags`` ((0, 0): none)."""
    padded = np.concatenate(([0], flags.astype(np.int8), [0]))
    edges = np.flatnonzero(np.diff(padded))
    if not edges.size:
        return 0, 0
    lengths = edges[1::2] - edges[0::2]
    best = int(np.argmax(lengths))
    return int(lengths[best]), int(edges[2 * best])


class Recording:
    """One recording of a fit: its voltage history, its usable strokes and their weight."""

    def __init__(self, times, voltages, strokes, usable, weight=1.0):
        self.times, self.voltages, self.usable = times, voltages, usable
        self.strokes = strokes
        self.measured = strokes[usable]
        self.scale = float(np.ptp(self.measured))
        self.weight = weight

    def thinned(self, samples):
        """Return it on every k-th sample (about ``samples``) and every voltage change."""
        step = max(1, self.times.size // samples)
        keep = np.zeros(self.times.size, dtype=bool)
        keep[::step] = True
        keep[1:] |= self.voltages[1:] != self.voltages[:-1]
        return Recording(self.times[keep], self.voltages[keep], self.strokes[keep],
                          self.usable[keep], self.weight)


class Problem:
    """
    The residual of one choice of fitted names and units, with evaluation counting.

    Over one recording or several (``recordings``: Recording), their residuals
    one vector, each in shares of its own stroke range and weighted so that
    each recording's mean square counts alike.
    """

    def __init__(self, base, names, units, recordings):
        self.base, self.names, self.units = base, names, units
        self.recordings = recordings
        self.evaluations = 0
        self.converged = True
        first = recordings[0]
        self.times, self.voltages, self.usable = first.times, first.voltages, first.usable
        self.measured, self.scale = first.measured, first.scale
        bounds = []
        for name in names:
            if name in LINEAR:
                bounds.append((-1.0, 1.0))      # shares of the stroke range
                continue
            low, high = EXTENSION_BOUNDS.get(name, (ACTUATOR_SETTINGS[name].low,
                                                    ACTUATOR_SETTINGS[name].high))
            power = STACK_SCALED.get(name, 0)
            setting = ACTUATOR_SETTINGS[name]
            if power:       # the model pouch's value must stay within the setting's range
                high = min(high, setting.high / units ** power if power > 0 else high)
                low = max(low, setting.low / units ** power if power < 0 else low)
            bounds.append((math.log(low) + 2.0 * STEP, math.log(high) - 2.0 * STEP))
        self.lower = np.array([b[0] for b in bounds], dtype=float)
        self.upper = np.array([b[1] for b in bounds], dtype=float)
        self._last = (None, None)

    @classmethod
    def of(cls, base, names, units, times, voltages, strokes, usable):
        """Return the problem of one recording."""
        return cls(base, names, units, [Recording(times, voltages, strokes, usable)])

    def thinned(self, samples):
        """Return the problem on every k-th sample (about ``samples`` each) and every edge."""
        return Problem(self.base, self.names, self.units,
                        [recording.thinned(samples) for recording in self.recordings])

    def value(self, name, coordinate):
        """Return the SI value of fitted ``name`` at its fit coordinate."""
        if name in LINEAR:
            return float(coordinate) * self.scale
        return float(math.exp(coordinate))

    def coordinate(self, name, value):
        """Return the fit coordinate of ``name`` at its SI ``value``."""
        return value / self.scale if name in LINEAR else math.log(value)

    def actuator(self, x):
        """Return the actuator with the fitted names at coordinates ``x``."""
        return self.base.with_values(**{n: self.value(n, v) for n, v in zip(self.names, x)})

    def strokes(self, points):
        """Simulate each recording at every row of ``points`` in one batch: a list, m."""
        return self.stack_strokes([self.actuator(x) for x in points])

    def stack_strokes(self, pouches):
        """
        Simulate the stack of each of ``pouches`` (Actuator) on each recording, m.

        A list (one array per recording, a row per pouch): the stroke as the
        pouch's measurement chain reports it.
        """
        actuators = [PouchStack(pouch, self.units).model_pouch for pouch in pouches]
        self.evaluations += len(actuators)
        result = []
        for recording in self.recordings:
            try:
                trajectory = simulate_batch(actuators, recording.times,
                                            np.broadcast_to(recording.voltages,
                                                            (len(actuators),
                                                             recording.times.size)))
            except SimulationError as error:
                raise IdentificationError(f'the model failed during the fit: {error}')
            result.append(np.array([PouchStack(pouch, self.units).reported_stroke(
                recording.times, row) for pouch, row in zip(pouches, trajectory.stroke)]))
        return result

    def residuals_of(self, strokes):
        """Residuals (shares of the ranges, weighted) of simulated strokes, one row per set."""
        return np.concatenate([(rows[..., recording.usable] - recording.measured)
                               * (recording.weight / recording.scale)
                               for rows, recording in zip(strokes, self.recordings)], axis=-1)

    def residuals(self, x):
        """Return the residual vector at coordinates ``x``."""
        if self._last[0] is None or not np.array_equal(self._last[0], x):
            self._last = (np.array(x), self.residuals_of(self.strokes([x]))[0])
        return self._last[1]

    def jacobian(self, x):
        """Return d residuals / d x by central differences, the 2 k sets in one batch."""
        steps = STEP * np.eye(len(x))
        rows = self.residuals_of(self.strokes(np.concatenate((x + steps, x - steps))))
        return ((rows[:len(x)] - rows[len(x):]) / (2.0 * STEP)).T

    def clip(self, x):
        """Return ``x`` within the bounds."""
        return np.clip(x, self.lower, self.upper)


def _on_segments(voltages, on):
    """Return (start, stop) index pairs of the stretches with |V| >= on."""
    padded = np.concatenate(([0], (np.abs(voltages) >= on).astype(np.int8), [0]))
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[0::2], edges[1::2]))


def plateau(actuator, voltages, strokes, usable, units):
    """Return (one pouch's plateau strain, |V| there): means over the on-phases' second halves."""
    on, _ = cycle_analysis.CycleAnalyzer(actuator).voltage_levels
    levels, applied = [], []
    for start, stop in _on_segments(voltages, on):
        tail = slice((start + stop) // 2, stop)
        finite = usable[tail]
        if finite.any():
            levels.append(np.mean(strokes[tail][finite]))
            applied.append(np.median(np.abs(voltages[tail])))
    if not levels:
        return None, None
    return float(np.median(levels)) / (units * actuator.rest_length), float(np.median(applied))


def noise_level(strokes, usable):
    """Estimate the sensor noise of ``strokes`` (m) from robust second differences, m."""
    values = strokes[usable]
    if values.size < 5:
        return 0.0
    second = np.diff(values, 2)
    spread = np.median(np.abs(second - np.median(second)))
    return float(1.4826 * spread / math.sqrt(6.0))


def cycle_means(analyzer):
    """Mean t_rise, t_fall (s) and e_eq over the analysed cycles (None where none)."""
    result = {}
    for key in ('t_rise', 't_fall', 'e_eq'):
        values = [getattr(c, key) for c in analyzer.cycles if getattr(c, key) is not None]
        result[key] = float(np.mean(values)) if values else None
    return result
