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
Closed-loop strain control of one Peano-HASEL actuator: model feedforward plus PID.

``StrainController.update(t, strain, setpoint, strain_rate, measured_at)``
returns the voltage, V, to hold until the next update; the plant's loop
(hasel_ros.control.joint_control) runs one per joint on every sample.  The
command is built on the dimensionless voltage phi, which goes with Phi^2 as
the electrostatic force does (doc/control_tuning.md has the derivation and
how to tune it):

    phi_command = g phi_ref(t) + S (kp (e_ref(t_m) - e) + kd (de_ref/dt(t_m) - de/dt))

- A new setpoint starts a *move* of the reference (model_inversion.Move,
  fastest_move): a quintic of the shell half-angle alpha to the setpoint's
  equilibrium, at least ``minimum_move_time`` long (a step of less than
  ASTRAY of the setpoint: that share of it), as short as keeps phi_ref
  within the headroom, so the feedback keeps room on both sides and the
  actuator, which can only pull, is never asked to push.  ``phi_ref(t)``
  is the model's inversion (model_inversion.model_phi): the voltage the
  model needs to follow the move, whose static part is the model's own
  equilibrium (Actuator.holding_phi: load, stiffness, leakage).  A zero
  setpoint gives 0 V at once.  A move from rest waits at its start, where
  phi_ref holds the actuator still, until a measurement's applied voltage
  shows the actuator applying APPLIED_SHARE of it, so a late first output
  does not leave the reference ahead of the actuator.
