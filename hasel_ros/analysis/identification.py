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
System identification: the actuator parameters that make the model fit a recording.

identify() drives the model (hasel_ros.model.simulator) with the recording's own
voltage history and minimises the stroke error, a stack of units_in_series
pouches giving units x one pouch's stroke as its measurement chain reports it
(hasel_ros.model.sensor_chain), over a few parameters in log space (the stroke
offset linearly; scipy.optimize.least_squares; the Jacobian by central
differences, all the perturbed parameter sets in one
hasel_ros.model.ensemble.simulate_batch call); identify_shared() fits one set to
several recordings at once, each in shares of its own range.  The
start: the given parameters, the strain scale set from the measured plateau
and the time scale from a coarse grid, so a guess off by 10x still converges.
``units_in_series`` is an integer: it is fitted by trying integers around the
best.  The result carries standard errors (cov = s^2 (J^T J)^-1 at the
optimum), the RMS residual, per phase (rise, plateau, fall) as well, and the
measured and fitted t_R, t_F and e_eq (hasel_ros.analysis.cycle_analysis on both).  A phase
whose systematic residual exceeds MISFIT_THRESHOLD makes the fit poor: the
model cannot follow the recording there (the verdict).  A pair of fitted names
correlated beyond CORRELATION_LIMIT is unidentifiable, with the recording that
would separate them (SEPARATING).  See doc/identify.md.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.optimize import least_squares

from hasel_ros.analysis import cycle_analysis
from hasel_ros.analysis.cycle import (
    STATUS_BELOW_ZIPPING,
    STATUS_INCOMPLETE,
    STATUS_NO_CONTRACTION,
    STATUS_NO_FALL,
    STATUS_NOT_SETTLED,
    STATUS_OK,
    STATUS_TOO_LONG,
)
from hasel_ros.model import charging, geometry, prediction
from hasel_ros.model.actuator import (
    ACTUATOR_SETTINGS,
    LIQUID_PERMITTIVITY,
    PouchStack,
    UNITS_IN_SERIES,
)
from hasel_ros.model.ensemble import simulate_batch
from hasel_ros.model.simulator import check_history, SimulationError

LINEAR = ('stroke_offset',)
"""Fitted parameters that take either sign: fitted linearly, in shares of the stroke range."""

CONTINUOUS = ('viscosity', 'relative_permittivity', 'load_mass', 'eta', 'stiffness',
              'series_resistance', 'current_limit', 'leakage_resistance', 'liquid_layer',
              'sensor_window', 'sensor_time_constant', 'sensor_delay') + LINEAR
"""
Actuator parameters that can be fitted by least squares: positive ones in log
space, LINEAR ones linearly.
"""

EXTENSION_BOUNDS = {'stiffness': (1e-3, 1e6), 'series_resistance': (1e3, 1e12),
                    'current_limit': (1e-8, 1.0), 'leakage_resistance': (1e5, 1e16),
                    'liquid_layer': (1e-8, 1e-3), 'sensor_window': (1e-4, 10.0),
                    'sensor_time_constant': (1e-4, 10.0), 'sensor_delay': (1e-5, 10.0)}
"""
The fit's range of each model term that is off at 0 (SI units, the joint's):
their settings allow 0, which log space cannot take; a fit of one starts it within.
"""

STACK_SCALED = {'series_resistance': 1, 'stiffness': 1, 'leakage_resistance': 1,
                'current_limit': -1}
"""
Terms that PouchStack.model_pouch scales by units_in_series (to this power):
the fit's bound applies to the model pouch's value.
"""

CORRELATION_LIMIT = 0.99
"""|correlation| of two fitted parameters above which the recording cannot tell them apart."""

FITTABLE = CONTINUOUS + ('units_in_series',)
"""Everything --fit accepts."""

_STATIC = ('relative_permittivity', 'load_mass', 'liquid_layer')
_CHAIN = ('sensor_window', 'sensor_time_constant', 'sensor_delay')

SEPARATING = (
    (_STATIC, ('stiffness',), 'a pulse train over the static curve (steps to several '
     'voltages, each held to its plateau)'),
    (_STATIC + ('stiffness',), ('stroke_offset',), 'a recording that starts at rest before '
     'the first voltage-on'),
    (('viscosity', 'eta'), ('series_resistance', 'current_limit') + _CHAIN,
     'steps to several voltages (the viscous times scale with the voltage; the charging '
     "and the sensor's do not)"),
    (_CHAIN, _CHAIN, 'a step sampled at 1 kHz or faster over its first 100 ms (the dead '
     "time, the lag's exponential and the average's ramp differ there)"),
    (('leakage_resistance',), CONTINUOUS, 'a long hold at one voltage (the leakage drifts '
     'over its R C time)'),
    (('series_resistance', 'current_limit'), ('series_resistance', 'current_limit'),
     'steps to several voltages (the current limit acts only on large ones)'),
)
"""For pairs of fitted names, one from each group: the recording that would separate them."""

