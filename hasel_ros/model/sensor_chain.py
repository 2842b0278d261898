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
The measurement chain: what a stroke sensor reports of the actuator's stroke.

Four terms, each off at 0 (hasel_ros.model.actuator.MEASUREMENT_CHAIN,
doc/model.md): the reported stroke at time t is

    y(t) = offset + lag_tau[ (1/W) integral_{t-D-W}^{t-D} x(s) ds ]

with x the actuator's stroke (m), D = sensor_delay (s), W = sensor_window
(s; W = 0: x(t - D) itself), lag_tau a first-order lag of time constant
sensor_time_constant (s) and offset = stroke_offset (m).  x is taken
piecewise linear between its samples and at its first value before the
first one (the actuator at rest); the lag starts settled.  reported() does
a whole sampled history at once; SensorChain the same, one sample at a time
(the simulated plant's sensor), with the same results.
"""

from bisect import bisect_right
from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class ChainTerms:
    """The chain's terms, SI units, each 0 = off."""

    window: float = 0.0
    """s: the moving average's length."""

    time_constant: float = 0.0
    """s: the first-order lag's time constant."""

    delay: float = 0.0
    """s: the pure delay."""

    offset: float = 0.0
    """m: added to the reported stroke."""

    @classmethod
    def of(cls, actuator):
        """Return the terms of ``actuator`` (hasel_ros.model.actuator.Actuator)."""
        return cls(actuator.sensor_window, actuator.sensor_time_constant, actuator.sensor_delay,
                   actuator.stroke_offset)

    @property
    def off(self):
        """Whether the sensor reports the actuator's stroke unchanged."""
        return not (self.window or self.time_constant or self.delay or self.offset)

    @property
    def lookback(self):
        """s: how far back in the stroke's history the reported stroke looks."""
        return self.delay + self.window


def _integral_at(query, times, values, integrals, index):
    """
    Return the integral of the piecewise-linear stroke from times[0] to ``query`` (s), m s.

    ``index``: the sample at or before ``query`` (-1: before the first, where
    the stroke is its first value); numpy arrays or floats alike.
    """
    last = len(times) - 1
    j = np.clip(index, 0, last)
    following = np.minimum(j + 1, last)
    span = times[following] - times[j]
    elapsed = query - times[j]
    slope = np.where(span > 0.0, (values[following] - values[j]) / np.where(span > 0.0, span,
                                                                            1.0), 0.0)
    before = index < 0
    linear = np.where(before, 0.0, slope)
    return integrals[j] + values[j] * elapsed + 0.5 * linear * elapsed * elapsed


def _value_at(query, times, values, index):
    """Return the piecewise-linear stroke at ``query`` (s), m; ``index`` as _integral_at's."""
    last = len(times) - 1
    j = np.clip(index, 0, last)
    following = np.minimum(j + 1, last)
    span = times[following] - times[j]
    share = np.where(span > 0.0, (query - times[j]) / np.where(span > 0.0, span, 1.0), 0.0)
    share = np.where(index < 0, 0.0, np.clip(share, 0.0, 1.0))
    return values[j] + share * (values[following] - values[j])


def _averaged(terms, now, times, values, integrals, late, early):
    """
    Return the delayed moving average at ``now`` (s).

    ``late``, ``early``: the samples at or before now - delay and now - delay - window.
    """
    if terms.window == 0.0:
        return _value_at(now - terms.delay, times, values, late)
    return (_integral_at(now - terms.delay, times, values, integrals, late)
            - _integral_at(now - terms.lookback, times, values, integrals, early)) / terms.window


def _lag_step(previous_output, previous_input, new_input, dt, time_constant):
    """Return one step of the lag, exact for an input linear over the step ``dt`` (s)."""
    decay = math.exp(-dt / time_constant)
    slope = (new_input - previous_input) / dt
    return new_input + decay * (previous_output - previous_input) - \
        time_constant * slope * (1.0 - decay)


def reported(terms, times, strokes):
    """
    Return the stroke the sensor reports at ``times`` (s) of the actuator's ``strokes`` (m).

    ``strokes`` is 1-D or one history per row; times strictly increasing.
    """
    strokes = np.asarray(strokes, dtype=float)
    if terms.off:
        return strokes.copy()
    times = np.asarray(times, dtype=float)
    result = strokes.copy()
    if terms.lookback > 0.0:
        steps = np.diff(times)
        late = np.searchsorted(times, times - terms.delay, side='right') - 1
        early = np.searchsorted(times, times - terms.lookback, side='right') - 1
        for row, values in zip(result.reshape(-1, times.size), strokes.reshape(-1, times.size)):
            integrals = np.concatenate(([0.0], np.cumsum(0.5 * (values[1:] + values[:-1])
                                                         * steps)))
            row[:] = _averaged(terms, times, times, values, integrals, late, early)
    if terms.time_constant > 0.0:
        result = _lagged(times, result, terms.time_constant)
    return result + terms.offset


def _lagged(times, inputs, time_constant):
    """Return the lag of ``inputs`` (last axis along ``times``), settled at the first sample."""
    steps = np.diff(times)
    if steps.size and np.ptp(steps) <= 1e-9 * steps[0]:
        from scipy.signal import lfilter
        decay = math.exp(-steps[0] / time_constant)
        share = time_constant * (1.0 - decay) / steps[0]
        numerator, denominator = [1.0 - share, share - decay], [1.0, -decay]
        start = share * inputs[..., :1]     # the filter's state when settled (y = u)
        return lfilter(numerator, denominator, inputs, axis=-1, zi=start)[0]
    lagged = np.empty_like(inputs)
    lagged[..., 0] = inputs[..., 0]
    for k in range(1, times.size):
        lagged[..., k] = _lag_step(lagged[..., k - 1], inputs[..., k - 1], inputs[..., k],
                                   steps[k - 1], time_constant)
    return lagged


class SensorChain:
    """The chain, one sample at a time: ``report(time, stroke)`` gives the reported stroke."""

    def __init__(self, terms):
        """Start with no history; ``terms`` a ChainTerms."""
        self.terms = terms
        self.reset()

    def reset(self):
        """Forget the history (the next sample is the first one)."""
        self._times, self._values, self._integrals = [], [], []
        self._input = self._output = None

    def report(self, time, stroke):
        """
        Take the actuator's ``stroke`` (m) at ``time`` (s): return the reported one.

        ``time`` must follow the last; at the last's time again, the last's report.
        """
        terms = self.terms
        if terms.off:
            return stroke
        if self._times:
            if time == self._times[-1]:
                return self._report
            if not time > self._times[-1]:
                raise ValueError(f'sensor chain: time {time!r} s is not after '
                                 f'{self._times[-1]!r} s')
            self._integrals.append(self._integrals[-1] + 0.5 * (stroke + self._values[-1])
                                   * (time - self._times[-1]))
        else:
            self._integrals.append(0.0)
        self._times.append(time)
        self._values.append(stroke)
        value = stroke
        if terms.lookback > 0.0:
            value = float(_averaged(
                terms, time, self._times, self._values, self._integrals,
                bisect_right(self._times, time - terms.delay) - 1,
                bisect_right(self._times, time - terms.lookback) - 1))
            self._forget(time - terms.lookback)
        if terms.time_constant > 0.0:
            if self._output is None:
                self._output = value
            else:
                self._output = _lag_step(self._output, self._input, value,
                                         time - self._previous, terms.time_constant)
            self._input, self._previous = value, time
            value = self._output
        self._report = value + terms.offset
        return self._report

    def _forget(self, oldest):
        """Drop the samples before the one at or before ``oldest`` (s), now and then."""
        drop = bisect_right(self._times, oldest) - 1
        if drop > 64 and drop > len(self._times) // 2:
            del self._times[:drop], self._values[:drop], self._integrals[:drop]
