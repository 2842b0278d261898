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
The measures of a cycle analysis: its settings, level crossings, settled levels, the regime.

AnalysisSettings (ANALYSIS_SETTINGS: bands, windows, the off and on
levels), the filter window, level crossings and interval means, the settled
level of a response that may still ring (Level), the regime (classify), and
the effective viscosity eta mu from a viscous cycle's times, which
hasel_ros.analysis.cycle_analysis measures with.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.optimize import brentq

from hasel_ros.model import geometry, prediction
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


def settling_time(times, strain, t_on, e_eq, band):
    """Return the time (s from ``t_on``) after which the strain stays within ``band`` e_eq of e_eq.

    None if it leaves the band at the last sample.
    """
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
    if set(flags) <= set(cycle.flags):
        return cycle                    # nothing new (a flag a sample repeats)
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