OTHER_RECORDING = ('a recording that moves the two differently: other voltages, holds or '
                   'sample rates')
"""What separates a pair that SEPARATING does not name."""

DEFAULT_FIT = ('viscosity', 'relative_permittivity')
"""The time scale and the strain: what a recording identifies best."""

PHASES = ('rise', 'plateau', 'fall')
"""The phases judged separately: after voltage-on, the rest of the on-phase, after voltage-off."""

MISFIT_THRESHOLD = 0.02
"""
Largest systematic RMS residual of a phase, share of the measured stroke range.

Systematic: sqrt(rms^2 - noise^2), the noise estimated from the recording's
second differences, so sensor noise alone never makes a fit poor.
"""

PHASE_SPAN = 2.0
"""The rise (fall) phase lasts this many times the longer of the measured and fitted t_R (t_F)."""

MAX_NAN_RUN = 5
"""Longest run of consecutive non-finite strokes left out of the fit, samples; longer: refused."""

MAX_SAMPLES = 2_000_000
"""Most samples one fit takes (about 30 MB for each simulated parameter set at a time)."""

STEP = 1e-3
"""Finite-difference step of the Jacobian, in log parameter (0.1 %)."""

TOLERANCE = 1e-8
"""
The least-squares fit stops when the cost, the step or the gradient changes by
less than this (relative; scipy.optimize.least_squares's ftol, xtol, gtol):
far below the standard errors, yet no iterations spent on a flat cost.
"""

GRIDS = (
    (10.0 ** np.linspace(-0.3, 0.3, 7), 10.0 ** np.linspace(-1.5, 1.5, 13)),
    (10.0 ** np.linspace(-0.12, 0.12, 9), 10.0 ** np.linspace(-0.25, 0.25, 5)),
)
"""
The start grids, coarse then fine about the coarse one's best: factors on
the strain-scale parameter (relative_permittivity, load_mass) and on the
time-scale parameter (viscosity, eta).
"""

GRID_SAMPLES = 2000
"""About the samples the start grid simulates: every k-th, and every voltage change."""

# The model depends on the continuous parameters through eps_r / M, eta mu / M
# and stiffness / M (hasel_ros.model.dynamics), and on the circuit's own: rows
# are their logarithms' dependence on each parameter's.
_IDENTIFIABLE = {'relative_permittivity': (1, 0, 0, 0, 0, 0), 'load_mass': (-1, -1, -1, 0, 0, 0),
                 'viscosity': (0, 1, 0, 0, 0, 0), 'eta': (0, 1, 0, 0, 0, 0),
                 'stiffness': (0, 0, 1, 0, 0, 0), 'series_resistance': (0, 0, 0, 1, 0, 0),
                 'current_limit': (0, 0, 0, 0, 1, 0), 'leakage_resistance': (0, 0, 0, 0, 0, 1)}


def separating_recording(pair):
    """Return the recording that would tell the two names of ``pair`` apart, in words."""
    a, b = pair
    for first, second, text in SEPARATING:
        if (a in first and b in second) or (b in first and a in second):
            return text
    return OTHER_RECORDING


class IdentificationError(ValueError):
    """A recording or a choice of parameters that cannot be fitted (why, in the message)."""


