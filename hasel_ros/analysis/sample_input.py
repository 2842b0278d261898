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
The input stage of the cycle analysis: raw samples in, checked and smoothed Samples out.

A SampleInput takes (time s, applied voltage V, stroke m), drops what cannot
be used (NaN, a repeated or earlier stamp) and counts it, marks gaps and
counts the samples missing from shorter holes (lost), decides
whether the voltage is on (with hysteresis), converts stroke to strain and,
optionally, smooths the strain.  A sample whose stroke alone is NaN is
dropped too, but where its voltage turns on or off it passes as an edge
(strain NaN), so the phase begins at its true instant.  A clock that goes
back for good (a restarted simulation) ends the stream with CLOCK_RESTART
before the samples that follow.
"""

from collections import Counter, deque
import math
from typing import NamedTuple

import numpy as np

from hasel_ros.analysis.cycle import (
    FLAG_DUPLICATE,
    FLAG_LOST,
    FLAG_NAN,
    FLAG_OUT_OF_ORDER,
    FLAG_TIME_JUMP,
)

_FILTER_ORDER = 5
_TIME_JUMP_SAMPLES = 32      # this many samples in a row stamped earlier: the clock restarted

LOST_INTERVALS = 1.5
"""An interval of at least this many typical ones (and no gap) lost samples."""


class StrainSample(NamedTuple):
    """One accepted sample, as the analysis stage sees it."""

    time: float
    """Stamp, s."""

    voltage: float
    """Applied voltage, V, signed (polarity)."""

    strain: float
    """Stroke / l0 (smoothed if a filter is on), dimensionless; NaN at an edge without one."""

    on: bool
    """Whether the voltage is on (hysteresis between the on- and off-level)."""

    gap: bool
    """Whether the interval before this sample was a gap."""

    flags: frozenset
    """FLAG_* of the samples dropped since the accepted sample before."""


_NO_FLAGS = frozenset()

CLOCK_RESTART = None
"""In push()'s output: the clock went back; close the cycle before the Samples after it."""


