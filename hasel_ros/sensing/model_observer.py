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
A joint's strain from an unscented Kalman filter on its charged model (doc/self_sensing.md).

ModelObserver runs the identified model of the joint (hasel_ros.model:
the shell's angle alpha, its rate and the pouch's charge Q, charged through
the series resistance R, the electrostatic force under Q / C(alpha)) under
the voltage the amplifier holds, and corrects it by the monitored current
(A, the offset measured at rest taken off) sample by sample:

- the state (alpha rad, alpha' rad/s, Q / the zipped charge at the
  amplitude, then the logs of three factors on the model's terms: the
  electrostatic force, the viscosity and the capacitance C(alpha)).  The
  factors are random walks that take up what the identified model has
  wrong (a load or a permittivity is a factor on the force balance, a
  capacitance gain one on C); without them the model's own equilibrium
  would pull the estimate back to the model's e_eq at every hold, where
  the current (0 at any strain) cannot tell;
- the prediction: 2n + 1 sigma points of the unscented transform (the
  mean, and sqrt(n + SPREAD) standard deviations either side of it along
  each column of the covariance's root), each advanced over the sample by
  the model's own integrator (hasel_ros.model.integrator.advance_each,
  stops and all) under the held voltage, each with its factors; their
  weighted mean and spread are the prediction's;
- the process noise: white noise on alpha'' of RATE_NOISE x the span of
  alpha per rise time, per rise time; on Q of CHARGE_NOISE of the zipped
  charge per rise time; each factor's log walks its FACTOR_ERRORS over
  FACTOR_MEMORY rise times, its variance capped at their square (the
  prior: the force and the viscosity known to 20 %, the calibrated C to 5 %);
- the measurement: the joint's current at the sample, units x the pouch's
  (the circuit: (V - Q / C(alpha)) / R less the leak), with the variance of
  the monitor's noise measured at rest, the offset measured there taken off.
  The monitor's bandwidth is taken as unlimited.

