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
Closed-loop strain control of a Peano-HASEL actuator, stepped by the command node.

``StrainController.update(t, strain, setpoint)`` returns the voltage, V, to
hold until the next update.  The command is built on the dimensionless
voltage phi, which goes with Phi^2 as the electrostatic force does:

    phi_command = g phi_ff(r) + kp S(r) (r - e)

- ``r`` is the reference strain: the setpoint, or a smooth move to it over
  ``setpoint_transition_time``; ``e`` is the last measured strain.
- ``phi_ff(r) = geometry.phi_for_strain(r)`` is the feedforward: the inverse
  of the closed-form equilibrium, computed with the shared actuator
  parameters.
- ``S(r) = d phi / d e_eq`` at ``r`` is the static sensitivity, so that
  ``kp`` (``proportional_gain``) is a dimensionless loop gain at every setpoint.
- ``g`` is the integral action: a factor on the feedforward, 1 at the start,
  with ``dg/dt = ki S(r) clip(r - e, +-limit r) / phi_ff(r)`` (``ki`` =
  ``integral_gain``, 1/s; ``limit`` = ``integral_error_limit``).  For a fixed
  setpoint that is PI feedback on Phi^2.  Every error in the static
  parameters (load, film thickness, permittivity, width) is a factor on
  phi, so the factor learnt at one setpoint serves the others.  Clipping the
  error fed to it keeps a step's transient from winding it up (which an
  overshoot of the same area would have to unwind); anti-windup: it does
  not integrate while the output is limited (0 V, max_voltage) in the
  error's direction, and never raises ``g phi_ff`` beyond phi(max_voltage).
- The output is ``sqrt`` of the limited phi_command in volts, never above
  ``max_voltage``; its sign alternates every ``polarity_reversal_interval``
  with the magnitude unchanged, so Phi^2 and the force run through a
  reversal without a transient.
- Without a measurement for longer than ``feedback_timeout`` the output
  falls back to 0 V, or to the feedforward alone (``stale_feedback``), and
  ``status`` says so.

