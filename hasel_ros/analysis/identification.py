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

Its parts: hasel_ros.analysis.fit_names (what can be fitted together, from
the model's terms), fit_problem (the residual), fit_start (the start) and
fit_judgement (the verdict of each recording); here the fit itself, its
standard errors and the results.
"""

from dataclasses import dataclass, replace
import math

import numpy as np
from scipy.optimize import least_squares

from hasel_ros.analysis import cycle_analysis
from hasel_ros.analysis.fit_judgement import (  # noqa: F401 (identification's surface)
    judge,
    Judgement,
    MISFIT_THRESHOLD,
    model_times,
    PHASES,
    RecordingFit,
    UNDER_RECORDING,
)
from hasel_ros.analysis.fit_names import (  # noqa: F401
    check_fit_names,
    CONTINUOUS,
    CORRELATION_LIMIT,
    DEFAULT_FIT,
    FITTABLE,
    IdentificationError,
    LINEAR,
    SEPARATING,
    separating_recording,
    STATIC,
)
from hasel_ros.analysis.fit_problem import (
    check_recording,
    cycle_means,
    noise_level,
    plateau,
    Problem,
    Recording,
)
from hasel_ros.analysis.fit_start import start_point, START_RULES  # noqa: F401
from hasel_ros.model.actuator import PouchStack, UNITS_IN_SERIES

TOLERANCE = 1e-8
"""
The least-squares fit stops when the cost, the step or the gradient changes by
less than this (relative; scipy.optimize.least_squares's ftol, xtol, gtol):
far below the standard errors, yet no iterations spent on a flat cost.
"""


@dataclass(frozen=True)
class Identification(Judgement):
    """
    The result of identify(); SI units, shares of the measured stroke range.

    Its Judgement (rms_residual ... model_basis) is the first recording's, its
    rms_residual and misfit_phases of a shared fit those of all recordings.
    """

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
                  **self.judgement_dict(), 'poor': self.poor, 'verdict': self.verdict,
                  'converged': self.converged}
        if self.recordings:
            result['recordings'] = [fit.as_dict() for fit in self.recordings]
        return result


def _fit(problem, strokes):
    """Fit one choice of units: return (x, residuals, jacobian or None)."""
    if not problem.names:
        return np.empty(0), problem.residuals(np.empty(0)), None
    result = least_squares(problem.residuals, start_point(problem, strokes), jac=problem.jacobian,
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


def _fit_units(actuator, names, units, recordings):
    """Fit the continuous names for ``units`` pouches: (problem, x, residuals, jac)."""
    problem = Problem(actuator, [n for n in names if n in CONTINUOUS], units, recordings)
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
        recordings.append(Recording(times, voltages, strokes, usable, weight))
    units = UNITS_IN_SERIES.check('units_in_series', units_in_series)
    if 'units_in_series' in names:
        first = recordings[0]
        if not (set(STATIC) & set(names)):
            strain, voltage = plateau(actuator, first.voltages, first.strokes, first.usable, 1)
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


def _result(problem, x, residuals, jac, measured_rest_length):
    """Assemble the Identification of the fit at ``x``."""
    names = problem.names
    fitted_actuator = problem.actuator(x)
    rest_length = PouchStack(fitted_actuator, problem.units, measured_rest_length).rest_length
    fitted_strokes = [rows[0] for rows in problem.strokes([x])]
    initial_stroke = problem.stack_strokes([problem.base])[0][0]
    fitted = {name: problem.value(name, value) for name, value in zip(names, x)}
    errors, correlation = _standard_errors(problem, x, residuals, jac)
    judged = [judge(problem, recording, fitted_actuator, stroke, rest_length)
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
    problem = Problem.of(actuator, [], units, times, voltages, strokes, usable)
    stroke = problem.strokes([np.empty(0)])[0][0]
    residuals = problem.residuals_of([stroke])
    model_pouch = PouchStack(actuator, units).model_pouch
    length = PouchStack(actuator, units, rest_length).rest_length
    analyzed = [cycle_means(cycle_analysis.analyze(model_pouch, times, voltages, values,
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
