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
The self-sensing probe: a small sinusoid on the drive, and the lock-in that demodulates it.

Probe is the sinusoid that the plant adds to a self-sensed joint's voltage
(sensing_probe_amplitude, sensing_probe_frequency), through the joint's
guard.  LockIn fits, over a sliding window of whole probe periods ending at each
sample, a quadratic trend plus a sinusoid at the probe's frequency to the
applied voltage and to the monitored current (least squares, the same
weights for both): the trend takes the monitor's offset and the drive's
slow current, the sinusoids' ratio is the circuit's admittance at the probe
frequency.  The amplifier holds each sample's voltage until the next
sample, and the monitor reads the current at the end of that interval, so
the admittance is the sampled one of a series R and a C with a leak R_l
across it (doc/self_sensing.md):

    W = I_{k+1} / V_k = (z - a - z b) / ((z - a) R),   z = exp(j 2 pi f T)

with a = exp(-T / tau), tau = C R R_l / (R + R_l), b = (1 - a) R_l / (R + R_l).
circuit_of() inverts it for R and C: in closed form without a leak, by
Newton's method from that with one.
"""

import math
from typing import NamedTuple

import numpy as np

MIN_PERIODS = 2.0
"""Probe periods per analysis window at least."""

MAX_FREQUENCY_SHARE = 0.25
"""The probe's frequency is at most this share of the sample rate."""

FIT_LIMIT = 4.0
"""Standard errors by which a window's residual may exceed the monitor's noise (a transient)."""

EVALUATED_AT = 0.5
"""
Where in the window the phasor is taken: a share of its half after the centre.

The fit's sinusoid has a phasor that changes linearly over the window (the
capacitance moving), so the phasor at any time of it is known: at the
centre (0) the estimate lags by half the window, at the last sample (1) it
does not lag but its standard error is twice the centre's.
"""

MODEL_SHARE = 1e-3
"""
The fit's own accuracy, a share of the current's amplitude: a window's residual
is compared with the monitor's noise or this, whichever is larger (a moving
capacitance is a phasor linear in time to about 1e-5 of it in a window of the
Fig. 3 fall; a monitor without noise would otherwise call that a transient).
"""

RESISTANCE_LIMIT = 4.0
"""Standard errors by which a window's R may depart from the known series resistance."""

NEWTON_STEPS = 8
"""Newton iterations of the inversion with a leak (it converges in 3 to 4)."""


class CircuitEstimate(NamedTuple):
    """What one window of the lock-in says (SI units)."""

    capacitance: float
    """F (NaN: no measurement; ``reason`` says why)."""

    resistance: float
    """Ohm, the series resistance (NaN: none)."""

    capacitance_error: float
    """F, the capacitance's standard error from the monitor's noise (NaN: unknown)."""

    reason: str = ''
    """Why there is no capacitance ('' when there is one)."""

    @property
    def valid(self):
        """Whether ``capacitance`` is a measurement."""
        return not self.reason


def probe_problem(amplitude, frequency, window, max_voltage, period):
    """
    Return why a probe is refused ('' if it is good).

    ``amplitude`` (V, 0 = off) at most a tenth of ``max_voltage`` (V);
    ``frequency`` (Hz) at most a quarter of the sample rate 1 / ``period``
    (s) and at least MIN_PERIODS periods per analysis ``window`` (s).
    """
    if not (math.isfinite(amplitude) and amplitude >= 0.0):
        return f'sensing_probe_amplitude must be finite and >= 0 V, got {amplitude!r}'
    if amplitude == 0.0:
        return ''
    if amplitude > 0.1 * max_voltage:
        return (f'sensing_probe_amplitude {amplitude:g} V is above a tenth of max_voltage '
                f'({0.1 * max_voltage:g} V)')
    rate = 1.0 / period
    if not (math.isfinite(frequency) and frequency > 0.0):
        return f'sensing_probe_frequency must be finite and > 0 Hz, got {frequency!r}'
    if frequency > MAX_FREQUENCY_SHARE * rate:
        return (f'sensing_probe_frequency {frequency:g} Hz is above a quarter of the sample '
                f'rate ({MAX_FREQUENCY_SHARE * rate:g} Hz)')
    if not (math.isfinite(window) and frequency * window >= MIN_PERIODS - 1e-9):
        return (f'sensing_probe_frequency {frequency:g} Hz gives {frequency * window:.3g} '
                f'periods per analysis window of {window:g} s, fewer than {MIN_PERIODS:g}')
    return ''