@dataclass(frozen=True)
class Identification:
    """The result of identify(); SI units, shares of the measured stroke range."""

    actuator: object
    """The fitted hasel_ros.model.actuator.Actuator (one pouch)."""

    units_in_series: int
    """Pouches in the stack (fitted, or as given)."""

    fitted: dict
    """Fitted name -> value (SI units)."""

    standard_error: dict
    """Fitted name -> standard error, SI units (None for units_in_series; inf if unidentified)."""

    correlation: dict
    """(name, name) -> correlation of the two fitted values (log space), each pair once."""

    rms_residual: float
    """RMS of model - measured stroke, share of the measured stroke range."""

    phase_rms: dict
    """Phase (PHASES) -> RMS residual there, share of the range (None: no sample)."""

    noise: float
    """Estimated sensor noise (standard deviation), share of the range."""

    misfit_phases: tuple
    """Phases whose systematic residual exceeds MISFIT_THRESHOLD (empty: a good fit)."""

    measured: dict
    """t_rise, t_fall (s), e_eq of the recording: means over its cycles (None: not measured)."""

    model: dict
    """
    The same of the fitted model: under the recorded voltage where the
    analysis measures it there, else its step response from rest to the
    recording's plateau voltage (None: the fitted model has none; see model_basis).
    """

    model_basis: dict
    """Key of ``model`` -> where its value comes from, or why there is none, in words."""

    initial_stroke: np.ndarray
    """The model's stroke before the fit, m (the stack)."""

    fitted_stroke: np.ndarray
    """The fitted model's stroke, m (the stack)."""

    evaluations: int
    """Model evaluations (simulated parameter sets) the fit took."""

    converged: bool = True
    """Whether the least-squares fit met its tolerances (False: its evaluations ran out)."""

    recordings: tuple = ()
    """Of a shared fit (identify_shared): one RecordingFit per recording; else empty."""

    @property
    def poor(self):
        """Whether some phase misfits (the model cannot follow the recording)."""
        return bool(self.misfit_phases)

    @property
    def verdict(self):
        """'good', or 'poor: the model cannot follow the <phases>' (doc/identify.md)."""
        if not self.poor:
            return 'good'
        return 'poor: the model cannot follow the ' + ', '.join(self.misfit_phases)

    @property
    def unidentifiable(self):
        """
        Pairs of fitted names the recording cannot tell apart, a list.

        Those whose |correlation| reaches CORRELATION_LIMIT (or is NaN: a
        singular Jacobian), whatever their standard errors say.
        """
        return [pair for pair, value in self.correlation.items()
                if not abs(value) < CORRELATION_LIMIT]

    def as_dict(self):
        """Return the JSON contract of ``identify --json`` (doc/identify.md)."""
        result = {'fitted': dict(self.fitted), 'standard_error': dict(self.standard_error),
                  'correlation': {f'{a} {b}': value
                                  for (a, b), value in self.correlation.items()},
                  'unidentifiable': [list(pair) for pair in self.unidentifiable],
                  'separated_by': {f'{a} {b}': separating_recording((a, b))
                                   for a, b in self.unidentifiable},
                  'rms_residual': self.rms_residual, 'phase_rms': dict(self.phase_rms),
                  'noise': self.noise, 'misfit_phases': list(self.misfit_phases),
                  'poor': self.poor, 'verdict': self.verdict, 'converged': self.converged,
                  'measured': dict(self.measured),
                  'model': dict(self.model), 'model_basis': dict(self.model_basis)}
        if self.recordings:
            result['recordings'] = [fit.as_dict() for fit in self.recordings]
        return result


@dataclass(frozen=True)
class RecordingFit:
    """One recording of a shared fit: its residuals and times under the shared parameters."""

    file: str
    """The recording's name (its path, as given)."""

    rms_residual: float
    """RMS of model - measured stroke, share of this recording's stroke range."""

    phase_rms: dict
    """Phase -> RMS residual there, share of the range (None: no sample)."""

    noise: float
    """Estimated sensor noise, share of the range."""

    misfit_phases: tuple
    """Phases of this recording whose systematic residual exceeds MISFIT_THRESHOLD."""

    measured: dict
    """t_rise, t_fall (s), e_eq of the recording (None: not measured)."""

    model: dict
    """The same of the fitted model (see model_basis)."""

    model_basis: dict
    """Key of ``model`` -> where its value comes from, in words."""

    fitted_stroke: np.ndarray
    """The fitted model's stroke (as the sensor reports it), m."""

    def as_dict(self):
        """Return this recording's entry of ``recordings`` in ``identify --json``."""
        return {'file': self.file, 'rms_residual': self.rms_residual,
                'phase_rms': dict(self.phase_rms), 'noise': self.noise,
                'misfit_phases': list(self.misfit_phases), 'measured': dict(self.measured),
                'model': dict(self.model), 'model_basis': dict(self.model_basis)}


def check_fit_names(names, actuator=None):
    """
    Return ``names`` as a tuple if they can be fitted together; else IdentificationError.

    Refused: names that are not parameters of the model, fixed ones, repeats,
    and sets the model cannot tell apart (it sees eps_r / M and eta mu / M,
    and stiffness / M where ``actuator`` has a stiffness or it is fitted).
    """
    names = tuple(names)
    if not names:
        raise IdentificationError('--fit needs at least one parameter; choose from '
                                  + ', '.join(FITTABLE))
    for name in names:
        if name not in FITTABLE:
            kind = ('is fixed in the fit (geometry, gravity, amplitude)'
                    if name in ACTUATOR_SETTINGS else 'is not a parameter of the model')
            raise IdentificationError(f'--fit {name}: {kind}; choose from '
                                      + ', '.join(FITTABLE))
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise IdentificationError('--fit names ' + ', '.join(repeated) + ' more than once')
    continuous = [name for name in names if name in _IDENTIFIABLE]
    matrix = np.array([_IDENTIFIABLE[name] for name in continuous], dtype=float).reshape(-1, 6)
    if 'stiffness' not in names and not (actuator is not None and actuator.stiffness > 0.0):
        matrix[:, 2] = 0.0      # no spring: load_mass acts through eps_r / M, eta mu / M only
    if 'liquid_layer' in names and 'relative_permittivity' in names:
        raise IdentificationError(
            'cannot fit relative_permittivity and liquid_layer together: the zipped films '
            'pull with eps_r / (h + d eps_r / (2 eps_liquid)) only, so their fits are not '
            "unique; fix relative_permittivity at the film's value and fit liquid_layer")
    if np.linalg.matrix_rank(matrix) < len(continuous):
        raise IdentificationError(
            'cannot fit ' + ', '.join(continuous) + ' together: the model depends on them '
            'only through eps_r / load_mass and eta * viscosity / load_mass, so their fits '
            'are not unique; fit at most one of viscosity and eta, and load_mass with at '
            'most one other of them')
    return names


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


