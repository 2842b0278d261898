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
The strain controller's feedback: its measurements, the deviation's prediction, the gains.

``Measurements`` keeps the latest strain measurement and the one before (a
rate by difference); ``DeviationPredictor`` carries the deviation from the
reference, measured at the sample's stamp, forward to when the output acts,
by the model linearized about the setpoint and driven by the outputs since
(``OutputHistory``);
``autotune`` derives the gains from that linearization, and
``closed_loop_poles`` checks gains set by hand (doc/control_tuning.md).
"""

from bisect import bisect_right
from collections import deque
import functools
import math

import numpy as np

from hasel_ros.control.model_inversion import linearization, sensitivity, strain_alpha

MAX_STRAIN_RATE = 1e3
"""1/s: a measured strain rate beyond this (or non-finite) is ignored."""

PREDICTION_STEP = 2.5e-4
"""s, the step of the prediction of the deviation over the measurement's delay."""

AUTOTUNE_STRAINS = (0.01, 0.05)
"""The operating range, strain, that autotune() designs for by default."""


class DeviationPredictor:
    """
    The linearized model of the deviation d = e - e_ref about an equilibrium, stepped exactly.

    d'' = -w^2 d - 2 zeta w d' + (w^2 / S) u, with u = phi / g - phi_ref (the
    command beyond the feedforward, in the model's terms: g is the learnt
    factor on phi), held over steps of PREDICTION_STEP s.
    """

    def __init__(self, actuator, strain):
        """Linearize ``actuator``'s model about the equilibrium at ``strain``."""
        frequency, zeta = linearization(actuator, strain)
        omega = 2.0 * math.pi * frequency
        gain = omega * omega / sensitivity(actuator, strain_alpha(strain))
        system = np.array([[0.0, 1.0, 0.0], [-omega * omega, -2.0 * zeta * omega, gain],
                           [0.0, 0.0, 0.0]])
        step = linalg().expm(system * PREDICTION_STEP)
        self._step = [[float(v) for v in row] for row in step[:2]]

    def predict(self, deviation, rate, inputs, start, end):
        """
        Return (d, d') at ``end`` from (d, d' 1/s) at ``start`` (s).

        ``inputs`` is a sequence of (time s, u) in time order, each u held
        from its time until the next one's.
        """
        (a, b, c), (d, e, f) = self._step
        steps = int(round((end - start) / PREDICTION_STEP))
        # the inputs before the first step: the last of them is held at its start
        index = bisect_right(inputs, start + 1e-9, key=_input_time) if steps else 0
        held = inputs[index - 1][1] if index else 0.0
        for k in range(steps):
            now = start + k * PREDICTION_STEP
            while index < len(inputs) and inputs[index][0] <= now + 1e-9:
                held = inputs[index][1]
                index += 1
            deviation, rate = (a * deviation + b * rate + c * held,
                               d * deviation + e * rate + f * held)
        return deviation, rate


def _input_time(item):
    """Return the time, s, of an input (time s, u)."""
    return item[0]


class Measurements:
    """
    The strain measurements that the feedback acts on: the latest, and the one before.

    ``latest`` is (time s, strain, strain rate 1/s or None), None before the
    first; ``applied`` the |voltage|, V, that the actuator applied at it
    (None if unknown).
    """

    def __init__(self):
        """Start with no measurement."""
        self.latest = None
        self.applied = None
        self._previous = None           # the measurement before, for a rate by difference

    def take(self, t, strain, strain_rate, measured_at, applied_voltage):
        """
        Keep a finite measurement taken at ``measured_at`` (s, default ``t``; at most ``t``).

        None, a non-finite or |strain| > 1 one, or one not newer than the
        latest is ignored; a strain rate beyond +-MAX_STRAIN_RATE is unknown.
        """
        if strain is None or not abs(strain) <= 1.0:
            return          # none, non-finite, or no strain of a shell
        taken = t if measured_at is None else min(float(measured_at), t)
        if not math.isfinite(taken) or (self.latest and taken <= self.latest[0]):
            return
        if strain_rate is not None and not abs(strain_rate) <= MAX_STRAIN_RATE:
            strain_rate = None
        self._previous, self.latest = self.latest, (
            taken, float(strain), None if strain_rate is None else float(strain_rate))
        self.applied = (abs(float(applied_voltage)) if applied_voltage is not None
                        and math.isfinite(applied_voltage) else None)

    def rate(self):
        """Return the latest strain rate, 1/s: given, or by difference (0 with one sample)."""
        taken, strain, rate = self.latest
        if rate is not None:
            return rate
        if self._previous is None:
            return 0.0
        return (strain - self._previous[1]) / (taken - self._previous[0])


