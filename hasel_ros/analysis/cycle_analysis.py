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
CycleInProgress measures each one: its OnPhase at the voltage-off edge,
then its fall with a FallWatch.  The observer node feeds the analyzer from
the ``joint_states`` topic and the analyze tool from a recording, through
the same code, so both agree to the sample.
Samples that cannot be used (NaN, a repeated or earlier stamp) are dropped
and counted by the input stage (hasel_ros.analysis.sample_input); what went
wrong in a cycle is in its ``status`` and ``flags`` (hasel_ros.analysis.cycle
names them); hasel_ros.analysis.report summarises the cycles.
"""

from array import array
from collections import deque
from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.optimize import brentq

from hasel_ros.analysis import report
from hasel_ros.analysis.cycle import (
    Cycle,
    Event,
    FLAG_E_EQ_DRIFT,
    FLAG_FALL_NOT_FROM_EQUILIBRIUM,
    FLAG_GAP,
    FLAG_GAP_AT_TRANSITION,
    FLAG_RINGING,
    FLAG_RISE_NOT_FROM_REST,
    FLAG_TIME_JUMP,
    FLAG_TOO_FEW_SAMPLES,
    STATUS_BELOW_ZIPPING,
    STATUS_INCOMPLETE,
    STATUS_NO_CONTRACTION,
    STATUS_NO_FALL,
    STATUS_NOT_SETTLED,
    STATUS_OK,
    STATUS_TOO_LONG,
)
from hasel_ros.analysis.sample_input import CLOCK_RESTART, SampleInput
from hasel_ros.model import geometry, prediction
from hasel_ros.model.transitions import FALL_FRACTION, first_crossing, RISE_FRACTION
from hasel_ros.settings import Setting

_MIN_TAIL_SAMPLES = 8
_REGULAR_INTERVALS = 0.35    # max coefficient of variation of ringing half-periods


class AnalysisError(ValueError):
    """An analysis setting or input is invalid."""


FEED_CHUNK = 65536
"""Samples that feed_all() turns into Python floats at a time (100 bytes each)."""

MAX_FILTER_SAMPLES = 1001
"""Longest noise filter, samples: it holds a matrix of its length squared (8 MB)."""


def _fraction(default, description):
    return Setting(default, '', description, low=0.0, high=1.0, low_open=True)


ANALYSIS_SETTINGS = {
    'voltage_threshold': Setting(None, 'V', '|V| at or above which the voltage is on (None: '
                                 '10 % of the amplitude)', low=0.0, low_open=True),
    'hysteresis': _fraction(0.5, 'the voltage is off again below hysteresis * '
                                 'voltage_threshold'),
    'filter_samples': Setting(0, '', 'samples in the centred quintic Savitzky-Golay noise '
                              'filter, odd and >= 7 (0: none)', low=0, high=MAX_FILTER_SAMPLES),
    'max_gap': Setting(None, 's', 'longest interval between samples that is not a gap (None: '
                       '10 x the typical one)', low=0.0, low_open=True),
    'settle_fraction': _fraction(0.25, 'last fraction of the on-phase in which the strain is '
                                       'judged settled'),
    'settle_tolerance': _fraction(5e-3, 'largest relative change of the level across that '
                                        'tail that counts as settled'),
    'ringing_settle_tolerance': _fraction(0.02, 'the same for a ringing tail, whose decaying '
                                                'oscillation shifts its mean level'),
    'ringing_tolerance': _fraction(5e-3, 'relative half peak-to-peak in that tail above which '
                                         'it still rings'),
    'overshoot_tolerance': _fraction(0.05, 'overshoot (and dip) below which the response '
                                           'counts as monotone, fraction of e_eq'),
    'settling_band': _fraction(0.02, 'band about e_eq, fraction of e_eq, that the settling '
                                     'time refers to'),
    'contraction_fraction': _fraction(0.2, "a level below this fraction of the model's e_eq is "
                                           'no contraction'),
    'min_strain': Setting(1e-4, '', 'a level below this strain is no contraction, whatever the '
                          'model says', low=0.0, high=geometry.MAX_STRAIN, low_open=True,
                          high_open=True),
    'drift_tolerance': _fraction(0.02, 'relative change of e_eq / e_eq_model over the '
                                       'statistics window flagged as drift'),
    'statistics_window': Setting(10, '', 'cycles that statistics() and the drift check look '
                                 'back over', low=2),
    'max_cycles': Setting(1000, '', 'completed cycles kept (the oldest are dropped)', low=1),
    'max_phase_samples': Setting(1_000_000, '', 'samples kept for one on- or off-phase; a '
                                 'longer on-phase is not measured', low=64),
}
"""The settings of the cycle analysis: default, unit, meaning, allowed values."""


def _default(name):
    return ANALYSIS_SETTINGS[name].default


@dataclass(frozen=True)
class AnalysisSettings:
    """Tuning of the cycle analysis: the names, defaults and rules of ANALYSIS_SETTINGS."""

    voltage_threshold: float = _default('voltage_threshold')
    hysteresis: float = _default('hysteresis')
    filter_samples: int = _default('filter_samples')
    max_gap: float = _default('max_gap')
    settle_fraction: float = _default('settle_fraction')
    settle_tolerance: float = _default('settle_tolerance')
    ringing_settle_tolerance: float = _default('ringing_settle_tolerance')
    ringing_tolerance: float = _default('ringing_tolerance')
    overshoot_tolerance: float = _default('overshoot_tolerance')
    settling_band: float = _default('settling_band')
    contraction_fraction: float = _default('contraction_fraction')
    min_strain: float = _default('min_strain')
    drift_tolerance: float = _default('drift_tolerance')
    statistics_window: int = _default('statistics_window')
    max_cycles: int = _default('max_cycles')
    max_phase_samples: int = _default('max_phase_samples')

    def __post_init__(self):
        """Check every setting (AnalysisError naming the first bad one); store it converted."""
        for name, setting in ANALYSIS_SETTINGS.items():
            try:
                object.__setattr__(self, name, setting.check(name, getattr(self, name)))
            except ValueError as error:
                raise AnalysisError(f'analysis setting {error}') from None
        if self.filter_samples and (self.filter_samples < 7 or not self.filter_samples % 2):
            raise AnalysisError('analysis setting filter_samples must be 0 or odd and >= 7, '
                                f'got {self.filter_samples!r}')


def filter_window_samples(window, sample_period):
    """
    Return the odd filter length, samples, closest to ``window`` s; 0 if shorter than 7.

    AnalysisError if ``window`` spans more than MAX_FILTER_SAMPLES sample periods (s).
    """
    if not (math.isfinite(window) and window >= 0.0):
        raise AnalysisError(f'filter window must be finite and >= 0 s, got {window!r}')
    if not (math.isfinite(sample_period) and sample_period > 0.0):
        raise AnalysisError(f'sample period must be finite and > 0 s, got {sample_period!r}')
    if window / sample_period > MAX_FILTER_SAMPLES:
        raise AnalysisError(f'a filter window of {window:g} s is {window / sample_period:.3g} '
                            f'samples of {sample_period:g} s, more than the limit of '
                            f'{MAX_FILTER_SAMPLES} (the filter holds a matrix of its length '
                            'squared)')
    samples = 2 * int(round(0.5 * (window / sample_period - 1.0))) + 1
    return samples if samples >= 7 else 0


def level_crossings(times, values, level, band):
    """
    Return (ups, downs): instants, s, where ``values`` cross ``level`` upwards and downwards.

    A crossing counts once the values reach beyond ``level`` +- ``band``
    (hysteresis); its instant is the last crossing of ``level`` itself before
    that, interpolated linearly.
    """
    difference = np.asarray(values, dtype=float) - level
    state = np.where(difference > band, 1, np.where(difference < -band, -1, 0))
    armed = np.flatnonzero(state)
    flips = np.flatnonzero(np.diff(state[armed]) != 0) + 1
    if flips.size == 0:
        return np.empty(0), np.empty(0)
    at = armed[flips]
    above = difference >= 0.0
    sign_changes = np.flatnonzero(above[1:] != above[:-1]) + 1
    k = sign_changes[np.searchsorted(sign_changes, at, side='right') - 1]
    t0, t1 = times[k - 1], times[k]
    d0, d1 = difference[k - 1], difference[k]
    instants = t0 - d0 / (d1 - d0) * (t1 - t0)
    upward = state[at] > 0
    return instants[upward], instants[~upward]


def interval_mean(times, values, start, stop):
    """Time average of the linearly interpolated ``values`` over [start, stop] (s)."""
    inside = (times > start) & (times < stop)
    t = np.concatenate(([start], times[inside], [stop]))
    v = np.concatenate(([np.interp(start, times, values)], values[inside],
                        [np.interp(stop, times, values)]))
    return float(np.trapezoid(v, t) / (stop - start))


@dataclass(frozen=True)
class Level:
    """The strain level at the end of an on-phase."""

    value: float
    """The level, strain: mean over whole periods if ringing, else of the tail's last half."""

    change: float
    """Relative change of the level from the tail's first half to its second."""

    ringing: bool
    """Whether the tail still rings (at least two regular periods above ringing_tolerance)."""

    frequency: float
    """Ringing frequency in the tail, Hz; None unless ringing."""