class _Recording:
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
        return _Recording(self.times[keep], self.voltages[keep], self.strokes[keep],
                          self.usable[keep], self.weight)


class _Problem:
    """
    The residual of one choice of fitted names and units, with evaluation counting.

    Over one recording or several (``recordings``: _Recording), their residuals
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
        return cls(base, names, units, [_Recording(times, voltages, strokes, usable)])

    def thinned(self, samples):
        """Return the problem on every k-th sample (about ``samples`` each) and every edge."""
        return _Problem(self.base, self.names, self.units,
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


def _plateau(actuator, voltages, strokes, usable, units):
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


def _scale_step(actuator, name, ratio):
    """Return the step in log ``name`` (of _STATIC) that multiplies phi by ``ratio``."""
    if name == 'load_mass':
        return -math.log(ratio)
    if name == 'relative_permittivity':
        return math.log(ratio)
    thickness = actuator.effective_thickness / ratio - actuator.film_thickness
    if thickness <= 0.0:
        return 0.0
    layer = thickness * 2.0 * LIQUID_PERMITTIVITY / actuator.relative_permittivity
    return math.log(layer / actuator.liquid_layer)


def _grid_points(problem, x, axes):
    """
    Return every combination of the axes' steps added to ``x``; ``axes``: [(index, factors)].

    Factors multiply a log-space name; a LINEAR name's axis gives shares of the range to add.
    """
    points = np.tile(x, (1, 1))
    for index, factors in axes:
        steps = factors if problem.names[index] in LINEAR else np.log(factors)
        points = np.repeat(points, len(factors), axis=0)
        points[:, index] += np.tile(steps, len(points) // len(factors))
    return np.unique(np.array([problem.clip(p) for p in points]), axis=0)


EXTENSION_FACTORS = 10.0 ** np.linspace(-1.5, 1.5, 7)
"""The start grid's factors on each fitted extension, one at a time, after the coarse grid."""

OFFSET_STEPS = np.linspace(-0.05, 0.05, 5)
"""The start grid's steps on a fitted stroke offset, shares of the stroke range."""


def _offset_start(problem, strokes):
    """Return the stroke before the first voltage-on (m): a fitted offset's start."""
    on, _ = cycle_analysis.CycleAnalyzer(problem.base).voltage_levels
    first = np.flatnonzero(np.abs(problem.voltages) >= on)
    before = problem.usable[:first[0]] if first.size else problem.usable[:0]
    return float(np.median(strokes[:first[0]][before])) if before.any() else 0.0

RISE_SHARE = 0.3
"""A fitted charging starts with its time (RC, C V / current_limit) this share of the rise."""

ELASTIC_SHARE = 0.2
"""A fitted stiffness starts with its force at the plateau this share of the load's weight."""

RETENTION = 30.0
"""A fitted leakage starts with its time (R_leak C) this many times the recording's length."""

LIQUID_SHARE = 1.0
"""A fitted liquid layer starts this share of the film's thickness."""

CHAIN_SHARES = {'sensor_window': 1.0, 'sensor_time_constant': 0.2, 'sensor_delay': 0.05}
"""A fitted sensor term starts at this share of the measured rise time (the average: all of it)."""


def _extension_start(problem, name, strain, voltage, strokes):
    """
    Return the start of extension ``name``, SI units.

    Its given value if on, else from the recording: the measured rise time,
    the plateau and the pouches' capacitance there.
    """
    base, units = problem.base, problem.units
    if getattr(base, name) > 0.0:
        return getattr(base, name)
    if name == 'liquid_layer':
        return LIQUID_SHARE * base.film_thickness
    strain = strain if strain is not None and 0.0 < strain < geometry.MAX_STRAIN else \
        base.equilibrium_strain()
    voltage = voltage or base.amplitude
    stack = units * charging.pouch_capacitance(base, geometry.alpha_at_strain(strain))
    if name == 'stiffness':
        return ELASTIC_SHARE * base.load_mass * base.gravity / (units * strain * base.rest_length)
    if name == 'leakage_resistance':
        return RETENTION * float(np.ptp(problem.times)) / stack
    analyzed = _cycle_means(cycle_analysis.analyze(base, problem.times, problem.voltages,
                                                   strokes, rest_length=units * base.rest_length))
    rise = analyzed['t_rise'] or base.tau_inertial * (1.0 + 24.0 * base.eta * base.tau_ratio)
    if name in CHAIN_SHARES:
        return CHAIN_SHARES[name] * rise
    if name == 'series_resistance':
        return RISE_SHARE * rise / stack
    return stack * voltage / (RISE_SHARE * rise)