class OutputHistory:
    """The outputs beyond the feedforward, (time s, u), over the last ``horizon`` s."""

    def __init__(self, horizon):
        """Keep the outputs that a prediction over up to ``horizon`` (s) needs."""
        self.horizon = horizon
        self.inputs = deque()

    def add(self, t, beyond):
        """Keep u = ``beyond`` from ``t`` (s) on; forget what ended ``horizon`` s before."""
        self.inputs.append((t, beyond))
        while len(self.inputs) > 1 and self.inputs[1][0] <= t - self.horizon:
            self.inputs.popleft()


@functools.lru_cache(maxsize=64)
def predictor(actuator, strain):
    """Return the DeviationPredictor of ``actuator`` about ``strain``, kept for the next move."""
    return DeviationPredictor(actuator, strain)


@functools.lru_cache(maxsize=1)
def linalg():
    """
    Return scipy.linalg, imported on first use.

    Its 0.2 s of import are not for the plant, which only reads CONTROL_SETTINGS.
    """
    import scipy.linalg
    return scipy.linalg


def _design_point(actuator, strains):
    """Return (w rad/s, zeta) of the linearized actuator at the middle of ``strains``."""
    frequency, zeta = linearization(actuator, 0.5 * (strains[0] + strains[-1]))
    return 2.0 * math.pi * frequency, zeta


def autotune(actuator, strains=AUTOTUNE_STRAINS, bandwidth=1.0):
    """
    Return the gains (CONTROL_SETTINGS names) that the model suggests for ``actuator``.

    The deviation from the reference obeys, linearized about the equilibrium
    at the middle of ``strains``, d'' + 2 zeta w d' + w^2 d = (w^2 / S) u; with
    u = S (kp e + kd e' + ki integral of e), the closed loop has the
    characteristic polynomial s^3 + (2 zeta w + w^2 kd) s^2 + w^2 (1 + kp) s
    + w^2 ki.  The gains put its three roots at -p, p = ``bandwidth`` w,
    as far as the gains can (none is negative: an overdamped actuator keeps
    its own damping, kd = 0).
    """
    omega, zeta = _design_point(actuator, strains)
    pole = bandwidth * omega
    return {'proportional_gain': max(3.0 * pole * pole / (omega * omega) - 1.0, 0.0),
            'derivative_gain': max(3.0 * pole - 2.0 * zeta * omega, 0.0) / (omega * omega),
            'integral_gain': pole ** 3 / (omega * omega)}


LAG_PHASE = 0.1
"""rad of phase that lagged_gains() lets the measurement's lag take at the loop's poles."""


def lagged_gains(rise_time, lag):
    """
    Return the gains (CONTROL_SETTINGS names) of a loop whose measurement lags by ``lag`` s.

    The actuator behind its resistance as a first-order lag of the model's
    ``rise_time`` (s, 10 to 90 %: tau = t_R / ln 9) on the deviation, which
    the feedforward's S normalizes to a unit gain: with u = kp e + ki
    integral of e, the closed loop's characteristic polynomial is tau s^2 +
    (1 + kp) s + ki.  Its two roots go to -p, p = LAG_PHASE / lag, where the
    lag costs LAG_PHASE of phase: kp = 2 p tau - 1 (at least 0), ki = p^2 tau.
    """
    if not (math.isfinite(lag) and lag > 0.0):
        raise ValueError(f'the measurement lag must be finite and > 0, got {lag!r} s')
    if not (math.isfinite(rise_time) and rise_time > 0.0):
        raise ValueError(f'the rise time must be finite and > 0, got {rise_time!r} s')
    tau, pole = rise_time / math.log(9.0), LAG_PHASE / lag
    return {'proportional_gain': max(2.0 * pole * tau - 1.0, 0.0), 'derivative_gain': 0.0,
            'integral_gain': pole * pole * tau}


def closed_loop_poles(actuator, proportional_gain, integral_gain, derivative_gain,
                      strains=AUTOTUNE_STRAINS):
    """
    Return the roots, 1/s, of the closed loop that autotune() designs with these gains.

    The characteristic polynomial of autotune()'s docstring, linearized about
    the middle of ``strains``: a check of gains set by hand (doc/control_tuning.md).
    """
    omega, zeta = _design_point(actuator, strains)
    return np.roots([1.0, 2.0 * zeta * omega + omega * omega * derivative_gain,
                     omega * omega * (1.0 + proportional_gain), omega * omega * integral_gain])
