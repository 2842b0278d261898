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
The capacitance map's calibration (gain, offset) from a recording with the monitored current.

fit_calibration runs SelfSensing with the identity calibration over the
recording and fits C_estimated = gain C_model(measured strain) + offset by
weighted least squares (doc/identify.md).  It takes one point per hold: the
sample at which the estimator first freezes the hold's charge, where

- the pouch voltage is the held one (the current has decayed: R times the
  monitor's noise no longer enters, as it does in every sample of a
  transient, 1 % of the voltage with a noise of 1 % of V / R);
- the charge is all integrated up to that sample, so the capacitance and the
  stroke of that sample belong together (later samples of the hold keep the
  frozen charge while a slow creep goes on, and the samples of one hold share
  one charge: they are one measurement, not many);
- a stroke sensor's lag behind the current monitor does not matter, as it
  does when the pouch moves;
- the charge has been integrated from a rest at 0 V, where it is 0 C: a rest
  at another voltage sets it from the map's rest capacitance, which is what
  is being calibrated, so the holds after such a rest are left out.

Each point is weighted by the estimator's standard error of its capacitance
(with the stroke's, through the map's slope); the standard errors of gain and
offset are the weighted fit's, scaled up by the residuals where they scatter
more than those errors say.  Holds at one voltage cannot tell the gain from
the offset: the holds must span MIN_SPAN of the map's capacitance range.
"""

from dataclasses import dataclass
import math

import numpy as np

from hasel_ros.sensing.capacitance_map import Calibration, CapacitanceMap
from hasel_ros.sensing.charge_estimator import ZERO_VOLTAGE
from hasel_ros.sensing.self_sensing import SelfSensing

MIN_HOLDS = 4
"""Fewest settled holds that the fit takes (two parameters, and two degrees of freedom)."""

MIN_SPAN = 0.1
"""Share of the map's capacitance range (rest to zipped) that the holds must span at least."""


@dataclass(frozen=True)
class CalibrationFit:
    """The fitted calibration, its standard errors, and the holds it was fitted to."""

    gain: float
    """Dimensionless."""

    offset: float
    """F."""

    gain_error: float
    """The gain's standard error."""

    offset_error: float
    """F, the offset's standard error."""

    samples: np.ndarray
    """Index in the recording of each hold's sample that the fit used."""

    capacitance: np.ndarray
    """F, the estimated capacitance at each of ``samples``."""

    capacitance_error: np.ndarray
    """F, its standard error (with the stroke's)."""

    strain: np.ndarray
    """The measured strain at each of ``samples`` (averaged over the estimator's block)."""

    rms_strain: float
    """RMS of strain from the fitted map less the measured strain, over the holds."""

    @property
    def calibration(self):
        """The fitted Calibration."""
        return Calibration(self.gain, self.offset)


def fit_calibration(stack, times, voltages, currents, strokes, full_scale=math.inf):
    """
    Return the CalibrationFit of a recording of ``stack`` (PouchStack; see the module).

    ``times`` (s), the ``voltages`` held from each sample on (V), the monitored
    ``currents`` (A) and the ``strokes`` of the joint (m), one per sample;
    ``full_scale`` (A) where the monitor saturates.  The sample period is the
    median interval.  ValueError without a charging model, without MIN_HOLDS
    settled holds, or without the strain range to separate gain and offset.
    """
    times, voltages, currents, strokes = (np.asarray(values, dtype=float) for values in (
        times, voltages, currents, strokes))
    if not times.shape == voltages.shape == currents.shape == strokes.shape:
        raise ValueError('times, voltages, currents and strokes must have one value a sample')
    period = float(np.median(np.diff(times))) if times.size > 1 else math.nan
    if not (math.isfinite(period) and period > 0.0):
        raise ValueError(f'the sample period (the median interval) is {period!r} s, not > 0')
    sensing = SelfSensing(stack, period, full_scale=full_scale, observer=False)
    samples, capacitance, error = _settled_holds(sensing, voltages, currents)
    block = sensing.estimator.block_samples
    strain = np.array([_mean(strokes[max(k - block + 1, 0):k + 1]) for k in samples])
    strain_error = np.array([_mean_error(strokes[max(k - block + 1, 0):k + 1])
                             for k in samples])
    known = np.isfinite(strain)
    samples, capacitance, error = samples[known], capacitance[known], error[known]
    strain = strain[known] / stack.rest_length
    identity = sensing.map
    _check_holds(identity, samples, strain)
    model = identity.capacitance(strain)
    error = np.hypot(error, identity.slope(strain) * strain_error[known] / stack.rest_length)
    (gain, offset), (gain_error, offset_error) = _fit_line(model, capacitance, error)
    if not gain > 0.0:
        raise ValueError(f'the fitted capacitance gain {gain:.3g} is not > 0: the recording does '
                         'not follow the map')
    fitted = CapacitanceMap(stack.pouch, stack.units_in_series, Calibration(gain, offset))
    rms = float(np.sqrt(np.mean((fitted.strain(capacitance) - strain) ** 2)))
    return CalibrationFit(gain, offset, gain_error, offset_error, samples, capacitance, error,
                          strain, rms)