def _start(problem, strokes):
    """
    Return the log parameters to start from.

    Fitted extensions start from the recording (_extension_start); the
    strain scale (relative_permittivity or load_mass) is set from the
    plateau; then the best point of a grid over it and the time scale
    (viscosity or eta), simulated in one batch on a thinned copy of the
    recording (a ringing response fits only within a few per cent of its
    strain scale, so a local fit needs a start that close), then of a grid
    over each extension in turn, then of the fine grid.  Of a shared fit, on
    its first recording only: the grid costs as the simulated time does.
    """
    base, names = problem.base, problem.names
    strain, voltage = _plateau(base, problem.voltages, strokes, problem.usable, problem.units)
    x = np.array([problem.coordinate(name, _offset_start(problem, strokes))
                  if name in LINEAR else math.log(
                      _extension_start(problem, name, strain, voltage, strokes)
                      if name in EXTENSION_BOUNDS else getattr(base, name))
                  for name in names], dtype=float)
    scale = [names.index(n) for n in _STATIC if n in names]
    timescale = [names.index(n) for n in ('viscosity', 'eta') if n in names]
    x = problem.clip(x)
    if scale and strain is not None and 0.0 < strain < geometry.MAX_STRAIN:
        start = PouchStack(problem.actuator(x), problem.units).model_pouch
        wanted = geometry.phi_for_strain(strain, start.elastic_ratio)
        now = start.phi(start.settled_voltage(voltage))
        if wanted > 0.0 and now > 0.0:
            x[scale[0]] += _scale_step(start, names[scale[0]], wanted / now)
    x = problem.clip(x)
    coarse = _Problem(base, names, problem.units, [problem.recordings[0].thinned(GRID_SAMPLES)])
    extensions = [[(i, EXTENSION_FACTORS)] for i, name in enumerate(names)
                  if name in EXTENSION_BOUNDS]
    extensions += [[(i, OFFSET_STEPS)] for i, name in enumerate(names) if name in LINEAR]
    for number, (strain_factors, time_factors) in enumerate(GRIDS):
        grids = [[(i, strain_factors) for i in scale[:1]]
                 + [(i, time_factors) for i in timescale[:1]]]
        for axes in grids + (extensions if number == 0 else []):
            points = _grid_points(problem, x, axes)
            if len(points) > 1:
                costs = np.sum(coarse.residuals_of(coarse.strokes(points)) ** 2, axis=1)
                x = points[int(np.argmin(costs))]
    problem.evaluations += coarse.evaluations
    return x


def _fit(problem, strokes):
    """Fit one choice of units: return (x, residuals, jacobian or None)."""
    if not problem.names:
        return np.empty(0), problem.residuals(np.empty(0)), None
    result = least_squares(problem.residuals, _start(problem, strokes), jac=problem.jacobian,
                           bounds=(problem.lower, problem.upper), method='trf',
                           x_scale=1.0, xtol=TOLERANCE, ftol=TOLERANCE, gtol=TOLERANCE,
                           max_nfev=100)
    problem.converged = result.status > 0       # 0: the evaluations ran out first
    return result.x, problem.residuals(result.x), result.jac


def _standard_errors(problem, x, residuals, jac):
    """
    Return (standard errors SI units, correlations) from cov = s^2 (J^T J)^-1 in log space.

    Delta-method errors; the correlations of each pair of names (NaN: the
    Jacobian is singular, the errors inf).
    """
    names = problem.names
    if jac is None:
        return {}, {}
    dof = max(residuals.size - len(names), 1)
    variance = float(residuals @ residuals) / dof
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    try:
        covariance = variance * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return {name: math.inf for name in names}, {pair: math.nan for pair in pairs}
    spread = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    errors = {name: float((problem.scale if name in LINEAR else math.exp(value)) * spread[i])
              for i, (name, value) in enumerate(zip(names, x))}
    with np.errstate(invalid='ignore', divide='ignore'):
        correlation = covariance / np.outer(spread, spread)
    return errors, {(a, b): float(correlation[names.index(a), names.index(b)])
                    for a, b in pairs}