class Probe:
    """A sinusoid of ``amplitude`` V and ``frequency`` Hz, demodulated over ``window`` s."""

    def __init__(self, amplitude, frequency, window):
        """ValueError for an amplitude that is not > 0 or a window without 2 periods."""
        if not (math.isfinite(amplitude) and amplitude > 0.0):
            raise ValueError(f'the probe amplitude must be finite and > 0 V, got {amplitude!r}')
        if not (math.isfinite(frequency) and frequency > 0.0
                and frequency * window >= MIN_PERIODS - 1e-9):
            raise ValueError(f'the probe frequency {frequency!r} Hz needs {MIN_PERIODS:g} '
                             f'periods per analysis window ({window!r} s)')
        self.amplitude, self.frequency, self.window = (float(amplitude), float(frequency),
                                                       float(window))

    def voltage(self, time):
        """Return the probe's voltage at ``time`` s (a float or an array), V."""
        return self.amplitude * np.sin(2.0 * math.pi * self.frequency * time)


def sampled_admittance(resistance, capacitance, leakage, frequency, period):
    """Return W = I_{k+1} / V_k (S, complex) of the sampled series R-C-leak circuit."""
    parallel = resistance if math.isinf(leakage) else resistance * leakage / (resistance
                                                                             + leakage)
    share = 1.0 if math.isinf(leakage) else leakage / (resistance + leakage)
    a = math.exp(-period / (capacitance * parallel))
    b = (1.0 - a) * share
    z = complex(math.cos(2.0 * math.pi * frequency * period),
                math.sin(2.0 * math.pi * frequency * period))
    return (z - a - z * b) / ((z - a) * resistance)


def circuit_of(admittance, frequency, period, leakage=math.inf):
    """
    Return (R Ohm, C F) of a sampled admittance W (S, complex); NaNs if no circuit has it.

    ``leakage``: the known leak across C, Ohm (inf: none).
    """
    theta = 2.0 * math.pi * frequency * period
    z = complex(math.cos(theta), math.sin(theta))
    if admittance == 0.0 or not math.isfinite(abs(admittance)):
        return math.nan, math.nan
    q = (z - 1.0) / admittance          # = s z - R, s = R / a: linear in s and R
    s = q.imag / math.sin(theta)
    resistance = s * math.cos(theta) - q.real
    if not (resistance > 0.0 and s > resistance):
        return math.nan, math.nan
    capacitance = period / (resistance * math.log(s / resistance))
    if math.isinf(leakage):
        return resistance, capacitance
    for _ in range(NEWTON_STEPS):       # the leak: Newton on log R, log C from the leak-free one
        model = sampled_admittance(resistance, capacitance, leakage, frequency, period)
        h = 1e-6
        d_r = (sampled_admittance(resistance * (1 + h), capacitance, leakage, frequency,
                                  period) - model) / h
        d_c = (sampled_admittance(resistance, capacitance * (1 + h), leakage, frequency,
                                  period) - model) / h
        jacobian = np.array([[d_r.real, d_c.real], [d_r.imag, d_c.imag]])
        miss = admittance - model
        try:
            step = np.linalg.solve(jacobian, [miss.real, miss.imag])
        except np.linalg.LinAlgError:
            return math.nan, math.nan
        step = np.clip(step, -0.5, 0.5)
        resistance *= math.exp(step[0])
        capacitance *= math.exp(step[1])
    model = sampled_admittance(resistance, capacitance, leakage, frequency, period)
    if not abs(model - admittance) <= 1e-9 * abs(admittance):
        return math.nan, math.nan
    return resistance, capacitance


