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
Cycle analysis of an actuator's response, fed one sample at a time.

A CycleAnalyzer takes samples (time s, applied voltage V, stroke m), finds the
voltage edges and measures every cycle by the paper's definitions:

- e_eq, the settled strain before the voltage turns off (for a response that
  still rings, the level it rings about, averaged over whole periods);
- t_R, from the voltage-on instant to the first strain >= 0.9 e_eq, and t_F,
  from the voltage-off instant to the first strain <= 0.1 e_eq, interpolated
  between samples (hasel_ros.model.transitions.first_crossing);
- the overshoot, the ringing frequency, the settling time and the regime;
- the effective viscosity term eta * mu, by inverting the model's transition
  times of viscous cycles (hasel_ros.model.prediction).

The CycleAnalyzer follows the voltage edges and keeps the cycles; a
CycleInProgress (hasel_ros.analysis.cycle_phases) measures each one: its
OnPhase at the voltage-off edge, then its fall with a FallWatch, with the
measures and settings of hasel_ros.analysis.cycle_measures.  The observer
node feeds the analyzer from the ``joint_states`` topic and the analyze tool
from a recording, through the same code, so both agree to the sample.
Samples that cannot be used (NaN, a repeated or earlier stamp) are dropped
and counted by the input stage (hasel_ros.analysis.sample_input); what went
wrong in a cycle is in its ``status`` and ``flags`` (hasel_ros.analysis.cycle
names them); hasel_ros.analysis.report summarises the cycles.
"""

from collections import deque
import math

import numpy as np

from hasel_ros.analysis import report
from hasel_ros.analysis.cycle import (
    Event,
    FLAG_E_EQ_DRIFT,
    FLAG_GAP,
    FLAG_TIME_JUMP,
    STATUS_INCOMPLETE,
    STATUS_NO_FALL,
)
from hasel_ros.analysis.cycle_measures import (  # noqa: F401
    ANALYSIS_SETTINGS,
    AnalysisError,
    AnalysisSettings,
    classify,
    damping_for_time,
    eta_mu_for_damping,
    FEED_CHUNK,
    filter_window_samples,
    interval_mean,
    Level,
    level_crossings,
    MAX_FILTER_SAMPLES,
    settled_level,
    viscous_eta_mu,
    with_flags,
)
from hasel_ros.analysis.cycle_phases import CycleInProgress
from hasel_ros.analysis.sample_input import CLOCK_RESTART, SampleInput


class CycleAnalyzer:
    """
    Streaming cycle analysis of one actuator.

    ``feed(time, voltage, stroke)`` (s, V, m) takes one sample and returns the
    Events it completed; ``finish()`` closes the last cycle at the end of a
    recording.  ``cycles`` holds the completed Cycles, statistics() summarises
    the last ones and health() says how things stand, for diagnostics.

    The strain is stroke / l0 with l0 = ``rest_length`` (m) if given, else the
    actuator's.  With a filter, results lag the input by half its window.
    Sample times must increase; samples are assumed roughly evenly spaced
    (the filter and the gap detection use sample counts).
    """

    def __init__(self, actuator, settings=None, rest_length=None):
        """Analyse ``actuator`` (hasel_ros.model.actuator.Actuator) with ``settings``."""
        self._actuator = actuator
        self._settings = AnalysisSettings() if settings is None else settings
        if rest_length is None:
            rest_length = actuator.rest_length
        elif not (math.isfinite(rest_length) and rest_length > 0.0):
            raise AnalysisError(f'rest length must be finite and positive, got {rest_length!r} m')
        self._rest_length = float(rest_length)
        threshold = self._settings.voltage_threshold
        self._on_level = 0.1 * actuator.amplitude if threshold is None else float(threshold)
        self._off_level = self._settings.hysteresis * self._on_level
        self.reset()

    # --- public interface -------------------------------------------------

    @property
    def actuator(self):
        """The actuator's parameters (for l0 and the model)."""
        return self._actuator

    @property
    def settings(self):
        """The AnalysisSettings in use."""
        return self._settings

    @property
    def rest_length(self):
        """Rest length l0 that strain refers to, m."""
        return self._rest_length

    @property
    def voltage_levels(self):
        """(on, off): |V| at or above which the voltage turns on, below which off; V."""
        return self._on_level, self._off_level

    @property
    def cycles(self):
        """Completed Cycles since the last reset (at most max_cycles), oldest first."""
        return list(self._cycles)

    @property
    def current(self):
        """Snapshot of the cycle in progress, or None."""
        return None if self._in_progress is None else self._in_progress.cycle

    @property
    def state(self):
        """'waiting' (started with the voltage on), 'idle' (no cycle yet), 'on' or 'off'."""
        return self._phase

    @property
    def strain(self):
        """(time s, strain) of the latest analysed (filtered) sample, or None."""
        return self._latest

    @property
    def counts(self):
        """Samples accepted, dropped by reason, gaps and time jumps, since the last reset."""
        return self._input.counts

    @property
    def regime(self):
        """Regime of the latest cycle that has one; 'unknown' before evidence."""
        for cycle in self._measured_cycles():
            if cycle.regime is not None:
                return cycle.regime
        return 'unknown'

    def _measured_cycles(self):
        """Yield the cycle in progress once its on-phase is measured, then the completed ones."""
        current = self.current
        if current is not None and current.t_off is not None:
            yield current
        yield from reversed(self._cycles)

    def reset(self):
        """Forget every sample, cycle and count."""
        self._input = SampleInput(self._rest_length, self._on_level, self._off_level,
                                  self._settings.max_gap, self._settings.filter_samples)
        self._cycles = deque(maxlen=self._settings.max_cycles)
        self._in_progress = None      # the CycleInProgress, from voltage-on to its end
        self._phase = 'idle'
        self._latest = None
        self._last_processed = None
        self._time_jumped = False
        self._index = 0

    def feed(self, time, voltage, stroke):
        """Take one sample (s, V, m); return the list of Events it completed."""
        return self._process_all(self._input.push(time, voltage, stroke))

    def feed_all(self, times, voltages, strokes):
        """
        Feed whole arrays (s, V, m) in order; return the Events, as feed() would.

        The arrays become Python floats FEED_CHUNK samples at a time, not at once.
        """
        columns = [np.asarray(values, dtype=float) for values in (times, voltages, strokes)]
        events = []
        for start in range(0, len(columns[0]), FEED_CHUNK):
            chunk = [column[start:start + FEED_CHUNK].tolist() for column in columns]
            for sample in zip(*chunk):
                events += self.feed(*sample)
        return events

    def finish(self):
        """Close the cycle in progress at the end of the samples; return the Events."""
        return self._process_all(self._input.flush()) + self._close()

    def statistics(self, last=None):
        """Summarise the last ``last`` cycles (default: statistics_window); see report."""
        return report.statistics(self, last)

    def health(self):
        """Return a report.Health for diagnostics (latest cycle, input counts)."""
        return report.health(self)

    # --- analysis stage ---------------------------------------------------

    def _process_all(self, samples):
        """Analyse the input stage's Samples in order; return the Events they completed."""
        events = []
        for sample in samples:
            events += self._restart() if sample is CLOCK_RESTART else self._process(sample)
        return events

    def _close(self):
        """Close the cycle in progress as at the end of the samples; return the Events."""
        if self._phase == 'on':
            self._in_progress.end_on_phase(None, self._last_processed)
            self._phase = 'off'
        if self._phase == 'off':
            return [self._complete(self._last_processed, STATUS_INCOMPLETE)]
        return []

    def _restart(self):
        """Close the cycle in progress at a clock that went back, and start afresh."""
        events = self._close()
        self._latest = self._last_processed = None
        self._phase = 'idle'
        return events

    def _process(self, sample):
        time, voltage, strain, on, gap, flags = sample
        if not math.isnan(strain):
            self._latest = (time, strain)
        previous = self._last_processed
        self._last_processed = time
        if flags or gap:
            if self._in_progress is not None:
                self._in_progress.flag(*flags, *((FLAG_GAP,) if gap else ()))
            elif FLAG_TIME_JUMP in flags:
                self._time_jumped = True
        phase = self._phase
        if phase in ('waiting', 'idle'):
            if previous is None and on:
                self._phase = 'waiting'
            elif not on:
                self._phase = 'idle'
            elif phase == 'idle':
                self._start_cycle(sample)
            return []
        if phase == 'on':
            if on:
                self._in_progress.append(sample)
                return []
            self._phase = 'off'
            return self._in_progress.end_on_phase(sample, time)
        if on:
            event = self._complete(time, STATUS_NO_FALL)
            self._start_cycle(sample)
            return [event]
        return self._in_progress.watch_fall(sample)

    def _start_cycle(self, sample):
        self._index += 1
        self._phase = 'on'
        self._in_progress = CycleInProgress(self._index, sample, self._actuator, self._settings)
        if self._time_jumped:
            self._time_jumped = False
            self._in_progress.flag(FLAG_TIME_JUMP)

    def _complete(self, t_end, status_if_not_released):
        """Finish the cycle in progress at ``t_end`` (s), flagging a drift; return its Event."""
        cycle = self._in_progress.complete(t_end, status_if_not_released)
        window = list(self._cycles)[1 - self._settings.statistics_window:] + [cycle]
        trend = report.e_eq_trend(window)
        if trend is not None and abs(trend[0] * trend[1]) > self._settings.drift_tolerance:
            cycle = with_flags(cycle, FLAG_E_EQ_DRIFT)
        self._cycles.append(cycle)
        self._in_progress = None
        self._phase = 'idle'
        return Event('cycle', cycle)


def analyze(actuator, times, voltages, strokes, settings=None, rest_length=None):
    """Analyse whole arrays (s, V, m) offline; return the finished CycleAnalyzer."""
    analyzer = CycleAnalyzer(actuator, settings=settings, rest_length=rest_length)
    analyzer.feed_all(times, voltages, strokes)
    analyzer.finish()
    return analyzer