def noise_level(strokes, usable):
    """Estimate the sensor noise of ``strokes`` (m) from robust second differences, m."""
    values = strokes[usable]
    if values.size < 5:
        return 0.0
    second = np.diff(values, 2)
    spread = np.median(np.abs(second - np.median(second)))
    return float(1.4826 * spread / math.sqrt(6.0))


def _cycle_means(analyzer):
    """Mean t_rise, t_fall (s) and e_eq over the analysed cycles (None where none)."""
    result = {}
    for key in ('t_rise', 't_fall', 'e_eq'):
        values = [getattr(c, key) for c in analyzer.cycles if getattr(c, key) is not None]
        result[key] = float(np.mean(values)) if values else None
    return result


UNDER_RECORDING = 'the model under the recorded voltage'
"""The model_basis of a value measured, as the recording's, on the model driven by its voltage."""

_UNMEASURED = {
    STATUS_NOT_SETTLED: 'its strain still drifted when the voltage turned off',
    STATUS_NO_CONTRACTION: 'it did not contract',
    STATUS_BELOW_ZIPPING: 'the voltage is below the zipping threshold',
    STATUS_NO_FALL: 'it did not fall to 0.1 e_eq before the next voltage-on',
    STATUS_TOO_LONG: 'the on-phase has more samples than the analysis takes',
    STATUS_INCOMPLETE: 'the recording ends before the cycle does',
}
"""Why the analysis of a cycle with that status gives no t_R, t_F or e_eq."""


def _why_unmeasured(analyzer, key):
    """Return why no cycle of ``analyzer`` gives ``key``, in words."""
    if not analyzer.cycles:
        return 'the voltage never turns on and off again'
    first = analyzer.cycles[0]
    if first.status != STATUS_OK:
        return _UNMEASURED.get(first.status, first.status.replace('_', ' '))
    if key == 't_fall' and first.t_fall is None:
        return ('the recording ends before the strain falls to 0.1 e_eq'
                if first.t_off is not None else 'the voltage never turns off')
    return ', '.join(flag.replace('_', ' ') for flag in first.flags) or 'not measured'


def _model_times(fitted_actuator, under_recording, voltage, rest_length=None):
    """
    Return (t_rise, t_fall, e_eq of the fitted model, where each comes from).

    From the analysis of the model under the recorded voltage; what that
    does not measure, from the model's own step from rest to ``voltage`` (V,
    the recording's plateau; None: no plateau), as its sensor reports it
    over ``rest_length`` (m; None: the pouch's), or why it does not exist.
    """
    values = _cycle_means(under_recording)
    basis = {key: UNDER_RECORDING for key in values}
    missing = [key for key, value in values.items() if value is None]
    if not missing:
        return values, basis
    why = {key: _why_unmeasured(under_recording, key) for key in missing}
    step = None
    if voltage is None:
        reason = 'the recording has no voltage plateau to step to'
    else:
        try:
            step = prediction.predict(fitted_actuator, voltage, rest_length)
        except (prediction.OutsideModelRange, charging.CannotMove) as error:
            reason = str(error)
        else:
            reason = (f'the fitted model does not zip at {voltage:g} V (phi = {step.phi:.3g} '
                      f'<= {geometry.PHI_ZIPPING_THRESHOLD:.4f})')
    for key in missing:
        value = None if step is None else getattr(step, key)
        values[key] = value
        basis[key] = (f'none: {reason}' if value is None else
                      f'a step from rest to {voltage:g} V (under the recorded voltage, '
                      f'{why[key]})')
    return values, basis


def _phases(times, measured, model):
    """Return {phase: boolean mask} of the samples after voltage-on, on, and after voltage-off."""
    masks = {phase: np.zeros(times.size, dtype=bool) for phase in PHASES}
    for cycle, fitted in zip(measured.cycles, model.cycles):
        end = cycle.t_end if cycle.t_end is not None else times[-1]
        off = cycle.t_off if cycle.t_off is not None else end
        rise = [t for t in (cycle.t_rise, fitted.t_rise) if t is not None]
        span = PHASE_SPAN * max(rise) if rise else 0.25 * (off - cycle.t_on)
        on_phase = (times >= cycle.t_on) & (times < off)
        masks['rise'] |= on_phase & (times < cycle.t_on + span)
        masks['plateau'] |= on_phase & (times >= cycle.t_on + span)
        if cycle.t_off is not None:
            fall = [t for t in (cycle.t_fall, fitted.t_fall) if t is not None]
            span = PHASE_SPAN * max(fall) if fall else end - off
            masks['fall'] |= (times >= off) & (times < min(end, off + span))
    return masks


def _fit_units(actuator, names, units, recordings):
    """Fit the continuous names for ``units`` pouches: (problem, x, residuals, jac)."""
    problem = _Problem(actuator, [n for n in names if n in CONTINUOUS], units, recordings)
    return (problem, *_fit(problem, recordings[0].strokes))