- ``e`` and ``de/dt`` are the measured strain and strain rate, taken at
  ``t_m`` (``measured_at``); their deviation from the reference at t_m is
  carried forward to when the output acts (``t`` plus ``output_delay``) by
  feedback.DeviationPredictor; phi_ref is taken then too.  ``S = d phi /
  d e_eq`` at the reference makes ``kp`` (``proportional_gain``) a
  dimensionless loop gain; ``kd`` (``derivative_gain``, s) is velocity
  feedback.  phi is limited to [0, phi(max_voltage)]; the feedback adds or
  takes away at most FEEDBACK_AUTHORITY g phi_eq (phi_eq the setpoint's).
- ``g`` is the integral action, a factor on the feedforward, 1 at the start:
  ``dg/dt = ki S clip(e_ref - e, +-limit r) / phi_eq(r)`` (``ki`` =
  ``integral_gain``, 1/s; ``limit`` = ``integral_error_limit``): an error in
  a static parameter (load, film thickness, permittivity, width) is a factor
  on phi, so the factor learnt at one setpoint serves the others.  It stands
  still while the output is limited in the error's direction, and never
  raises ``g phi_ref`` beyond phi(max_voltage).
- The output is ``sqrt`` of the limited phi in volts, at most
  ``max_voltage``, its sign reversed every ``polarity_reversal_interval``;
  behind a series resistance or a current limit model_inversion.ChargingLead
  adds R dQ_ff/dt.
- Without a measurement within ``feedback_timeout`` the output is 0 V, or the
  feedforward alone (``stale_feedback``); a measurement older than
  ``feedback_delay_limit`` gives the feedforward alone (mode 'late') with
  the integral held.  ``status`` says which.
"""

from dataclasses import dataclass, replace
import math

from hasel_ros.control.feedback import linalg, Measurements, OutputHistory, predictor
from hasel_ros.control.model_inversion import (
    ChargingLead,
    fastest_move,
    ModelValues,
    Move,
    shape_lists,
    strain_alpha,
)
from hasel_ros.model import geometry
from hasel_ros.settings import check_settings, Setting

CONTROL_SETTINGS = {
    'max_voltage': Setting(10000.0, 'V', 'largest output voltage magnitude',
                           low=0.0, low_open=True),
    'proportional_gain': Setting(0.0, '-', 'dimensionless loop gain kp on the strain error',
                                 low=0.0),
    'integral_gain': Setting(0.2, '1/s', 'integral gain ki on the strain error', low=0.0),
    'derivative_gain': Setting(0.0, 's', 'velocity feedback kd on the strain-rate error',
                               low=0.0),
    'integral_error_limit': Setting(0.1, '-', 'largest strain error fed to the integrator, '
                                    'as a fraction of the setpoint', low=0.0, low_open=True),
    'polarity_reversal_interval': Setting(1.0, 's', 'time between reversals of the output '
                                          'polarity, 0 = never', low=0.0),
    'feedback_timeout': Setting(0.1, 's', 'age of the last strain measurement beyond which '
                                'the feedback is stale', low=0.0, low_open=True),
    'stale_feedback': Setting('zero', '', 'output while the feedback is stale: 0 V or the '
                              'feedforward alone', choices=('zero', 'feedforward')),
    'feedback_delay_limit': Setting(0.1, 's', 'age of the last strain measurement beyond which '
                                    'it is too late to act on: the output is the feedforward '
                                    'alone (stale beyond feedback_timeout)',
                                    low=0.0, low_open=True),
    'output_delay': Setting(0.0, 's', 'time from an output to the actuator applying it, '
                            'plus half an output period; the feedforward and the prediction '
                            'lead by it', low=0.0, high=0.1),
    'minimum_move_time': Setting(0.0, 's', 'shortest move of the reference to a new setpoint '
                                 '20 % or more away (a smaller step: in proportion); 0 = as '
                                 'fast as the model can follow within the voltage limits',
                                 low=0.0),
}
"""Every setting of a StrainController: default, unit, meaning and allowed range."""

ASTRAY = 0.2
"""A new move starts from the measurement, not the reference, when they differ by this."""

APPLIED_SHARE = 0.5
"""A move from rest starts once the actuator applies this share of its first voltage."""

FEEDBACK_AUTHORITY = 0.5
"""The feedback's share of the setpoint's phi, g phi_eq, that it may add or take away."""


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
    """'closed_loop'; 'late' (feedforward alone: the feedback is too late); with stale
    feedback 'feedforward' or 'zero' (0 V)."""

    feedback_age: float
    """s from when the last strain measurement was taken to the update; None if none came."""

    reference: float
    """Strain the loop steers to (the setpoint, or on its way there)."""

    move_duration: float
    """s, the duration of the reference's latest move to a setpoint (0 for a zero setpoint)."""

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
        """Whether the output ignores the feedback because it is stale or late."""
        return self.mode != 'closed_loop'


def status_message(mode, age, saturated, settings):
    """
    Return ControlStatus.message: one line on the output's ``mode`` for a human.

    ``age`` (s, or None) is the last measurement's, ``saturated`` whether
    the output was limited; ``settings`` are the controller's.
    """
    if mode == 'closed_loop':
        return 'closed loop' + (f', output limited to max_voltage = '
                                f'{settings["max_voltage"]:g} V' if saturated else '')
    if mode == 'late':
        return (f'strain measurement {age * 1e3:.3g} ms old (feedback_delay_limit '
                f'{settings["feedback_delay_limit"] * 1e3:g} ms): feedforward only')
    since = ('no strain measurement yet' if age is None else
             f'no strain measurement for {age:.3g} s '
             f'(feedback_timeout {settings["feedback_timeout"]:g} s)')
    return since + (': feedforward only' if mode == 'feedforward' else ': 0 V')


def _finite_time(t):
    """Return ``t`` (s) as a float; ValueError unless finite."""
    t = float(t)
    if not math.isfinite(t):
        raise ValueError(f'time must be finite, got {t!r} s')
    return t


def polarity_at(elapsed, interval):
    """Return the output's sign, +1 or -1, ``elapsed`` s in: reversed every ``interval`` s."""
    if interval == 0.0:
        return 1
    return -1 if math.floor(elapsed / interval) % 2 else 1


class StrainController:
    """
    Model-based feedforward plus PID strain controller of one actuator (module docstring).

    ``StrainController(actuator, **settings)`` takes an
    hasel_ros.model.actuator.Actuator (the model parameters) and the names of
    CONTROL_SETTINGS; omitted ones take their defaults, a bad one raises
    ValueError naming it.  Times are s on any clock that does not go back;
    if it does, the controller starts over (reset()).
    """

    def __init__(self, actuator, **settings):
        """Validate ``settings`` (CONTROL_SETTINGS names); ValueError if bad."""
        self._settings = check_settings(CONTROL_SETTINGS, settings)
        self._actuator, self._model = actuator, ModelValues(actuator)
        self._phi_max = actuator.phi(self._settings['max_voltage'])
        self._charging_lead = (ChargingLead(actuator, self._settings['max_voltage'])
                               if actuator.charging else None)
        shape_lists()       # now, not in the update that plans the first move (a few ms)
        linalg()            # likewise, for the first move's DeviationPredictor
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
        self._measurements = Measurements()
        self._factor = 1.0             # g, the integral action's factor on the feedforward
        self._target = None
        self._move = None
        self._predictor = None
        self._outputs = OutputHistory(self._settings['feedback_timeout'])
        if self._charging_lead is not None:
            self._charging_lead.reset()
        self._waiting = None            # [planned at s, first |voltage| V] of a move from rest
        self._status = ControlStatus(
            time=None, mode='zero', feedback_age=None, reference=0.0, move_duration=0.0,
            error=None, gain_correction=1.0, saturated=False, polarity=1, voltage=0.0,
            message='not started')

    def update(self, t, strain, setpoint, strain_rate=None, measured_at=None,
               applied_voltage=None):
        """
        Return the voltage, V, to hold from time ``t`` (s) until the next update.

        ``strain`` is a measurement (dimensionless) taken at ``measured_at``
        (s, default ``t``; at most ``t``) with its rate ``strain_rate`` (1/s,
        default: by difference with the previous measurement), or None if
        none arrived since the last update; a non-finite one, or one beyond
        +-1 (+-MAX_STRAIN_RATE), is ignored.  ``applied_voltage`` (V, or None
        if unknown) is the voltage the actuator applied at that measurement
        (joint_states effort): a move from rest starts once it shows that the
        actuator applies the move's first voltage.
        ``setpoint`` is the wanted strain (ValueError outside [0, MAX_STRAIN)),
        or None to keep the last one, or the trajectory given to follow().
        """
        t = _finite_time(t)
        if setpoint is None and self._target is None:
            raise ValueError('no setpoint yet')
        setpoint = self._target if setpoint is None else check_setpoint(setpoint)
        if self._last_time is not None and t < self._last_time:
            self.reset()
        if self._origin is None:
            self._origin = t
        dt = 0.0 if self._last_time is None else t - self._last_time
        self._last_time = t
        self._measurements.take(t, strain, strain_rate, measured_at, applied_voltage)
        measured = self._measurements.latest
        age = None if measured is None else t - measured[0]
        fresh = age is not None and age <= self._settings['feedback_timeout']
        timely = fresh and age <= self._settings['feedback_delay_limit']
        if setpoint != self._target or (fresh and self._status.mode == 'zero'):
            # A new setpoint, or feedback back after 0 V: move from where the actuator is.
            self._start_move(t, setpoint, restart=self._status.mode == 'zero')
        if self._waiting is not None:
            self._hold_or_start(t)
        alpha, _, _ = self._move.at(t)
        reference = float(geometry.strain(alpha))
        acts_at = t + self._settings['output_delay']
        phi_ref = self._feedforward(acts_at)
        mode, error, command = self._command(acts_at, phi_ref, alpha, dt, fresh, timely)
        if not math.isfinite(command):
            command = 0.0
        saturated = command > self._phi_max
        applied = min(max(command, 0.0), self._phi_max)
        self._outputs.add(acts_at,
                          applied / self._factor - phi_ref if self._factor > 0.0 else 0.0)
        polarity, voltage = self._output(t, acts_at, applied, phi_ref, dt)
        self._status = ControlStatus(
            time=t, mode=mode, feedback_age=age, reference=reference,
            move_duration=self._move.duration, error=error, gain_correction=self._factor,
            saturated=saturated, polarity=polarity, voltage=voltage,
            message=status_message(mode, age, saturated, self._settings))
        return voltage

    def reference_at(self, t):
        """Return (alpha rad, rad/s) of the reference at ``t`` (s); at rest before any goal."""
        if self._move is None:
            return geometry.ALPHA_UNZIPPED, 0.0
        alpha, rate, _ = self._move.at(t)
        return float(alpha), float(rate)

    def follow(self, trajectory):
        """Follow a hasel_ros.control.trajectory.StrainTrajectory from where it starts."""
        self._target = float(geometry.strain(trajectory.target))
        self._move, self._waiting = trajectory, None
        self._predictor = predictor(self._actuator, self._target)
        self._status = replace(self._status, mode='closed_loop')

    def _command(self, t, phi_ref, alpha, dt, fresh, timely):
        """
        Return (mode, strain error or None, phi) of the output that acts at ``t`` (s).

        ``fresh`` and ``timely`` say whether the latest measurement is within
        feedback_timeout and feedback_delay_limit; ``dt`` (s) is the time
        since the last update, for the integral action.
        """
        if fresh and self._target == 0.0:
            return 'closed_loop', None, 0.0
        if timely:
            return ('closed_loop', *self._closed_loop(t, phi_ref, alpha, dt))
        if fresh:
            return 'late', None, self._factor * phi_ref
        if self._settings['stale_feedback'] == 'feedforward':
            return 'feedforward', None, self._factor * phi_ref
        return 'zero', None, 0.0

    def _output(self, t, acts_at, phi, phi_ref, dt):
        """Return (polarity, voltage V) of the limited ``phi`` (the charging lead's added)."""
        magnitude = min(self._actuator.voltage_for_phi(phi), self._settings['max_voltage'])
        if self._waiting is not None and self._waiting[1] is None:
            self._waiting[1] = magnitude
        polarity = polarity_at(t - self._origin, self._settings['polarity_reversal_interval'])
        voltage = polarity * magnitude if magnitude > 0.0 else 0.0
        if self._charging_lead is not None:
            voltage = self._charging_lead.apply(voltage, polarity, self._factor * phi_ref,
                                                self._move.at(acts_at)[0], dt)
        return polarity, voltage

    def _hold_or_start(self, t):
        """
        Hold a move from rest at its start until the actuator applies its first voltage.

        The move was planned at an earlier update, whose output (the move's
        first voltage, which holds the actuator at rest) may reach the
        actuator late: the planning took time, or the way there stalled.  It
        starts at the first later update whose measurement shows the actuator
        applying APPLIED_SHARE of that voltage (at once if the measurements
        stop carrying an applied voltage), or ``feedback_timeout`` after
        planning.  Without applied voltages it starts at once, where planned.
        """
        planned, first = self._waiting
        applied = self._measurements.applied
        if t > planned and (applied is None or applied >= APPLIED_SHARE * first
                            or t - planned >= self._settings['feedback_timeout']):
            self._move, self._waiting = replace(self._move, start=t), None
        else:
            # at rest until the output acts: phi_ref is the move's first, the rest voltage
            self._move = replace(self._move, start=t + self._settings['output_delay'])

    def _start_move(self, t, setpoint, restart=False):
        """Plan the reference's move from where it is (or from the measurement) to ``setpoint``."""
        self._target = setpoint
        from_rest = (restart or self._move is None or self._waiting is not None
                     or self._move.target == geometry.ALPHA_UNZIPPED or self._astray())
        self._waiting = None
        if from_rest:
            # From rest, after a zero setpoint or when the actuator did not follow
            # (the output was limited): from the actuator as it was measured.
            measured = self._measurements.latest
            alpha = (geometry.ALPHA_UNZIPPED if measured is None else strain_alpha(measured[1]))
            state = (alpha, 0.0, 0.0)
        else:
            state = tuple(float(value) for value in self._move.at(t))
        if setpoint == 0.0:
            self._move = Move.rest(t, geometry.ALPHA_UNZIPPED)
            return
        self._predictor = predictor(self._actuator, setpoint)
        # minimum_move_time is the shortest move of a step of ASTRAY of the
        # setpoint or more, smaller steps (a sine's samples) in proportion
        step = abs(setpoint - float(geometry.strain(state[0]))) / (ASTRAY * setpoint)
        shortest = self._settings['minimum_move_time'] * min(step, 1.0)
        self._move = fastest_move(self._actuator, t, *state, strain_alpha(setpoint),
                                  self._phi_max, shortest)
        if from_rest and self._measurements.applied is not None:
            self._waiting = [t, None]

    def _astray(self):
        """Whether the last measurement is off the reference by more than ASTRAY of it."""
        if self._measurements.latest is None:
            return False
        taken, strain, _ = self._measurements.latest
        alpha, _, _ = self._move.at(max(taken, self._move.start))
        reference = float(geometry.strain(alpha))
        return abs(strain - reference) > ASTRAY * reference

    def _feedforward(self, t):
        """Return phi_ref at ``t``: what the model needs to follow the move."""
        if self._target == 0.0:
            return 0.0
        alpha, rate, acceleration = self._move.at(t)
        return self._model.model_phi(alpha, rate, acceleration)

    def _closed_loop(self, t, phi_ref, alpha, dt):
        """Advance the integral action over ``dt``; return (strain error, unlimited phi)."""
        taken, strain, _ = self._measurements.latest
        then, rate_then, _ = self._move.at(max(taken, self._move.start))
        x1, _, _ = geometry.derivatives(float(then))
        deviation, rate = self._predictor.predict(
            strain - float(geometry.strain(then)),
            self._measurements.rate() - x1 * float(rate_then) / geometry.REST_LENGTH,
            self._outputs.inputs, taken, t)
        error, rate_error = -deviation, -rate
        loop_gain = self._model.sensitivity(float(alpha))     # S = d phi / d e_eq
        feedback = loop_gain * (self._settings['proportional_gain'] * error
                                + self._settings['derivative_gain'] * rate_error)
        phi_eq = self._model.holding_phi(self._move.target)
        bound = FEEDBACK_AUTHORITY * self._factor * phi_eq
        clipped = min(max(feedback, -bound), bound)
        command = self._factor * phi_ref + clipped
        if not math.isfinite(command):
            return error, command
        limited = ((command >= self._phi_max and error > 0.0)
                   or (command <= 0.0 and error < 0.0) or clipped != feedback)
        if dt > 0.0 and not limited:
            limit = self._settings['integral_error_limit'] * self._target
            fed = min(max(error, -limit), limit)
            increment = self._settings['integral_gain'] * loop_gain * fed / phi_eq * dt
            if increment > 0.0:
                ceiling = self._phi_max / max(phi_ref, phi_eq)
                self._factor = max(self._factor, min(self._factor + increment, ceiling))
            else:
                self._factor = max(self._factor + increment, 0.0)
        return error, self._factor * phi_ref + clipped