The current's noise enters only through the gain, which weighs it against
the model's spread: the charge does not walk as the integrated current
does.  Where the model is off, the innovations move the state (and the factors)
towards what the current says.
"""

import math

import numpy as np

from hasel_ros.model import geometry, integrator
from hasel_ros.model.kernels import (
    CONTACT_HIGH,
    CONTACT_LOW,
    CONTACT_NONE,
    PARAM_ELECTROSTATIC,
    PARAM_FRINGE_CAPACITANCE,
    PARAM_VISCOUS,
    PARAM_ZIPPED_CAPACITANCE,
    STATE_ALPHA,
    STATE_CHARGE,
    STATE_CONTACT,
    STATE_CURRENT,
    STATE_RATE,
    STATE_STEP,
    STATE_TIME,
)
from hasel_ros.sensing.charge_estimator import Estimate

RATE_NOISE = 0.01
"""Spread of alpha' per rise time, share of alpha's span per rise time (the mechanics' error)."""

CHARGE_NOISE = 0.001
"""Spread of Q per rise time, share of the zipped charge (the circuit's error)."""

FACTORS = ((PARAM_ELECTROSTATIC,), (PARAM_VISCOUS,),
           (PARAM_ZIPPED_CAPACITANCE, PARAM_FRINGE_CAPACITANCE))
"""The model's parameters that the state's factors multiply: the force, the viscosity, C."""

FACTOR_ERRORS = (0.2, 0.2, 0.05)
"""
Standard deviation of each factor's log, the prior: the force balance and the
viscosity known to ~20 %, the capacitance to ~5 % (the map is calibrated).
"""

FACTOR_MEMORY = 3000.0
"""Rise times over which a factor walks its FACTOR_ERRORS."""

GATE = 6.0
"""Standard deviations of the predicted current beyond which a sample corrects nothing."""

SPREAD = 1.0
"""kappa of the unscented transform: the centre's weight is kappa / (n + kappa)."""

RTOL = 1e-5
"""Relative tolerance of the sigma points' integration."""

_ALPHA, _RATE, _CHARGE, _FACTORS = 0, 1, 2, 3
_SIZE = _FACTORS + len(FACTORS)


class ModelObserver:
    """One joint's strain from its model, corrected by its monitored current (see the module)."""

    def __init__(self, stack, period, rise_time, gain=1.0):
        """
        ``stack``: the joint's identified model (PouchStack, charging); ``period``: s.

        ``rise_time`` (s): the model's t_R, the time scale of the process
        noise; ``gain``: the capacitance map's calibration gain (the
        monitored capacitance is gain x the model's).
        """
        model = stack.model_pouch
        if not model.charging:
            raise ValueError('the model observer needs series_resistance or current_limit > 0')
        if not (math.isfinite(rise_time) and rise_time > 0.0):
            raise ValueError(f'rise_time must be finite and > 0, got {rise_time!r} s')
        self.period = float(period)
        self.units = float(stack.units_in_series)
        params = integrator.parameters(model, RTOL)
        params[PARAM_ZIPPED_CAPACITANCE] *= gain
        params[PARAM_FRINGE_CAPACITANCE] *= gain
        self._params = params
        self._factored = [params[list(indices)] for indices in FACTORS]
        self._charge_scale = model.zipped_capacitance * gain * model.amplitude
        self._first_step = 1e-3 * model.tau_inertial
        span = geometry.ALPHA_ZIPPED - geometry.ALPHA_UNZIPPED
        self._prior = np.zeros(_SIZE)
        self._prior[_FACTORS:] = np.array(FACTOR_ERRORS) ** 2
        self._noise_rate = self._prior / (FACTOR_MEMORY * rise_time)
        self._noise_rate[:_FACTORS] = (np.array([0.0, RATE_NOISE * span / rise_time,
                                                 CHARGE_NOISE]) ** 2 / rise_time)
        count = 2 * _SIZE + 1
        self._weights = np.full(count, 0.5 / (_SIZE + SPREAD))
        self._weights[0] = SPREAD / (_SIZE + SPREAD)
        self.rejected = 0
        """Samples whose current departed from the prediction by more than GATE."""
        self.departure = math.nan
        """The last sample's |innovation| in standard deviations of its prediction."""
        self._states = np.array([integrator.rest_state(self._first_step) for _ in range(count)])
        self._sigma_params = np.tile(params, (count, 1))
        self.reset()

    def reset(self):
        """Put the state at rest (unzipped, uncharged); the factors keep what they have learnt."""
        mean, covariance = np.zeros(_SIZE), np.diag(self._prior)
        if hasattr(self, 'mean'):
            mean[_FACTORS:] = self.mean[_FACTORS:]
            covariance[_FACTORS:, _FACTORS:] = self.covariance[_FACTORS:, _FACTORS:]
        mean[_ALPHA] = geometry.ALPHA_UNZIPPED
        self.mean = mean
        """The state: alpha rad, alpha' rad/s, Q / the zipped charge at the amplitude, the logs."""
        self.covariance = covariance
        """The state's covariance."""
        self._voltage = 0.0
        self._states[:, STATE_STEP] = self._first_step

    def drive(self, voltage):
        """Note the voltage, V, the amplifier holds from the sample just measured on."""
        self._voltage = float(voltage)

    def measure(self, current, offset, noise, interval=None, quiet=False):
        """
        Predict over the ``interval`` (s, default: the period) to this sample; correct it.

        ``current``: the monitored current, A (NaN: none, then no correction);
        ``offset`` and ``noise``: the monitor's offset and standard deviation, A
        (NaN noise: not measured yet, no correction).  A current more than
        GATE standard deviations of its prediction away (a broken monitor, a
        short) corrects nothing and counts in ``rejected``; ``departure`` is
        this sample's distance in them (NaN: no correction).  ``quiet``: a
        quiet hold (the charge estimator's frozen one), where nothing moves:
        no process noise, so the state does not walk along what the current
        cannot see.  Return the Estimate.
        """
        interval = self.period if interval is None else float(interval)
        points = self._sigma_points()
        currents = self._advance(points, interval)
        mean = self._weights @ points
        spread = points - mean
        covariance = (spread.T * self._weights) @ spread
        if not quiet:
            covariance += np.diag(self._noise_rate * interval)
        self.departure = math.nan
        if math.isfinite(current) and math.isfinite(noise):
            predicted = self._weights @ currents
            deviation = currents - predicted
            variance = self._weights @ (deviation * deviation) + noise * noise
            innovation = current - offset - predicted
            self.departure = abs(innovation) / math.sqrt(variance)
            if self.departure <= GATE:
                gain = (spread.T * self._weights) @ deviation / variance
                mean = mean + gain * innovation
                covariance = covariance - np.outer(gain, gain) * variance
            else:
                self.rejected += 1
        self.mean, self.covariance = self._bounded(mean, covariance)
        return self.estimate()

    def _sigma_points(self):
        """Return the 2n + 1 sigma points of the state's mean and covariance, rows."""
        root = _root((_SIZE + SPREAD) * self.covariance)
        return np.vstack([self.mean, self.mean + root.T, self.mean - root.T])

    def _advance(self, points, interval):
        """Advance each sigma point in place over ``interval`` s; return the joint's current, A."""
        states, params = self._states, self._sigma_params
        alpha = np.clip(points[:, _ALPHA], geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED)
        rate = points[:, _RATE]
        low = (alpha == geometry.ALPHA_UNZIPPED) & (rate <= 0.0)
        high = (alpha == geometry.ALPHA_ZIPPED) & (rate >= 0.0)
        states[:, STATE_TIME] = 0.0
        states[:, STATE_ALPHA] = alpha
        states[:, STATE_RATE] = np.where(low | high, 0.0, rate)
        states[:, STATE_CONTACT] = np.where(low, CONTACT_LOW, np.where(high, CONTACT_HIGH,
                                                                       CONTACT_NONE))
        states[:, STATE_CHARGE] = points[:, _CHARGE] * self._charge_scale
        factors = np.exp(points[:, _FACTORS:])
        for column, (indices, nominal) in enumerate(zip(FACTORS, self._factored)):
            params[:, indices] = factors[:, column, None] * nominal
        if integrator.advance_each(states, params, interval, np.full(len(states), self._voltage)):
            raise ArithmeticError('the model observer could not advance its model')
        points[:, _ALPHA], points[:, _RATE] = states[:, STATE_ALPHA], states[:, STATE_RATE]
        points[:, _CHARGE] = states[:, STATE_CHARGE] / self._charge_scale
        return self.units * states[:, STATE_CURRENT]

    def _bounded(self, mean, covariance):
        """Return the mean within the stops and the covariance symmetric, s's capped."""
        if mean[_ALPHA] <= geometry.ALPHA_UNZIPPED:
            mean[_ALPHA], mean[_RATE] = geometry.ALPHA_UNZIPPED, max(mean[_RATE], 0.0)
        elif mean[_ALPHA] >= geometry.ALPHA_ZIPPED:
            mean[_ALPHA], mean[_RATE] = geometry.ALPHA_ZIPPED, min(mean[_RATE], 0.0)
        covariance = 0.5 * (covariance + covariance.T)
        for index in range(_FACTORS, _SIZE):
            excess = covariance[index, index] / self._prior[index]
            if excess > 1.0:
                covariance[index, :] /= math.sqrt(excess)
                covariance[:, index] /= math.sqrt(excess)
        return mean, covariance

    @property
    def strain(self):
        """The estimated strain (dimensionless) and its standard error."""
        alpha = self.mean[_ALPHA]
        strain = _strain(alpha)
        step = 1e-6
        slope = (_strain(min(alpha + step, geometry.ALPHA_ZIPPED))
                 - _strain(max(alpha - step, geometry.ALPHA_UNZIPPED))) / (2.0 * step)
        return strain, abs(slope) * math.sqrt(max(self.covariance[_ALPHA, _ALPHA], 0.0))

    @property
    def factors(self):
        """The estimated factors on the model's force, viscosity and C (1: the model's)."""
        return np.exp(self.mean[_FACTORS:])

    def estimate(self):
        """Return the Estimate of the mean: the joint's charge C, pouch voltage V and C, F."""
        charge = self.units * self.mean[_CHARGE] * self._charge_scale
        alpha = self.mean[_ALPHA]
        capacitance = self.units * integrator.pouch_capacitance(alpha, self._params)
        return Estimate(charge, charge / capacitance, capacitance, math.nan)


def _strain(alpha):
    """Return the strain at ``alpha`` rad, 0 at rest."""
    return 0.0 if alpha <= geometry.ALPHA_UNZIPPED else float(geometry.strain(alpha))


def _root(matrix):
    """Return a square root L (L L^T = ``matrix``) of a covariance, jittered if need be."""
    try:
        return np.linalg.cholesky(matrix + 1e-18 * np.eye(len(matrix)))
    except np.linalg.LinAlgError:
        values, vectors = np.linalg.eigh(matrix)
        return vectors * np.sqrt(np.clip(values, 0.0, None))