def _settled_holds(sensing, voltages, currents):
    """Return (sample index, capacitance F, its error F) arrays: each hold's first frozen one."""
    estimator = sensing.estimator
    points, from_zero, taken, frozen = [], False, math.nan, False
    for index, (voltage, current) in enumerate(zip(voltages.tolist(), currents.tolist())):
        estimate = sensing.measure(current).estimate
        if estimator.anchored:
            from_zero, taken = abs(estimator.holding[0]) < ZERO_VOLTAGE, math.nan
        held = estimator.holding[0]
        if (estimator.frozen and not frozen and estimate.valid and from_zero
                and not abs(held - taken) <= ZERO_VOLTAGE):
            points.append((index, estimate.capacitance, estimate.capacitance_error))
            taken = held
        frozen = estimator.frozen
        if math.isfinite(voltage):
            sensing.drive(voltage)
        else:                   # the voltage is unknown: so is the charge, until a rest
            sensing.reset()
            frozen = False
    if not points:
        return np.zeros(0, dtype=int), np.zeros(0), np.zeros(0)
    index, capacitance, error = zip(*points)
    return np.array(index), np.array(capacitance), np.array(error)


def _check_holds(capacitance_map, samples, strain):
    """Raise ValueError with too few holds, or with too narrow a range of strains."""
    if samples.size < MIN_HOLDS:
        raise ValueError(
            f'{samples.size} settled hold(s) with a capacitance and a stroke, fewer than '
            f'{MIN_HOLDS}: the calibration needs holds above the zipping threshold, each after a '
            'rest at 0 V, long enough for the current to settle, after at least 1 s at rest '
            "(the monitor's offset)")
    model = capacitance_map.capacitance(strain)
    span = (model.max() - model.min()) / (capacitance_map.zipped - capacitance_map.rest)
    if span < MIN_SPAN:
        raise ValueError(
            f'the {samples.size} settled holds span strains {strain.min():.4g} to '
            f'{strain.max():.4g}, {span * 100:.2g} % of the capacitance range, less than '
            f'{MIN_SPAN * 100:g} %: gain and offset cannot be told apart; hold at several '
            'voltages (a staircase, each step from 0 V)')


def _fit_line(x, y, sigma):
    """Return ((slope, intercept), their standard errors) of y = slope x + intercept."""
    design = np.column_stack([x, np.ones_like(x)]) / sigma[:, None]
    solution, *_ = np.linalg.lstsq(design, y / sigma, rcond=None)
    residual = design @ solution - y / sigma
    birge = max(1.0, float(residual @ residual) / (x.size - 2))
    covariance = np.linalg.inv(design.T @ design) * birge
    return tuple(float(v) for v in solution), tuple(float(v) for v in
                                                    np.sqrt(np.diag(covariance)))


def _mean(values):
    """Return the mean of the finite ``values`` (NaN if none)."""
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else math.nan


def _mean_error(values):
    """Return the standard error of the mean of the finite ``values`` (0 for fewer than 2)."""
    finite = values[np.isfinite(values)]
    return float(finite.std(ddof=1) / math.sqrt(finite.size)) if finite.size > 1 else 0.0
