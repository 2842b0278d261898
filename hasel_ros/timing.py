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
When a sampler takes its samples: deadlines, lag and missed deadlines.

Sample k is due at ``start + k * period`` on a monotonic clock (integer ns).
In real time a sample whose deadline passed by a whole period is not taken
late but counted as missed (RealTimeSchedule); on simulated time the samples
come in batches, sized so that commands are taken between batches
(SimulatedSchedule).  TimingWindow keeps the statistics that diagnostics
report.  No ROS here: the plant node drives these from its sampling thread or
its timer.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np

MISSED_SHARE_WARN = 0.01
"""Share of a window's deadlines missed above which timing is WARN."""

SCALE_SHORTFALL_WARN = 0.1
"""Relative shortfall of the achieved time scale below which timing is WARN."""


@dataclass(frozen=True)
class Due:
    """The sample a sampler takes now."""

    index: int
    """Sample index: its time is ``index * period``."""

    missed: int
    """Deadlines skipped since the previous sample."""

    lag_ns: int
    """How late the sample is taken after its deadline, ns."""


class RealTimeSchedule:
    """Deadlines every ``period_ns`` from ``start_ns`` of a monotonic clock."""

    def __init__(self, period_ns, start_ns):
        """Sample 0 is due at ``start_ns``; later ones every ``period_ns`` (ns)."""
        if period_ns <= 0:
            raise ValueError(f'the period must be positive, got {period_ns!r} ns')
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.index = -1
        """The last sample taken (-1 before the first)."""

    def wait_ns(self, now_ns):
        """Return how long to wait until the next deadline, ns (<= 0: it is due)."""
        return self.start_ns + (self.index + 1) * self.period_ns - now_ns

    def take(self, now_ns):
        """Return the Due sample at ``now_ns``: the latest deadline that has passed."""
        elapsed = now_ns - self.start_ns
        index = max(elapsed // self.period_ns, self.index + 1)
        missed = index - self.index - 1 if self.index >= 0 else 0
        self.index = index
        return Due(index, missed, max(elapsed - index * self.period_ns, 0))


class SimulatedSchedule:
    """Batches of samples on simulated time, ``scale`` simulated s per real s."""

    def __init__(self, period_ns, start_ns, tick_ns, max_batch, catch_up=2.0):
        """
        Schedule simulated sample k at real ``start_ns + k * period_ns / scale``.

        A batch holds at most ``max_batch`` samples, and on a time scale at
        most ``catch_up`` ticks (``tick_ns``, the real time between batches)
        worth of them, so a sampler that fell behind catches up gradually and
        commands are taken between batches.
        """
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.tick_ns = int(tick_ns)
        self.max_batch = int(max_batch)
        self.catch_up = catch_up
        self.index = -1
        """The last sample simulated (-1 before the first)."""

    def batch(self, now_ns, scale):
        """Return the range of sample indices to simulate now (0 = as fast as possible)."""
        if scale > 0.0:
            due = int((now_ns - self.start_ns) * scale) // self.period_ns
            most = max(1, int(self.catch_up * scale * self.tick_ns) // self.period_ns)
            due = min(due, self.index + most)
        else:
            due = self.index + self.max_batch
        last = min(due, self.index + self.max_batch)
        batch = range(self.index + 1, last + 1)
        self.index = max(self.index, last)
        return batch


class TimingWindow:
    """What the samples of one diagnostics period, and of the last ``lags`` samples, did."""

    def __init__(self, start_ns, lags=10000):
        """Start a window at ``start_ns``; lag percentiles over the last ``lags`` samples."""
        self._lags = deque(maxlen=lags)
        self.samples_total = 0
        self.missed_total = 0
        self._start(start_ns)

    def _start(self, start_ns):
        self.start_ns = start_ns
        self.samples = 0
        self.missed = 0

    def count(self, samples, missed=0, lag_ns=None):
        """Count ``samples`` taken and ``missed`` deadlines; record a lag (ns) if given."""
        self.samples += samples
        self.samples_total += samples
        self.missed += missed
        self.missed_total += missed
        if lag_ns is not None:
            self._lags.append(lag_ns * 1e-9)

    def close(self, now_ns, period_ns, scale=None):
        """
        Return (warn, message, values) for the window up to ``now_ns``; start the next one.

        ``warn`` is whether more than MISSED_SHARE_WARN of the deadlines were
        missed or, on simulated time, the achieved time scale fell short of
        ``scale`` by more than SCALE_SHORTFALL_WARN.
        """
        seconds = max((now_ns - self.start_ns) * 1e-9, 1e-9)
        values = {'achieved rate (samples/s of real time)': self.samples / seconds}
        warn, message = False, 'on time'
        if scale is None:
            lags = np.array(self._lags) if self._lags else np.zeros(1)
            due = self.samples + self.missed
            share = self.missed / due if due else 0.0
            values.update({'samples': self.samples_total,
                           'missed deadlines': self.missed_total,
                           'missed deadlines, last period': self.missed,
                           'missed share, last period': share,
                           'lag p50 (s)': float(np.percentile(lags, 50)),
                           'lag p99 (s)': float(np.percentile(lags, 99)),
                           'worst lag (s)': float(lags.max())})
            if share > MISSED_SHARE_WARN:
                warn = True
                message = (f'{self.missed} of {due} deadlines missed '
                           f'(over {MISSED_SHARE_WARN:.0%})')
        else:
            achieved = self.samples * period_ns * 1e-9 / seconds
            values['time scale (simulated s per real s)'] = achieved
            if scale > 0.0 and achieved < scale * (1.0 - SCALE_SHORTFALL_WARN):
                warn = True
                message = f'time scale {achieved:.3g} of the {scale:g} requested'
        self._start(now_ns)
        return warn, message, values