def identify(actuator, times, voltages, strokes, fit=DEFAULT_FIT, units_in_series=1,
             rest_length=0.0):
    """
    Fit ``fit`` (names of FITTABLE) so the model, driven by ``voltages``, gives ``strokes``.

    ``actuator`` (hasel_ros.model.actuator.Actuator) is the start and holds the
    fixed parameters; times s, voltages V, strokes m (of the stack of
    ``units_in_series`` pouches as its sensor reports them, the model starting
    at rest at times[0]).  ``rest_length`` (m; 0: the stack's from the model)
    is what the reported strains divide by, as the observer's.  Returns an
    Identification; IdentificationError for a recording or a choice of
    names that cannot be fitted.
    """
    return _identify(actuator, [(times, voltages, strokes)], fit, units_in_series, rest_length)


def identify_shared(actuator, recordings, fit=DEFAULT_FIT, units_in_series=1, rest_length=0.0):
    """
    Fit one parameter set to several recordings of one actuator at once.

    ``recordings``: (name, times, voltages, strokes) each, with its own voltage
    history and rate (arguments as identify()'s).  Each recording's residual
    is in shares of its own stroke range and each counts alike, whatever its
    samples: the Identification's rms_residual is the root of the mean of
    their mean squares, its phases and times those of the first recording,
    and ``recordings`` one RecordingFit each.
    """
    recordings = list(recordings)
    if len(recordings) < 2:
        raise IdentificationError('a shared fit needs two recordings or more')
    result = _identify(actuator, [r[1:] for r in recordings], fit, units_in_series, rest_length)
    names = [r[0] for r in recordings]
    return replace(result, recordings=tuple(replace(fit, file=name)
                                            for fit, name in zip(result.recordings, names)))


def _identify(actuator, histories, fit, units_in_series, rest_length):
    """identify() over one or several (times, voltages, strokes) histories."""
    names = check_fit_names(fit, actuator)
    checked = [check_recording(actuator, *history) for history in histories]
    weight = 1.0
    recordings = []
    for times, voltages, strokes, usable in checked:
        if len(checked) > 1:
            total = sum(int(c[3].sum()) for c in checked)
            weight = math.sqrt(total / (len(checked) * int(usable.sum())))
        recordings.append(_Recording(times, voltages, strokes, usable, weight))
    units = UNITS_IN_SERIES.check('units_in_series', units_in_series)
    if 'units_in_series' in names:
        first = recordings[0]
        if not (set(_STATIC) & set(names)):
            strain, voltage = _plateau(actuator, first.voltages, first.strokes, first.usable, 1)
            if strain is not None and strain > 0.0:
                units = int(np.clip(round(strain / actuator.equilibrium_strain(voltage)),
                                    UNITS_IN_SERIES.low, UNITS_IN_SERIES.high))
        tried = _search_units(actuator, names, units, recordings)
    else:
        tried = [_fit_units(actuator, names, units, recordings)]
    problem, x, residuals, jac = min(tried, key=lambda fit: float(fit[2] @ fit[2]))
    result = _result(problem, x, residuals, jac, rest_length)
    evaluations = sum(fit[0].evaluations for fit in tried)
    if 'units_in_series' not in names:
        return replace(result, evaluations=evaluations)
    return replace(result, evaluations=evaluations,
                   fitted={**result.fitted, 'units_in_series': problem.units},
                   standard_error={**result.standard_error, 'units_in_series': None})


def _search_units(actuator, names, start, recordings):
    """Fit at ``start`` pouches, step to neighbouring integers while the cost falls; return all."""
    def cost(fit):
        return float(fit[2] @ fit[2])

    tried = {}

    def at(units):
        if units not in tried:
            tried[units] = _fit_units(actuator, names, units, recordings)
        return tried[units]

    best = start
    for direction in (1, -1):
        while UNITS_IN_SERIES.low <= best + direction <= UNITS_IN_SERIES.high and \
                cost(at(best + direction)) < cost(at(best)):
            best += direction
    return list(tried.values())