Gains (measured at 1 kHz on the paper's Fig. 3 actuators).  The defaults,
kp = 0 and ki = 0.2 1/s, are safe on both.  The viscous one (0.96 Pa s)
takes more and settles 4-5 times faster with kp = 2, ki = 4 1/s (1 %
strain: 2.6 s instead of 13 s).  The inertial model (4.6 mPa s) is damped
by the oil alone and rings for seconds after a step; proportional and
integral action on the strain add no damping, and the half-sample delay of
the held output makes a proportional gain destabilizing: with kp = 0.05 a
5 % step no longer settles within 30 s, with kp = 0.2 it still rings by
37 % of the setpoint after 30 s.  There kp stays 0 and ki small.  A ``setpoint_transition_time`` of
about 1 s keeps the inertial actuator from ringing at all.
"""

from dataclasses import dataclass
import math

from hasel_ros import geometry
from hasel_ros.settings import check_settings, Setting

CONTROL_SETTINGS = {
    'max_voltage': Setting(10000.0, 'V', 'largest output voltage magnitude',
                           low=0.0, low_open=True),
    'proportional_gain': Setting(0.0, '-', 'dimensionless loop gain kp on the strain error',
                                 low=0.0),
    'integral_gain': Setting(0.2, '1/s', 'integral gain ki on the strain error', low=0.0),
    'integral_error_limit': Setting(0.1, '-', 'largest strain error fed to the integrator, '
                                    'as a fraction of the setpoint', low=0.0, low_open=True),
    'polarity_reversal_interval': Setting(1.0, 's', 'time between reversals of the output '
                                          'polarity, 0 = never', low=0.0),
    'feedback_timeout': Setting(0.1, 's', 'age of the last strain measurement beyond which '
                                'the feedback is stale', low=0.0, low_open=True),
    'stale_feedback': Setting('zero', '', 'output while the feedback is stale: 0 V or the '
                              'feedforward alone', choices=('zero', 'feedforward')),
    'setpoint_transition_time': Setting(0.0, 's', 'duration of the smooth move of the '
                                        'reference to a new setpoint, 0 = a step', low=0.0),
}
"""Every setting of a StrainController: default, unit, meaning and allowed range."""


def check_setpoint(setpoint):
    """Return ``setpoint`` (strain, dimensionless) as a float; ValueError if unreachable."""
    if isinstance(setpoint, bool) or not isinstance(setpoint, (int, float)):
        raise ValueError(f'setpoint must be a strain (a number), got {setpoint!r}')
    setpoint = float(setpoint)
    if not 0.0 <= setpoint < geometry.MAX_STRAIN:
        raise ValueError(f'setpoint must be a strain in [0, {geometry.MAX_STRAIN:.4f}), '
                         f'got {setpoint!r}')
    return setpoint


@dataclass(frozen=True)
class ControlStatus:
    """What the controller did at its last update, for diagnostics."""

    time: float
    """s, the update's time (None before the first update)."""

    mode: str
    """'closed_loop', or with stale feedback 'feedforward' or 'zero' (0 V)."""

    feedback_age: float
    """s since the last strain measurement; None if none has arrived."""

    reference: float
    """Strain the loop steers to (the setpoint, or on its way there)."""

    error: float
    """Reference minus the last measured strain; None unless in closed loop."""

    gain_correction: float
    """The integral action g: the factor on the feedforward phi (1 = model exact)."""

    saturated: bool
    """Whether the command was limited to max_voltage."""

    polarity: int
    """Sign of the output, +1 or -1."""

    voltage: float
    """The output, V."""

    message: str
    """One line for a human."""

    @property
    def stale(self):
        """Whether the output ignores the feedback because it is stale."""
        return self.mode != 'closed_loop'


class StrainController:
    """
    Feedforward plus PI strain controller of one actuator (see the module docstring).

    ``StrainController(actuator, **settings)`` takes an
    hasel_ros.actuator.Actuator (the model parameters) and the names of
    CONTROL_SETTINGS; omitted ones take their defaults, a bad one raises
    ValueError naming it.  Times are s on any clock that does not go back;
    if it does, the controller starts over (reset()).
    """

    def __init__(self, actuator, **settings):
        """Validate ``settings`` (CONTROL_SETTINGS names); ValueError if bad."""
        self._settings = check_settings(CONTROL_SETTINGS, settings)
        self._actuator = actuator
        self._phi_max = actuator.phi(self._settings['max_voltage'])
        self._operating_reference = None
        self._operating_point = (0.0, 0.0)
        self.reset()

    @property
    def actuator(self):
        """The modelled actuator's parameters."""
        return self._actuator

    @property
    def settings(self):
        """Every validated setting, defaults included, as a new dict."""
        return dict(self._settings)

    @property
    def status(self):
        """ControlStatus of the last update."""
        return self._status

    def reset(self):
        """Forget the measurements, the integral action and the reference; output 0 V."""
        self._origin = None
        self._last_time = None
        self._measured = None
        self._measured_at = None
        self._gain = 1.0
        self._target = None
        self._transition_from = 0.0
        self._transition_start = 0.0
        self._status = ControlStatus(
            time=None, mode='zero', feedback_age=None, reference=0.0, error=None,
            gain_correction=1.0, saturated=False, polarity=1, voltage=0.0,
            message='not started')

    def update(self, t, strain, setpoint):
        """
        Return the voltage, V, to hold from time ``t`` (s) until the next update.

        ``strain`` is a measurement taken at ``t`` (dimensionless), or None
        if none arrived since the last update; a non-finite one is ignored.
        ``setpoint`` is the wanted strain (ValueError outside [0, MAX_STRAIN)).
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f'time must be finite, got {t!r} s')
        setpoint = check_setpoint(setpoint)
        if self._last_time is not None and t < self._last_time:
            self.reset()
        if self._origin is None:
            self._origin = t
        dt = 0.0 if self._last_time is None else t - self._last_time
        self._last_time = t
        if strain is not None and math.isfinite(strain):
            self._measured = float(strain)
            self._measured_at = t
        reference = self._reference(t, setpoint)
        phi_ff, sensitivity = self._operating(reference)
        age = None if self._measured_at is None else t - self._measured_at
        error = None
        if age is not None and age <= self._settings['feedback_timeout']:
            mode = 'closed_loop'
            error = reference - self._measured
            command = self._closed_loop(error, reference, phi_ff, sensitivity, dt)
        elif self._settings['stale_feedback'] == 'feedforward':
            mode, command = 'feedforward', phi_ff
        else:
            mode, command = 'zero', 0.0
        saturated = command > self._phi_max
        max_voltage = self._settings['max_voltage']
        magnitude = min(self._actuator.voltage_for_phi(min(max(command, 0.0), self._phi_max)),
                        max_voltage)
        polarity = self._polarity(t)
        voltage = polarity * magnitude if magnitude > 0.0 else 0.0
        self._status = ControlStatus(
            time=t, mode=mode, feedback_age=age, reference=reference, error=error,
            gain_correction=self._gain, saturated=saturated, polarity=polarity,
            voltage=voltage, message=self._message(mode, age, saturated))
        return voltage

    def _closed_loop(self, error, reference, phi_ff, sensitivity, dt):
        """Advance the integral action over ``dt`` and return the unlimited phi command."""
        proportional = self._settings['proportional_gain'] * sensitivity * error
        if phi_ff > 0.0 and dt > 0.0:
            command = self._gain * phi_ff + proportional
            limited = ((command >= self._phi_max and error > 0.0)
                       or (command <= 0.0 and error < 0.0))
            if not limited:
                limit = self._settings['integral_error_limit'] * reference
                fed = min(max(error, -limit), limit)
                increment = self._settings['integral_gain'] * sensitivity * fed / phi_ff * dt
                if increment > 0.0:
                    ceiling = self._phi_max / phi_ff
                    self._gain = max(self._gain, min(self._gain + increment, ceiling))
                else:
                    self._gain = max(self._gain + increment, 0.0)
        return self._gain * phi_ff + proportional

    def _reference(self, t, setpoint):
        """Return the reference strain at ``t``, on a smoothstep to ``setpoint``."""
        duration = self._settings['setpoint_transition_time']
        if setpoint != self._target:
            self._transition_from = (0.0 if self._target is None
                                     else self._transition_value(t, duration))
            self._transition_start = t
            self._target = setpoint
        return self._transition_value(t, duration)

    def _transition_value(self, t, duration):
        if duration == 0.0:
            return self._target
        u = min(max((t - self._transition_start) / duration, 0.0), 1.0)
        return self._transition_from + (self._target - self._transition_from) * u * u * (
            3.0 - 2.0 * u)

    def _operating(self, reference):
        """Return (phi_ff, d phi / d e_eq) at the reference strain (cached)."""
        if reference != self._operating_reference:
            phi_ff = geometry.phi_for_strain(reference)
            alpha = geometry.equilibrium_alpha(phi_ff)
            x1, _, _ = geometry.derivatives(alpha)
            phi_per_alpha = 4.0 * math.sin(alpha) / math.cos(alpha) ** 2
            self._operating_point = (phi_ff, phi_per_alpha * geometry.REST_LENGTH / x1)
            self._operating_reference = reference
        return self._operating_point

    def _polarity(self, t):
        interval = self._settings['polarity_reversal_interval']
        if interval == 0.0:
            return 1
        return -1 if math.floor((t - self._origin) / interval) % 2 else 1

    def _message(self, mode, age, saturated):
        if mode == 'closed_loop':
            return 'closed loop' + (f', output limited to max_voltage = '
                                    f'{self._settings["max_voltage"]:g} V' if saturated else '')
        since = ('no strain measurement yet' if age is None else
                 f'no strain measurement for {age:.3g} s '
                 f'(feedback_timeout {self._settings["feedback_timeout"]:g} s)')
        return since + (': feedforward only' if mode == 'feedforward' else ': 0 V')