def capacitance_at(admittance, frequency, period, resistance, leakage=math.inf):
    """
    Return C (F) of a sampled admittance W (S, complex) behind a known ``resistance`` (Ohm).

    The least-squares C: without a leak (z - 1) / W + R = s z, s = R / a, in
    closed form; with one (``leakage``, Ohm) Gauss-Newton on log C from that.
    NaN if no capacitance has it.
    """
    theta = 2.0 * math.pi * frequency * period
    z = complex(math.cos(theta), math.sin(theta))
    if admittance == 0.0 or not math.isfinite(abs(admittance)):
        return math.nan
    s = ((z - 1.0) / admittance + resistance) * z.conjugate()
    if not s.real > resistance:
        return math.nan
    capacitance = period / (resistance * math.log(s.real / resistance))
    if math.isinf(leakage):
        return capacitance
    for _ in range(NEWTON_STEPS):
        model = sampled_admittance(resistance, capacitance, leakage, frequency, period)
        slope = (sampled_admittance(resistance, capacitance * (1 + 1e-6), leakage, frequency,
                                    period) - model) / 1e-6
        miss = admittance - model
        step = (slope.conjugate() * miss).real / abs(slope) ** 2
        capacitance *= math.exp(min(max(step, -0.5), 0.5))
    return capacitance