def _judge(problem, recording, fitted_actuator, fitted_stroke, rest_length):
    """
    Return the RecordingFit (file '') of the fitted model on ``recording``.

    Its RMS residual, per phase, the phases that misfit and the measured and
    fitted t_R, t_F and e_eq.
    """
    model_pouch = PouchStack(fitted_actuator, problem.units).model_pouch
    times, voltages, strokes, usable = (recording.times, recording.voltages, recording.strokes,
                                        recording.usable)
    measured = cycle_analysis.analyze(model_pouch, times, voltages, strokes,
                                      rest_length=rest_length)
    model = cycle_analysis.analyze(model_pouch, times, voltages, fitted_stroke,
                                   rest_length=rest_length)
    noise = noise_level(strokes, usable) / recording.scale
    full = np.zeros(times.size)
    full[usable] = (fitted_stroke[usable] - recording.measured) / recording.scale
    phase_rms, misfits = {}, []
    for phase, mask in _phases(times, measured, model).items():
        mask &= usable
        if not mask.any():
            phase_rms[phase] = None
            continue
        rms = float(np.sqrt(np.mean(full[mask] ** 2)))
        phase_rms[phase] = rms
        if math.sqrt(max(rms * rms - noise * noise, 0.0)) > MISFIT_THRESHOLD:
            misfits.append(phase)
    _, plateau_voltage = _plateau(fitted_actuator, voltages, strokes, usable, problem.units)
    model_values, model_basis = _model_times(model_pouch, model, plateau_voltage, rest_length)
    return RecordingFit(file='', rms_residual=float(np.sqrt(np.mean(full[usable] ** 2))),
                        phase_rms=phase_rms, noise=noise, misfit_phases=tuple(misfits),
                        measured=_cycle_means(measured), model=model_values,
                        model_basis=model_basis, fitted_stroke=fitted_stroke)


def _result(problem, x, residuals, jac, measured_rest_length):
    """Assemble the Identification of the fit at ``x``."""
    names = problem.names
    fitted_actuator = problem.actuator(x)
    rest_length = PouchStack(fitted_actuator, problem.units, measured_rest_length).rest_length
    fitted_strokes = [rows[0] for rows in problem.strokes([x])]
    initial_stroke = problem.stack_strokes([problem.base])[0][0]
    fitted = {name: problem.value(name, value) for name, value in zip(names, x)}
    errors, correlation = _standard_errors(problem, x, residuals, jac)
    judged = [_judge(problem, recording, fitted_actuator, stroke, rest_length)
              for recording, stroke in zip(problem.recordings, fitted_strokes)]
    first = judged[0]
    shared = len(judged) > 1
    misfits = tuple(phase for phase in PHASES if any(phase in j.misfit_phases for j in judged))
    return Identification(
        actuator=fitted_actuator, units_in_series=problem.units, fitted=fitted,
        standard_error=errors, correlation=correlation,
        rms_residual=float(np.sqrt(np.mean([j.rms_residual ** 2 for j in judged]))),
        phase_rms=first.phase_rms, noise=first.noise, misfit_phases=misfits,
        measured=first.measured, model=first.model, model_basis=first.model_basis,
        initial_stroke=initial_stroke, fitted_stroke=first.fitted_stroke,
        evaluations=problem.evaluations, converged=problem.converged,
        recordings=tuple(judged) if shared else ())


@dataclass(frozen=True)
class Validation:
    """The model, unfitted, on another recording: validate()'s result (SI units, shares)."""

    rms_residual: float
    """RMS of model - measured stroke, share of this recording's stroke range."""

    noise: float
    """Estimated sensor noise (standard deviation), share of the range."""

    measured: dict
    """t_rise, t_fall (s), e_eq of the recording: means over its cycles (None: not measured)."""

    model: dict
    """The same of the model under the recording's voltage (None: not measured)."""

    stroke: np.ndarray
    """The model's stroke, m (the stack)."""

    def as_dict(self):
        """Return the ``validation`` object of ``identify --json`` (doc/identify.md)."""
        return {'rms_residual': self.rms_residual, 'noise': self.noise,
                'measured': dict(self.measured), 'model': dict(self.model)}


def validate(actuator, times, voltages, strokes, units_in_series=1, rest_length=0.0):
    """
    Run ``actuator`` (a stack of ``units_in_series``), unfitted, on another recording.

    Arguments as identify()'s; returns a Validation (IdentificationError for a
    recording that identify() would refuse).
    """
    times, voltages, strokes, usable = check_recording(actuator, times, voltages, strokes)
    units = UNITS_IN_SERIES.check('units_in_series', units_in_series)
    problem = _Problem.of(actuator, [], units, times, voltages, strokes, usable)
    stroke = problem.strokes([np.empty(0)])[0][0]
    residuals = problem.residuals_of([stroke])
    model_pouch = PouchStack(actuator, units).model_pouch
    length = PouchStack(actuator, units, rest_length).rest_length
    analyzed = [_cycle_means(cycle_analysis.analyze(model_pouch, times, voltages, values,
                                                    rest_length=length))
                for values in (strokes, stroke)]
    return Validation(rms_residual=float(np.sqrt(np.mean(residuals ** 2))),
                      noise=noise_level(strokes, usable) / problem.scale,
                      measured=analyzed[0], model=analyzed[1], stroke=stroke)


def fitted_parameters(parameters, identification):
    """Return ``parameters`` (a parameter file's names and values) with the fitted values."""
    result = dict(parameters)
    result.update(identification.fitted)
    return result