def settled_level(times, strain, end, settings):
    """
    Return the Level of an on-phase, or None if its tail has too few samples.

    ``times`` (s) and ``strain`` are the on-phase's samples, ``end`` (s) the
    voltage-off instant; the tail is the last settle_fraction of the phase.
    """
    start = end - settings.settle_fraction * (end - times[0])
    first = int(np.searchsorted(times, start))
    tail_t, tail_e = times[first:], strain[first:]
    if tail_t.size < _MIN_TAIL_SAMPLES:
        return None
    mean = interval_mean(tail_t, tail_e, tail_t[0], tail_t[-1])
    amplitude = 0.5 * float(tail_e.max() - tail_e.min())
    scale = abs(mean)
    ups, downs = level_crossings(tail_t, tail_e, mean, 0.25 * amplitude)
    halves = np.diff(np.sort(np.concatenate((ups, downs))))
    regular = halves.size >= 4 and np.std(halves) <= _REGULAR_INTERVALS * np.mean(halves)
    if amplitude > settings.ringing_tolerance * scale and ups.size >= 3 and regular:
        middle = ups[ups.size // 2]
        value = interval_mean(tail_t, tail_e, ups[0], ups[-1])
        early = interval_mean(tail_t, tail_e, ups[0], middle)
        late = interval_mean(tail_t, tail_e, middle, ups[-1])
        frequency = (ups.size - 1) / float(ups[-1] - ups[0])
        ringing = True
    else:
        middle = 0.5 * (tail_t[0] + tail_t[-1])
        early = interval_mean(tail_t, tail_e, tail_t[0], middle)
        value = late = interval_mean(tail_t, tail_e, middle, tail_t[-1])
        frequency, ringing = None, False
    change = (late - early) / abs(value) if value != 0.0 else math.inf
    return Level(value=value, change=change, ringing=ringing, frequency=frequency)


def _settling_time(times, strain, t_on, e_eq, band):
    outside = np.flatnonzero(np.abs(strain - e_eq) > band * e_eq)
    if outside.size == 0:
        return float(times[0] - t_on)
    k = int(outside[-1])
    if k + 1 >= times.size:
        return None
    excess0 = abs(strain[k] - e_eq) - band * e_eq
    excess1 = abs(strain[k + 1] - e_eq) - band * e_eq
    t0, t1 = times[k], times[k + 1]
    return float(t0 + excess0 / (excess0 - excess1) * (t1 - t0) - t_on)


def classify(times, strain, e_eq, settings):
    """
    Return (regime, ring_frequency in Hz or None) of an on-phase that settled at ``e_eq``.

    Inertial: it overshoots by more than overshoot_tolerance and rings (falls
    back below e_eq and rises above it again, beyond that tolerance); viscous:
    it neither overshoots nor dips by more; otherwise unknown.
    """
    tolerance = settings.overshoot_tolerance * e_eq
    overshoot = float(strain.max()) - e_eq
    dip = float(np.max(np.maximum.accumulate(strain) - strain))
    ups, downs = level_crossings(times, strain, e_eq, tolerance)
    if overshoot > tolerance and ups.size >= 2 and downs.size >= 1:
        regime = 'inertial'
    elif overshoot <= tolerance and dip <= tolerance:
        regime = 'viscous'
    else:
        regime = 'unknown'
    frequency = None
    if regime == 'inertial':
        fine, _ = level_crossings(times, strain, e_eq, 0.5 * settings.settling_band * e_eq)
        late = fine[1:][-6:]
        if late.size >= 2:
            frequency = (late.size - 1) / float(late[-1] - late[0])
    return regime, frequency


def damping_for_time(phi, normalized_time, which):
    """
    Invert the model: the damping eta * tau_v / tau_i at which t / tau_i is ``normalized_time``.

    ``which`` is 0 for t_R, 1 for t_F.  Uses the shipped table, and beyond its
    viscous end the inertia-free limit; None outside the table's phi range or
    when the time is shorter than the table's least damped value.
    """
    table = prediction.shipped_table()
    if not (table.phi[0] <= phi <= table.phi[-1]) or not normalized_time > 0.0:
        return None
    low, high = float(table.damping[0]), float(table.damping[-1])

    def excess(log_damping):
        damping = min(max(math.exp(log_damping), low), high)   # exp(log(x)) may round out
        return math.log(table.lookup(phi, damping)[which] / normalized_time)

    if excess(math.log(low)) > 0.0:
        return None
    if excess(math.log(high)) < 0.0:
        return normalized_time / (prediction.viscous_limit(phi, 1.0)[which])
    return math.exp(brentq(excess, math.log(low), math.log(high), xtol=1e-10))


def eta_mu_for_damping(actuator, damping):
    """Return eta * mu, Pa s, of ``actuator`` (w, L, M, g) for damping eta * tau_v / tau_i."""
    return (damping * actuator.load_mass * math.sqrt(actuator.gravity)
            / (actuator.width * math.sqrt(actuator.length)))


def with_flags(cycle, *flags):
    """Return ``cycle`` with the FLAG_* ``flags`` added (kept sorted, each once)."""
    return replace(cycle, flags=tuple(sorted(set(cycle.flags) | set(flags))))


def viscous_eta_mu(actuator, cycle):
    """
    Return eta * mu, Pa s, that a viscous ``cycle``'s t_R and t_F give on ``actuator``.

    The mean of the estimates from each measured transition time that the
    shipped table inverts (damping_for_time); None for a cycle that is not
    viscous or gives none.
    """
    if cycle.regime != 'viscous' or cycle.phi is None:
        return None
    tau_i = actuator.tau_inertial
    estimates = []
    for which, time in enumerate((cycle.t_rise, cycle.t_fall)):
        damping = None if time is None else damping_for_time(cycle.phi, time / tau_i, which)
        if damping is not None:
            estimates.append(eta_mu_for_damping(actuator, damping))
    return float(np.mean(estimates)) if estimates else None


class OnPhase:
    """
    The samples of one on-phase, and their measurement by the paper's definitions.

    Holds at most ``max_samples`` samples: beyond that it lets them go and
    ``overflow`` says that the phase is too long to measure.
    """

    def __init__(self, max_samples):
        """Start an on-phase that keeps up to ``max_samples`` samples."""
        self._max_samples = max_samples
        self._times = array('d')
        self._strains = array('d')
        self._magnitudes = array('d')
        self._voltage_sum = 0.0
        self._gaps = []             # indices of the samples that follow a gap
        self.overflow = False
        """Whether the phase outgrew max_samples (its samples are gone)."""

    @property
    def last_strain(self):
        """Strain of the latest sample kept; None if none is (an overflow)."""
        return self._strains[-1] if self._strains else None

    def append(self, sample):
        """Keep ``sample``, a StrainSample with the voltage on (of an edge: the voltage only)."""
        if self.overflow:
            return
        if math.isnan(sample.strain):
            self._magnitudes.append(abs(sample.voltage))
            self._voltage_sum += sample.voltage
            return
        if len(self._times) >= self._max_samples:
            self.overflow = True
            self._times, self._strains, self._magnitudes = array('d'), array('d'), array('d')
            return
        if sample.gap:
            self._gaps.append(len(self._times))
        self._times.append(sample.time)
        self._strains.append(sample.strain)
        self._magnitudes.append(abs(sample.voltage))
        self._voltage_sum += sample.voltage

    def measure(self, actuator, settings, t_on, end, gap_at_on):
        """
        Return (fields, flags) of the Cycle whose voltage was on from ``t_on`` to ``end`` (s).

        ``fields`` are the Cycle's values that the phase gives (voltage,
        phi, e_eq, t_rise, regime, ..., status), ``flags`` a set of FLAG_*;
        ``gap_at_on`` says that a gap hides the voltage-on instant (no t_R).
        """
        times = np.frombuffer(self._times, dtype=float).copy()
        strain = np.frombuffer(self._strains, dtype=float).copy()
        magnitude = float(np.median(np.frombuffer(self._magnitudes, dtype=float)))
        phi = actuator.phi(actuator.settled_voltage(magnitude))
        e_model = float(actuator.equilibrium_strain(magnitude))
        result = {'voltage': math.copysign(magnitude, self._voltage_sum), 'phi': phi,
                  'e_eq_model': e_model,
                  'peak_strain': float(strain.max()) if strain.size else None}
        level = settled_level(times, strain, end, settings) if strain.size else None
        flags = set()
        if level is None:
            flags.add(FLAG_TOO_FEW_SAMPLES)
            status = STATUS_NOT_SETTLED
        elif level.value < max(settings.min_strain, settings.contraction_fraction * e_model):
            status = (STATUS_BELOW_ZIPPING if phi <= geometry.PHI_ZIPPING_THRESHOLD
                      else STATUS_NO_CONTRACTION)
        else:
            tolerance = settings.settle_tolerance
            if level.ringing:
                flags.add(FLAG_RINGING)
                tolerance = settings.ringing_settle_tolerance
            status = STATUS_OK if abs(level.change) <= tolerance else STATUS_NOT_SETTLED
        if status == STATUS_OK:
            e_eq = level.value
            regime, frequency = classify(times, strain, e_eq, settings)
            result.update(e_eq=e_eq, overshoot=max(0.0, (result['peak_strain'] - e_eq) / e_eq),
                          regime=regime, ring_frequency=level.frequency or frequency,
                          settling_time=_settling_time(times, strain, t_on, e_eq,
                                                       settings.settling_band),
                          t_rise=self._rise_time(times, strain, t_on, e_eq, gap_at_on, flags))
        result['status'] = status
        return result, flags

    def _rise_time(self, times, strain, t_on, e_eq, gap_at_on, flags):
        """Return t_R, s, from ``t_on``, or None if it cannot be measured; add to ``flags``."""
        level = RISE_FRACTION * e_eq
        if strain[0] > FALL_FRACTION * e_eq:
            flags.add(FLAG_RISE_NOT_FROM_REST)
        if strain[0] >= level or gap_at_on:
            return None
        crossing = first_crossing(times, strain, t_on, level, True)
        if crossing is None:
            return None
        if int(np.searchsorted(times, crossing, side='left')) in self._gaps:
            flags.add(FLAG_GAP_AT_TRANSITION)
            return None
        return crossing - t_on


class FallWatch:
    """
    The off-phase's watch for t_F: its samples until the strain first falls to a level.

    It begins with the first sample with the voltage off, at t_off, and keeps
    at most ``max_samples`` samples: the fall of a longer off-phase is not
    measured.
    """

    def __init__(self, sample, level, max_samples):
        """Watch from ``sample`` (the first with the voltage off) for the strain ``level``."""
        self._t_off = sample.time
        self._level = level
        self._max_samples = max_samples
        seen = not math.isnan(sample.strain)        # NaN: an edge without a strain
        self._times = array('d', [sample.time] if seen else [])
        self._strains = array('d', [sample.strain] if seen else [])
        self.fell = False
        """Whether the strain fell to the level (else the off-phase outgrew max_samples)."""
        self.t_fall = None
        """t_F, s from t_off, interpolated; None unless it fell, or if it fell across a gap."""

    def push(self, sample):
        """Take the next sample with the voltage off; return whether the watch is over."""
        if len(self._times) >= self._max_samples:
            return True
        self._times.append(sample.time)
        self._strains.append(sample.strain)
        if sample.strain > self._level:
            return False
        self.fell = True
        if not sample.gap and len(self._times) > 1:     # else no sample before the crossing
            times = np.frombuffer(self._times, dtype=float).copy()
            strain = np.frombuffer(self._strains, dtype=float).copy()
            crossing = first_crossing(times, strain, self._t_off, self._level, False)
            self.t_fall = crossing - self._t_off
        return True


class CycleInProgress:
    """
    One cycle as it is measured: its Cycle record so far, its on-phase, then its fall.

    It begins with ``sample``, the first with the voltage on; end_on_phase()
    measures the on-phase at the first sample with the voltage off,
    watch_fall() follows the off-phase for t_F and complete() returns the
    finished Cycle.
    """

    def __init__(self, index, sample, actuator, settings):
        """Begin cycle number ``index`` of ``actuator`` with ``sample`` (AnalysisSettings)."""
        self._actuator = actuator
        self._settings = settings
        self.cycle = Cycle(index=index, t_on=sample.time)
        """The Cycle record as far as it is measured."""
        self._on_phase = OnPhase(settings.max_phase_samples)    # None once measured
        self._fall_watch = None       # the FallWatch, while the fall is watched for
        self._fall_decided = False    # t_F measured, or known not to be measurable
        if sample.gap:
            self.flag(FLAG_GAP, FLAG_GAP_AT_TRANSITION)
        self._on_phase.append(sample)

    def flag(self, *flags):
        """Add the FLAG_* ``flags`` to the cycle."""
        self.cycle = with_flags(self.cycle, *flags)

    def append(self, sample):
        """Take a sample of the on-phase."""
        self._on_phase.append(sample)

    def end_on_phase(self, sample, end):
        """
        Measure the on-phase, which ended at ``end`` (s); return the Events.

        ``sample`` is the first one with the voltage off, or None at the end
        of the samples.
        """
        changes = {'t_off': None if sample is None else end}
        on_phase, self._on_phase = self._on_phase, None
        if on_phase.overflow:
            changes['status'] = STATUS_TOO_LONG
        else:
            fields, flags = on_phase.measure(self._actuator, self._settings, self.cycle.t_on,
                                             end, FLAG_GAP_AT_TRANSITION in self.cycle.flags)
            changes.update(fields)
            self.flag(*flags)
        self.cycle = replace(self.cycle, **changes)
        if sample is None:
            return []
        event = Event('rise', self.cycle)
        self._fall_watch = self._watch_for_fall(sample, on_phase.last_strain)
        self._fall_decided = self._fall_watch is None
        return [event]

    def _watch_for_fall(self, sample, last_strain):
        """
        Return the FallWatch of the off-phase that ``sample`` begins; None if t_F is unmeasurable.

        ``last_strain`` is that of the on-phase's last sample (None if unknown).
        """
        e_eq = self.cycle.e_eq
        if e_eq is None:
            return None
        if sample.gap:
            self.flag(FLAG_GAP_AT_TRANSITION)
            return None
        if last_strain is not None and last_strain < RISE_FRACTION * e_eq:
            self.flag(FLAG_FALL_NOT_FROM_EQUILIBRIUM)
        if sample.strain <= FALL_FRACTION * e_eq:
            self.flag(FLAG_FALL_NOT_FROM_EQUILIBRIUM)
            return None
        return FallWatch(sample, FALL_FRACTION * e_eq, self._settings.max_phase_samples)

    def watch_fall(self, sample):
        """Take a sample of the off-phase; return the 'fall' Event once t_F is measured."""
        watch = self._fall_watch
        if watch is None or not watch.push(sample):
            return []
        self._fall_watch = None
        if not watch.fell:
            return []
        self._fall_decided = True
        if watch.t_fall is None:
            self.flag(FLAG_GAP_AT_TRANSITION)
            return []
        self.cycle = replace(self.cycle, t_fall=watch.t_fall)
        return [Event('fall', self.cycle)]

    def complete(self, t_end, status_if_not_released):
        """
        Return the Cycle, ended at ``t_end`` (s).

        ``status_if_not_released`` is its status if it settled but its fall
        is neither measured nor known to be unmeasurable.
        """
        cycle = self.cycle
        status = cycle.status
        if status == STATUS_OK and not self._fall_decided:
            status = status_if_not_released
        if cycle.t_off is None:
            status = STATUS_INCOMPLETE if status in (STATUS_OK, STATUS_NO_FALL) else status
        return replace(cycle, t_end=t_end, status=status,
                       eta_mu=viscous_eta_mu(self._actuator, cycle))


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
