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
come in batches sized by real time, with commands taken between batches
(SimulatedSchedule), or, on a clock that another node publishes, as that
clock advances (ClockSchedule).  TimingWindow keeps the statistics that
diagnostics report.  No ROS here: the plant node drives these from its
sampling thread, its timer or its /clock subscription.
"""

from collections import deque
from dataclasses import dataclass
import os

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
    """
    Batches of samples on simulated time, ``scale`` simulated s per real s, sized by real time.

    A batch runs until a real-time budget is used, the samples due at the
    time scale are taken, or a count is reached.  The sampler publishes its
    clock at the end of each batch and, while a node commands it, starts the
    next one when a command came in answer to that clock or after a wait, so
    that a command computed on that clock applies from the sample it is for;
    a batch that would let the watchdog trip waits longer (``stalled``).
    """

    def __init__(self, period_ns, start_ns, budget_ns, catch_up_ns, wait_ns, stall_ns=None):
        """
        Schedule simulated sample k at real ``start_ns + k * period_ns / scale`` (ns).

        A batch lasts about ``budget_ns`` of real time at most; on a time scale
        it catches up at most ``catch_up_ns`` of real time's worth of samples
        that fell behind.  ``wait_ns``: the longest wait for a command;
        ``stall_ns`` (default ``wait_ns``): for one that the watchdog waits for.
        """
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.budget_ns = int(budget_ns)
        self.catch_up_ns = int(catch_up_ns)
        self.wait_ns = int(wait_ns)
        self.stall_ns = self.wait_ns if stall_ns is None else int(stall_ns)
        self.index = -1
        """The last sample simulated (-1 before the first)."""
        self.ended_ns = None
        """When the last batch ended (its clock was published), ns; None before the first."""

    def ready(self, now_ns, commanded):
        """Return whether the next batch may start: ``commanded`` since its end, or waited."""
        return commanded or self.ended_ns is None or now_ns - self.ended_ns >= self.wait_ns

    def stalled(self, now_ns):
        """Return whether the commands stopped: none for ``stall_ns`` since the last batch."""
        return self.ended_ns is None or now_ns - self.ended_ns >= self.stall_ns

    def batch(self, clock, scale, most, longest=1):
        """
        Yield the sample indices to simulate now in runs (ranges), each counted in ``index``.

        ``clock()`` is the monotonic clock, ns; ``scale`` 0 is as fast as
        possible; at most ``most`` samples, and always the first one due;
        runs of at most ``longest`` samples, the budget looked at between
        runs.  A batch of samples ends (``ended_ns``) when the generator is
        exhausted.
        """
        start = clock()
        last = self.index + max(1, int(most))
        if scale > 0.0:
            due = int((start - self.start_ns) * scale) // self.period_ns
            behind = max(1, int(self.catch_up_ns * scale) // self.period_ns)
            last = min(last, due, self.index + behind)
        first = self.index + 1
        while self.index < last:
            if self.index >= first and clock() - start >= self.budget_ns:
                break
            run = range(self.index + 1, min(last, self.index + max(1, int(longest))) + 1)
            self.index = run[-1]
            yield run
        if self.index >= first:
            self.ended_ns = clock()


class ClockSchedule:
    """
    Samples on a clock that another node publishes: sample k is due at its ``origin + k * period``.

    The origin is the clock's first time heard, so sample 0 is due then.  A
    clock that goes back, to before the last sample taken, moves the origin
    so that the next sample is due at its new time: the stamps follow the
    clock, the sample count goes on.  A step of the clock over more than
    ``most_ns`` is one sample at its end, the ones between missed.
    """

    def __init__(self, period_ns, most_ns):
        """Sample every ``period_ns``, one by one over a step of up to ``most_ns`` (ns)."""
        if period_ns <= 0:
            raise ValueError(f'the period must be positive, got {period_ns!r} ns')
        self.period_ns = int(period_ns)
        self.most = max(1, int(most_ns) // self.period_ns)
        self.origin_ns = None
        """The clock's time of sample 0, ns (None before the clock's first time)."""
        self.clock_ns = None
        """The clock's latest time, ns (None before the first)."""
        self.index = -1
        """The last sample taken (-1 before the first)."""

    def hear(self, clock_ns):
        """Take the clock's time ``clock_ns``; return whether it went back (the origin moved)."""
        back = self.origin_ns is not None and clock_ns < self.stamp_ns(self.index)
        if self.origin_ns is None or back:
            self.origin_ns = int(clock_ns) - (self.index + 1) * self.period_ns
        self.clock_ns = int(clock_ns)
        return back

    def stamp_ns(self, index):
        """Return the clock's time of sample ``index``, ns (before the clock's first: from 0)."""
        return (self.origin_ns or 0) + index * self.period_ns

    def due_index(self):
        """Return the index of the sample due at the clock's latest time (before it: ``index``)."""
        if self.clock_ns is None:
            return self.index
        return (self.clock_ns - self.origin_ns) // self.period_ns

    def take(self):
        """
        Return (the sample indices due since the last take, deadlines missed); count them taken.

        Every sample up to the clock's latest time, or only the latest when
        more than ``most`` are due.
        """
        due = self.due_index()
        first = due if due - self.index > self.most else self.index + 1
        missed = max(first - self.index - 1, 0)
        taken = range(first, due + 1)
        self.index = max(self.index, due)
        return taken, missed


def scheduling():
    """
    Return the calling thread's Linux scheduling policy and priority, e.g. 'SCHED_FIFO 50'.

    'SCHED_OTHER' is the normal time-shared policy (doc/realtime.md).
    """
    policy = os.sched_getscheduler(0)
    names = {getattr(os, name): name for name in ('SCHED_OTHER', 'SCHED_BATCH', 'SCHED_IDLE',
                                                  'SCHED_FIFO', 'SCHED_RR')
             if hasattr(os, name)}
    name = names.get(policy, f'policy {policy}')
    if policy in (getattr(os, 'SCHED_FIFO', None), getattr(os, 'SCHED_RR', None)):
        return f'{name} {os.sched_getparam(0).sched_priority}'
    return name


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