class SampleInput:
    """
    Checks, gap detection, on/off decision and smoothing of a stream of samples.

    ``rest_length`` (m) converts stroke to strain; the voltage is on from
    |V| >= ``on_level`` until |V| < ``off_level`` (V); an interval longer
    than ``max_gap`` (s; None: 10 x the typical one) is a gap, a shorter one
    of at least LOST_INTERVALS typical ones lost the samples it misses (less
    those dropped); ``filter_window`` (odd number of samples, 0: none) is the
    centred quintic Savitzky-Golay filter's length, which delays the output
    by half of it.
    """

    def __init__(self, rest_length, on_level, off_level, max_gap=None, filter_window=0):
        """Set up the stage; see the class docstring for the units."""
        self._rest_length = rest_length
        self._on_level = on_level
        self._off_level = off_level
        self._max_gap = max_gap
        self._smoother = _Smoother(filter_window) if filter_window else None
        self._counts = Counter(accepted=0, nan=0, duplicate=0, out_of_order=0, lost=0, gaps=0,
                               time_jumps=0)
        self._intervals = deque(maxlen=64)
        self._restart()
        self._dropped = set()
        self._dropped_since = 0     # samples dropped since the last one with a strain

    @property
    def counts(self):
        """Samples accepted, dropped by reason and lost, and gaps and time jumps seen."""
        return dict(self._counts)

    def push(self, time, voltage, stroke):
        """Take one sample (s, V, m); return the Samples (and CLOCK_RESTART) now ready."""
        time, voltage, stroke = float(time), float(voltage), float(stroke)
        if not (math.isfinite(time) and math.isfinite(voltage)):
            return self._drop('nan', FLAG_NAN)
        if not math.isfinite(stroke):
            return self._edge_without_strain(time, voltage)
        gap = False
        if self._last_time is not None:
            interval = time - self._last_time
            if interval == 0.0:
                return self._drop('duplicate', FLAG_DUPLICATE)
            if interval < 0.0:
                self._backward += 1
                if self._backward < _TIME_JUMP_SAMPLES:
                    return self._drop('out_of_order', FLAG_OUT_OF_ORDER)
                return self._clock_restart(time, voltage, stroke)
            gap = self._is_gap(time - self._strain_time)
        self._backward = 0
        self._last_time = self._strain_time = time
        self._dropped_since = 0
        self._counts['accepted'] += 1
        on = self._is_on(voltage)
        edge = self._on is not None and on != self._on
        self._on = on
        sample = StrainSample(time, voltage, stroke / self._rest_length, on, gap,
                              self._take_flags())
        if self._smoother is None:
            return [sample]
        ready = self._smoother.flush() if edge or gap else []
        return ready + self._smoother.push(sample)

    def _edge_without_strain(self, time, voltage):
        """Drop a sample with no stroke; return it as an edge if its voltage turns on or off."""
        self._drop('nan', FLAG_NAN)
        if self._on is None or time <= self._last_time:
            return []
        on = self._is_on(voltage)
        if on == self._on:
            return []
        self._on, self._last_time = on, time
        edge = StrainSample(time, voltage, math.nan, on, False, self._take_flags())
        return self.flush() + [edge]

    def _take_flags(self):
        """Return the flags of the samples dropped since the last one passed on; forget them."""
        if not self._dropped:
            return _NO_FLAGS
        flags = frozenset(self._dropped)
        self._dropped.clear()
        return flags

    def _is_on(self, voltage):
        """Whether ``voltage`` (V) is on: the on-level turns it on, the off-level off."""
        return abs(voltage) >= (self._off_level if self._on else self._on_level)

    def flush(self):
        """End of the samples: return those the filter still holds."""
        return [] if self._smoother is None else self._smoother.flush()

    def _restart(self):
        """Forget the stream's timing and voltage state (not the counts)."""
        self._last_time = None      # of the last sample passed on, s
        self._strain_time = None    # of the last one with a strain, s: gaps are between these
        self._on = None
        self._backward = 0
        self._intervals.clear()
        self._typical_interval = None

    def _clock_restart(self, time, voltage, stroke):
        """End the stream at a clock that went back, and start afresh with this sample."""
        ready = self.flush()
        self._counts['time_jumps'] += 1
        self._restart()
        self._dropped = {FLAG_TIME_JUMP}
        return ready + [CLOCK_RESTART] + self.push(time, voltage, stroke)

    def _drop(self, reason, flag):
        self._counts[reason] += 1
        self._dropped.add(flag)
        self._dropped_since += 1
        return []

    def _is_gap(self, interval):
        """Return whether ``interval`` (s) is a gap; count the samples a shorter one lost."""
        self._intervals.append(interval)
        if len(self._intervals) >= 8 and (self._typical_interval is None
                                          or self._counts['accepted'] % 64 == 0):
            self._typical_interval = float(np.median(self._intervals))
        typical = self._typical_interval
        if self._max_gap is not None:
            gap = interval > self._max_gap
        else:
            gap = typical is not None and interval > 10.0 * typical
        if gap:
            self._counts['gaps'] += 1
        elif typical is not None and interval >= LOST_INTERVALS * typical:
            lost = round(interval / typical) - 1 - self._dropped_since
            if lost > 0:
                self._counts['lost'] += lost
                self._dropped.add(FLAG_LOST)
        return gap


class _Smoother:
    """Centred quintic Savitzky-Golay smoothing of the strain of a stream of Samples."""

    def __init__(self, window):
        self._window = window
        self._half = window // 2
        basis = np.vander(np.arange(window) - self._half, _FILTER_ORDER + 1,
                          increasing=True)
        self._rows = basis @ np.linalg.pinv(basis)   # fitted values at every position
        self._centre = self._rows[self._half].copy()
        self._values = np.empty(8 * window)
        self.restart()

    def restart(self):
        """Forget the segment (without output); see flush()."""
        self._fill = 0
        self._count = 0
        self._pending = deque()

    def push(self, sample):
        """Add a StrainSample; return the Samples now smoothed."""
        if self._fill == self._values.size:
            keep = self._window - 1
            self._values[:keep] = self._values[self._fill - keep:self._fill]
            self._fill = keep
        self._values[self._fill] = sample.strain
        self._fill += 1
        self._count += 1
        self._pending.append(sample)
        if self._count < self._window:
            return []
        window = self._values[self._fill - self._window:self._fill]
        if self._count == self._window:
            fitted = self._rows[:self._half + 1] @ window
        else:
            fitted = (self._centre @ window,)
        return [self._pending.popleft()._replace(strain=float(value)) for value in fitted]

    def flush(self):
        """End the segment (at an edge or a gap); return its remaining Samples."""
        if self._count >= self._window:
            window = self._values[self._fill - self._window:self._fill]
            fitted = self._rows[self._half + 1:] @ window
            result = [sample._replace(strain=float(value))
                      for sample, value in zip(self._pending, fitted)]
        else:
            result = list(self._pending)   # too short to fit: unfiltered
        self.restart()
        return result
