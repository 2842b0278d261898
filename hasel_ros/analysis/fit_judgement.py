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
The judgement of a fitted model on a recording: residuals per phase, the verdict, the times.

judge() gives a RecordingFit: the RMS residual, per phase (PHASES), the
phases whose systematic residual exceeds MISFIT_THRESHOLD, and the measured
and fitted t_R, t_F and e_eq with where each comes from (model_times).
"""

from dataclasses import dataclass
import math

import numpy as np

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
from hasel_ros.analysis.fit_problem import cycle_means, noise_level, plateau
from hasel_ros.model import charging, geometry, prediction
from hasel_ros.model.actuator import PouchStack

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


def model_times(fitted_actuator, under_recording, voltage, rest_length=None):
    """
    Return (t_rise, t_fall, e_eq of the fitted model, where each comes from).

    From the analysis of the model under the recorded voltage; what that
    does not measure, from the model's own step from rest to ``voltage`` (V,
    the recording's plateau; None: no plateau), as its sensor reports it
    over ``rest_length`` (m; None: the pouch's), or why it does not exist.
    """
    values = cycle_means(under_recording)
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


@dataclass(frozen=True)
class Judgement:
    """A fitted model on a recording: residuals, verdict and times (SI units, shares)."""

    rms_residual: float
    """RMS of model - measured stroke, share of the recording's stroke range."""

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

    def judgement_dict(self):
        """Return these fields as ``identify --json`` has them (doc/identify.md)."""
        return {'rms_residual': self.rms_residual, 'phase_rms': dict(self.phase_rms),
                'noise': self.noise, 'misfit_phases': list(self.misfit_phases),
                'measured': dict(self.measured), 'model': dict(self.model),
                'model_basis': dict(self.model_basis)}


@dataclass(frozen=True)
class RecordingFit(Judgement):
    """One recording of a shared fit: its Judgement under the shared parameters."""

    file: str = ''
    """The recording's name (its path, as given)."""

    fitted_stroke: np.ndarray = None
    """The fitted model's stroke (as the sensor reports it), m."""

    def as_dict(self):
        """Return this recording's entry of ``recordings`` in ``identify --json``."""
        return {'file': self.file, **self.judgement_dict()}


def judge(problem, recording, fitted_actuator, fitted_stroke, rest_length):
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
    _, plateau_voltage = plateau(fitted_actuator, voltages, strokes, usable, problem.units)
    model_values, model_basis = model_times(model_pouch, model, plateau_voltage, rest_length)
    return RecordingFit(file='', rms_residual=float(np.sqrt(np.mean(full[usable] ** 2))),
                        phase_rms=phase_rms, noise=noise, misfit_phases=tuple(misfits),
                        measured=cycle_means(measured), model=model_values,
                        model_basis=model_basis, fitted_stroke=fitted_stroke)