class LockIn:
    """The applied voltage's and the monitored current's phasors at the probe frequency."""

    def __init__(self, frequency, window, period, bandwidth=0.0):
        """
        ``frequency`` (Hz), analysis ``window`` (s), sample ``period`` (s).

        ValueError unless the frequency is at most a quarter of the sample
        rate and the window holds at least MIN_PERIODS of its periods.  The
        window is rounded to the nearest whole number of probe periods.  The
        current monitor's first-order ``bandwidth`` (Hz, 0: none;
        hasel_ros.hardware.sensor.CurrentMonitor) is divided out of the
        current's phasor.
        """
        problem = probe_problem(1.0, frequency, window, math.inf, period)
        if problem:
            raise ValueError(problem)
        self.frequency, self.period = float(frequency), float(period)
        periods = max(MIN_PERIODS, round(frequency * window))
        self.samples = int(round(periods / (frequency * period)))
        """Samples per analysis window."""
        index = np.arange(self.samples)
        phase = 2.0 * math.pi * frequency * period * index
        trend = (index - 0.5 * (self.samples - 1)) / self.samples
        design = np.column_stack([np.ones(self.samples), trend, trend ** 2,
                                  np.cos(phase), np.sin(phase),
                                  trend * np.cos(phase), trend * np.sin(phase)])
        solution = np.linalg.pinv(design)
        self._fit = solution            # the fit's coefficients of a window x: solution @ x
        self._gram = design.T @ design  # x's fitted part's square: b . gram . b
        at = 0.5 * EVALUATED_AT * (self.samples - 1) / self.samples
        real, imaginary = solution[3] + at * solution[5], -(solution[4] + at * solution[6])
        self.weights = real + 1j * imaginary
        """Complex weights: the phasor of a window x is weights . x (oldest sample first)."""
        self.noise_covariance = np.array([[real @ real, real @ imaginary],
                                          [real @ imaginary, imaginary @ imaginary]])
        """Covariance of the phasor's real and imaginary parts per A^2 of white noise."""
        self.monitor_response = 1.0
        """The monitor's response at the probe frequency (complex; 1: unlimited bandwidth)."""
        if bandwidth > 0.0:
            share = 1.0 - math.exp(-2.0 * math.pi * bandwidth * period)
            delay = complex(math.cos(2.0 * math.pi * frequency * period),
                            -math.sin(2.0 * math.pi * frequency * period))
            self.monitor_response = share / (1.0 - (1.0 - share) * delay)
        self._voltages = np.zeros(2 * self.samples)
        self._currents = np.zeros(2 * self.samples)
        self.reset()

    def reset(self):
        """Forget the window."""
        self._next = 0
        self.filled = 0
        """Samples in the window (the phasors are known once it is full)."""

    def add(self, voltage, current):
        """Add the ``voltage`` (V) held over the interval that ends at the ``current`` (A)."""
        at = self._next
        self._voltages[at] = self._voltages[at + self.samples] = voltage
        self._currents[at] = self._currents[at + self.samples] = current
        self._next = (at + 1) % self.samples
        self.filled = min(self.filled + 1, self.samples)

    @property
    def lag(self):
        """S by which the estimate lags the window's last sample: the phasor's time in it."""
        return (1.0 - EVALUATED_AT) * 0.5 * (self.samples - 1) * self.period

    @property
    def full(self):
        """Whether the window holds a whole analysis window of samples."""
        return self.filled == self.samples

    def phasors(self):
        """Return the window's (voltage phasor V, current phasor A), the monitor's response out."""
        start = self._next
        window = slice(start, start + self.samples)
        return (complex(np.dot(self.weights, self._voltages[window])),
                complex(np.dot(self.weights, self._currents[window])) / self.monitor_response)

    def misfit(self, noise):
        """
        Return the window's current's misfit: its residual from the fit over the noise's.

        The residual's mean square over the degrees of freedom, less 1, in
        standard errors of that (0: as noisy as the monitor; NaN: noise unknown).
        """
        if not (math.isfinite(noise) and noise > 0.0):
            return math.nan
        window = self._currents[self._next:self._next + self.samples]
        coefficients = self._fit @ window
        residual = max(float(window @ window - coefficients @ self._gram @ coefficients), 0.0)
        freedom = self.samples - len(coefficients)
        return (residual / (freedom * noise * noise) - 1.0) / math.sqrt(2.0 / freedom)

    def estimate(self, noise, leakage=math.inf, resistance=None):
        """
        Return the CircuitEstimate of the window, the monitor's ``noise`` (A, std) given.

        ``leakage``: the known leak across the pouches, Ohm (inf: none);
        ``resistance``: the circuit's series resistance, Ohm (None: unknown).
        The window gives R and C both; with a known resistance that its R
        does not contradict (by more than RESISTANCE_LIMIT standard errors),
        the capacitance is the one at the known R, with the smaller standard
        error (where the pouch is flat R is poorly determined, and C
        insensitive to it).
        """
        if not self.full:
            return CircuitEstimate(math.nan, math.nan, math.nan,
                                   f'filling the analysis window: {self.filled} of '
                                   f'{self.samples} samples')
        voltage, current = self.phasors()
        if not abs(voltage) > 0.0:
            return CircuitEstimate(math.nan, math.nan, math.nan, 'no probe in the window')
        misfit = self.misfit(max(noise, MODEL_SHARE * abs(current)))
        if misfit > FIT_LIMIT:
            return CircuitEstimate(math.nan, math.nan, math.nan,
                                   f"the window's current departs from a sinusoid and a slow "
                                   f'trend by {misfit:.3g} of its noise (a transient)')
        admittance = current / voltage
        free = circuit_of(admittance, self.frequency, self.period, leakage)
        errors = self._errors(lambda w: circuit_of(w, self.frequency, self.period, leakage),
                              free, current, voltage, noise)
        if resistance is not None:
            known = capacitance_at(admittance, self.frequency, self.period, resistance, leakage)
            contradicted = abs(free[0] - resistance) > RESISTANCE_LIMIT * errors[0]
            if known > 0.0 and not contradicted:    # NaN errors: unknown, not contradicted
                error = self._errors(
                    lambda w: (capacitance_at(w, self.frequency, self.period, resistance,
                                              leakage),), (known,), current, voltage, noise)
                return CircuitEstimate(known, free[0], error[0])
        if not free[1] > 0.0:
            return CircuitEstimate(math.nan, math.nan, math.nan,
                                   f'the admittance {admittance:.4g} S is no series R-C')
        return CircuitEstimate(free[1], free[0], errors[1])

    def _errors(self, inversion, values, current, voltage, noise):
        """
        Return the standard errors of ``inversion``'s ``values`` from the monitor's ``noise``.

        ``inversion`` maps an admittance to the values (a tuple); linearized:
        each value's gradient in the current phasor.  NaNs where unknown.
        """
        if not (math.isfinite(noise) and all(math.isfinite(value) for value in values)):
            return tuple(math.nan for _ in values)
        step = 1e-6 * abs(current)
        shifted = [inversion((current + shift) / voltage) for shift in (step, 1j * step)]
        result = []
        for index, value in enumerate(values):
            gradient = np.array([(shift[index] - value) / step for shift in shifted])
            result.append(noise * math.sqrt(max(float(gradient @ self.noise_covariance
                                                      @ gradient), 0.0))
                          / abs(self.monitor_response))
        return tuple(result)
