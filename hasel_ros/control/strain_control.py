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

``StrainController.update(t, strain, setpoint, strain_rate, measured_at)``
returns the voltage, V, to hold until the next update.  The command is built
on the dimensionless voltage phi, which goes with Phi^2 as the electrostatic
force does (doc/control_tuning.md has the derivation and how to tune it):

    phi_command = g phi_ref(t) + S (kp (e_ref(t_m) - e) + kd (de_ref/dt(t_m) - de/dt))

- A new setpoint starts a *move*: a quintic (rest-to-rest, or from the
  reference's present motion) of the shell half-angle alpha from where the
  reference is to the setpoint's equilibrium.  ``phi_ref(t)`` is the voltage
  that the model needs to follow it exactly: the equation of motion solved
  for phi (model inversion; the model is differentially flat in alpha), with
  the actuator's parameters.  The move lasts ``minimum_move_time``
  or longer (a step of less than ASTRAY of the setpoint, as a sine's
  samples are, that share of it): the shortest duration over which phi_ref
  stays within
  [LOW_HEADROOM phi_lo, HIGH_HEADROOM phi(max_voltage)] (phi_lo the smaller of
  the two end points' phi), so the feedback keeps room on both sides and the
  actuator, which can only pull, is never asked to push.  At the end the
  reference rests at the setpoint, where phi_ref is the inverse of the
  closed-form equilibrium.  A zero setpoint gives 0 V at once.  A move from
  rest (the actuator at rest or astray) waits at its start, where phi_ref
  holds the actuator still, until a measurement's applied voltage (the
  plant's joint_states effort) shows the actuator applying it: planning the
  move, or a starved process, may delay the first voltage by tens of ms, and
  a reference that ran ahead of an actuator at rest makes the feedback kick
  it (an overshoot of 28-247 % over topics before).
- ``e`` and ``de/dt`` are the measured strain and strain rate, taken at
  ``t_m`` (``measured_at``: the sample's stamp); their deviation from the
  reference *at t_m* is carried forward to when the output acts (``t`` plus
  ``output_delay``) by the model linearized about the setpoint, driven by the
  outputs since (DeviationPredictor), so a delayed, jittery measurement
  neither turns the planned motion into an error nor the feedback into an
  oscillation.  phi_ref is taken at ``t + output_delay`` too.
  ``S = d phi / d e_eq`` at the reference makes ``kp``
  (``proportional_gain``) a dimensionless loop gain; ``kd``
  (``derivative_gain``, s) is velocity feedback, the damping the inertial
  actuator's oil does not give.  Both act on phi, which is limited to
  [0, phi(max_voltage)]: the derivative action can brake only down to 0 V.
  The feedback adds or takes away at most FEEDBACK_AUTHORITY g phi_eq (phi_eq
  the setpoint's): a starved loop whose outputs act late, which the
  prediction cannot know, makes the feedback kick far harder than the model
  ever needs (zipping the inertial actuator fully); the integral stands still
  while it is limited.
- ``g`` is the integral action: a factor on the feedforward, 1 at the start,
  with ``dg/dt = ki S clip(e_ref - e, +-limit r) / phi_eq(r)`` (``ki`` =
  ``integral_gain``, 1/s; ``limit`` = ``integral_error_limit``).  Every error
  in the static parameters (load, film thickness, permittivity, width) is a
  factor on phi, so the factor learnt at one setpoint serves the others.
  Anti-windup: it does not integrate while the output is limited (0 V,
  max_voltage) in the error's direction, and never raises ``g phi_ref``
  beyond phi(max_voltage).
- The output is ``sqrt`` of the limited phi_command in volts, never above
  ``max_voltage``; its sign alternates every ``polarity_reversal_interval``
  with the magnitude unchanged, so Phi^2 and the force run through a
  reversal without a transient.
- An actuator behind a series resistance R (or a current limit) charges:
  its pouch's voltage lags the amplifier's by R C, which the model's phi
  does not know (it overshot a 3 % step of the Fig. 3 viscous actuator
  behind 20 MOhm by 18.5 %).  ChargingLead adds R dQ_ff/dt to the output,
  Q_ff = C(alpha_ref) V_ff the charge of the feedforward alone at the
  reference: the current that brings the pouch to V_ff as the reference
  moves, from the smooth reference only, never from the measurement's noise.
- Without a measurement taken within the last ``feedback_timeout`` the output
  falls back to 0 V, or to the feedforward alone (``stale_feedback``), and
  ``status`` says so.  A measurement older than ``feedback_delay_limit`` is
  too late for the feedback to act on: the output is the feedforward alone
  (mode 'late'), the integral holds, until a newer one comes.

``autotune(actuator)`` derives the gains from the model's linearization about
the equilibria of the operating range; config/fig3_*.yaml carry its gains.
"""

from collections import deque
from dataclasses import dataclass, replace
import functools
import math

import numpy as np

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

LOW_HEADROOM = 0.3
"""A move's phi_ref stays above this fraction of the smaller end point's phi."""

HIGH_HEADROOM = 0.8
"""A move's phi_ref stays below this fraction of phi(max_voltage)."""

MOVE_CHECK_POINTS = 24
"""Points of a move at which its phi_ref is checked against the headroom."""

MAX_STRAIN_RATE = 1e3
"""1/s: a measured strain rate beyond this (or non-finite) is ignored."""

ASTRAY = 0.2
"""A new move starts from the measurement, not the reference, when they differ by this."""

APPLIED_SHARE = 0.5
"""A move from rest starts once the actuator applies this share of its first voltage."""

FEEDBACK_AUTHORITY = 0.5
"""The feedback's share of the setpoint's phi, g phi_eq, that it may add or take away."""

PREDICTION_STEP = 2.5e-4
"""s, the step of the prediction of the deviation over the measurement's delay."""


def check_setpoint(setpoint):
    """Return ``setpoint`` (strain, dimensionless) as a float; ValueError if unreachable."""
    if isinstance(setpoint, bool) or not isinstance(setpoint, (int, float)):
        raise ValueError(f'setpoint must be a strain (a number), got {setpoint!r}')
    setpoint = float(setpoint)
    if not 0.0 <= setpoint < geometry.MAX_STRAIN:
        raise ValueError(f'setpoint must be a strain in [0, {geometry.MAX_STRAIN:.4f}), '
                         f'got {setpoint!r}')
    return setpoint


@functools.lru_cache(maxsize=1)
def _shape_table():
    """Return alpha (rad) and x', x'', z', s(alpha) on a fine grid over [alpha0, pi/2]."""
    alpha = np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, 2001)
    x1, x2, z1 = np.array([geometry.derivatives(a) for a in alpha]).T
    return alpha, x1, x2, z1, geometry.dissipation_shape(alpha)


def strain_alpha(strain):
    """Return the half-angle alpha, rad, at which the shell has ``strain`` (clipped to range)."""
    strain = min(max(float(strain), 0.0), geometry.MAX_STRAIN * (1.0 - 1e-12))
    if strain == 0.0:
        return geometry.ALPHA_UNZIPPED
    return float(geometry.equilibrium_alpha(geometry.phi_for_strain(strain)))


def equilibrium_phi(alpha):
    """Return the phi whose closed-form equilibrium is at ``alpha`` (rad)."""
    return 4.0 * (1.0 - np.cos(alpha)) / np.cos(alpha)


def sensitivity(alpha):
    """Return d phi / d e_eq, the static loop gain's inverse, at the equilibrium ``alpha``."""
    x1, _, _ = geometry.derivatives(alpha)
    return 4.0 * math.sin(alpha) / math.cos(alpha) ** 2 * geometry.REST_LENGTH / x1


def model_phi(actuator, alpha, alpha_rate, alpha_acceleration):
    """
    Return the phi under which the model moves with (alpha rad, rad/s, rad/s^2).

    The equation of motion (doc/model.md) solved for the electrostatic term,
    whose static part 4 x' / z' is the closed-form equilibrium's phi; numpy
    arrays or floats (alpha within [alpha0, pi/2]; huge near pi/2).
    """
    table_alpha, *shapes = _shape_table()
    x1, x2, z1, s = (np.interp(alpha, table_alpha, shape) for shape in shapes)
    z1 = np.maximum(z1, 1e-9)           # 0 fully zipped, where no voltage holds the shell
    k_g = actuator.gravity / actuator.length
    k_v = 24.0 * actuator.eta * actuator.viscosity * actuator.width / actuator.load_mass
    return equilibrium_phi(alpha) + 4.0 / k_g * (
        x1 * x1 * alpha_acceleration + x1 * x2 * alpha_rate * alpha_rate
        + k_v * s * z1 * z1 * alpha_rate) / z1


def linearization(actuator, strain):
    """
    Return (f, zeta) of the model linearized about the equilibrium at ``strain``.

    f (Hz) is the undamped natural frequency of small motions about it, zeta
    the damping ratio that the liquid's viscosity gives them.
    """
    alpha = strain_alpha(strain)
    stiffness = 4.0 * math.sin(alpha) / math.cos(alpha) ** 2
    static = model_phi(actuator, alpha, 0.0, 0.0)
    inertia = model_phi(actuator, alpha, 0.0, 1.0) - static
    damping = 0.5 * (model_phi(actuator, alpha, 1.0, 0.0) - model_phi(actuator, alpha, -1.0, 0.0))
    omega = math.sqrt(stiffness / inertia)
    return omega / (2.0 * math.pi), float(damping / (2.0 * omega * inertia))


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
        system = np.array([[0.0, 1.0, 0.0], [-omega * omega, -2.0 * zeta * omega,
                                             omega * omega / sensitivity(strain_alpha(strain))],
                           [0.0, 0.0, 0.0]])
        step = _linalg().expm(system * PREDICTION_STEP)
        self._step = [[float(v) for v in row] for row in step[:2]]

    def predict(self, deviation, rate, inputs, start, end):
        """
        Return (d, d') at ``end`` from (d, d' 1/s) at ``start`` (s).

        ``inputs`` is a sequence of (time s, u) in time order, each u held
        from its time until the next one's.
        """
        (a, b, c), (d, e, f) = self._step
        steps = int(round((end - start) / PREDICTION_STEP))
        held, index = 0.0, 0
        for k in range(steps):
            now = start + k * PREDICTION_STEP
            while index < len(inputs) and inputs[index][0] <= now + 1e-9:
                held = inputs[index][1]
                index += 1
            deviation, rate = (a * deviation + b * rate + c * held,
                               d * deviation + e * rate + f * held)
        return deviation, rate


@dataclass(frozen=True)
class Move:
    """
    The reference's move: alpha(t) a quintic over [start, start + duration] (s), then at rest.

    ``coefficients`` are those of alpha (rad) in u = (t - start) / duration.
    """

    start: float
    duration: float
    coefficients: tuple

    @classmethod
    def plan(cls, start, alpha, alpha_rate, alpha_acceleration, target, duration):
        """Return the move from (rad, rad/s, rad/s^2) at ``start`` to rest at ``target``."""
        d = target - alpha
        p = alpha_rate * duration
        q = alpha_acceleration * duration * duration
        return cls(start, duration, (alpha, p, 0.5 * q, 10 * d - 6 * p - 1.5 * q,
                                     -15 * d + 8 * p + 1.5 * q, 6 * d - 3 * p - 0.5 * q))

    @classmethod
    def rest(cls, start, alpha):
        """Return the reference at rest at ``alpha`` (rad) from ``start`` on."""
        return cls(start, 0.0, (alpha, 0.0, 0.0, 0.0, 0.0, 0.0))

    @property
    def target(self):
        """The half-angle at the end, rad."""
        return sum(self.coefficients)

    def at(self, t):
        """Return (alpha rad, rad/s, rad/s^2) at ``t`` (s; floats or a numpy array)."""
        if self.duration == 0.0:
            return self.coefficients[0] + 0.0 * t, 0.0 * t, 0.0 * t
        u = np.clip((t - self.start) / self.duration, 0.0, 1.0)
        c0, c1, c2, c3, c4, c5 = self.coefficients
        alpha = c0 + u * (c1 + u * (c2 + u * (c3 + u * (c4 + u * c5))))
        rate = c1 + u * (2 * c2 + u * (3 * c3 + u * (4 * c4 + u * 5 * c5)))
        acceleration = 2 * c2 + u * (6 * c3 + u * (12 * c4 + u * 20 * c5))
        inside = (u > 0.0) & (u < 1.0) if np.ndim(u) else 0.0 < u < 1.0
        return (alpha, np.where(inside, rate / self.duration, 0.0),
                np.where(inside, acceleration / self.duration ** 2, 0.0))


def fastest_move(actuator, start, alpha, alpha_rate, alpha_acceleration, target, phi_max,
                 shortest=0.0):
    """
    Return the shortest Move to ``target`` that the model follows within the headroom.

    From (alpha rad, rad/s, rad/s^2) at ``start`` (s) to rest at ``target``
    (rad), at least ``shortest`` s long; phi_ref stays within
    [LOW_HEADROOM phi_lo, HIGH_HEADROOM phi_max] inside the move.
    """
    low = LOW_HEADROOM * min(equilibrium_phi(alpha), equilibrium_phi(target))
    high = max(HIGH_HEADROOM * phi_max, equilibrium_phi(alpha), equilibrium_phi(target))
    u = (np.arange(MOVE_CHECK_POINTS) + 0.5) / MOVE_CHECK_POINTS

    def fits(duration):
        move = Move.plan(start, alpha, alpha_rate, alpha_acceleration, target, duration)
        angles, rates, accelerations = move.at(start + u * duration)
        if np.any(angles < geometry.ALPHA_UNZIPPED) or np.any(angles > geometry.ALPHA_ZIPPED):
            return False
        phi = model_phi(actuator, angles, rates, accelerations)
        return bool(np.all(phi >= low) and np.all(phi <= high))

    fast, slow = max(shortest, 1e-3), max(shortest, 1e-3)
    if not fits(fast):
        while not fits(slow) and slow < 1e3:
            fast, slow = slow, 2.0 * slow
        if slow >= 1e3 and (alpha_rate or alpha_acceleration):
            # No move from this motion stays within range and headroom: from rest.
            return fastest_move(actuator, start, alpha, 0.0, 0.0, target, phi_max, shortest)
        for _ in range(8):
            middle = math.sqrt(fast * slow)
            fast, slow = (fast, middle) if fits(middle) else (middle, slow)
    return Move.plan(start, alpha, alpha_rate, alpha_acceleration, target, slow)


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


@functools.lru_cache(maxsize=64)
def _predictor(actuator, strain):
    return DeviationPredictor(actuator, strain)


@functools.lru_cache(maxsize=1)
def _linalg():
    """
    Return scipy.linalg, imported on first use.

    Its 0.2 s of import are not for the plant, which only reads CONTROL_SETTINGS.
    """
    import scipy.linalg
    return scipy.linalg


class ChargingLead:
    """R dQ_ff/dt: the voltage beyond the pouch's that drives the feedforward's charge via R."""

    def __init__(self, actuator, max_voltage):
        """``actuator``: the model pouch (a stack's pouch sees N R and carries C); V."""
        from hasel_ros.model import charging, integrator  # compiled: only when it charges

        self._actuator, self._max_voltage = actuator, max_voltage
        self._phi_max = actuator.phi(max_voltage)
        self._resistance = actuator.source_resistance
        self._pouch_capacitance = integrator.pouch_capacitance
        self._params = charging.capacitance_parameters(actuator)
        self.reset()

    def reset(self):
        """Forget the last feedforward's charge: the next apply() adds nothing."""
        self._charge = None             # C, of the feedforward at the last update

    def apply(self, voltage, polarity, phi, alpha, dt):
        """
        Return ``voltage`` (V) plus R dQ_ff/dt, within +-max_voltage.

        ``phi`` is the feedforward's (g phi_ref) at the reference ``alpha``
        (rad), ``polarity`` the output's sign, ``dt`` (s) the time since the
        last update.
        """
        feedforward = polarity * min(self._actuator.voltage_for_phi(
            min(max(phi, 0.0), self._phi_max)), self._max_voltage)
        charge = self._pouch_capacitance(alpha, self._params) * feedforward
        previous, self._charge = self._charge, charge
        if previous is None or not dt > 0.0 or voltage == 0.0:
            return voltage
        voltage += self._resistance * (charge - previous) / dt
        return min(max(voltage, -self._max_voltage), self._max_voltage)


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
        self._actuator = actuator
        self._phi_max = actuator.phi(self._settings['max_voltage'])
        self._lead = (ChargingLead(actuator, self._settings['max_voltage']) if actuator.charging
                      else None)
        _shape_table()      # now, not in the update that plans the first move (a few ms)
        _linalg()           # likewise, for the first move's DeviationPredictor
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
        self._gain = 1.0
        self._target = None
        self._move = None
        self._predictor = None
        self._inputs = deque()          # (time s, phi - phi_ref) of each output
        if self._lead is not None:
            self._lead.reset()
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
        lead = self._settings['output_delay']
        phi_ref = self._feedforward(t + lead)
        mode, error, command = self._command(t + lead, phi_ref, alpha, dt, fresh, timely)
        if not math.isfinite(command):
            command = 0.0
        saturated = command > self._phi_max
        applied = min(max(command, 0.0), self._phi_max)
        self._remember(t + lead, applied / self._gain - phi_ref if self._gain > 0.0 else 0.0)
        magnitude = min(self._actuator.voltage_for_phi(applied), self._settings['max_voltage'])
        if self._waiting is not None and self._waiting[1] is None:
            self._waiting[1] = magnitude
        polarity = polarity_at(t - self._origin, self._settings['polarity_reversal_interval'])
        voltage = polarity * magnitude if magnitude > 0.0 else 0.0
        if self._lead is not None:
            voltage = self._lead.apply(voltage, polarity, self._gain * phi_ref,
                                       self._move.at(t + lead)[0], dt)
        self._status = ControlStatus(
            time=t, mode=mode, feedback_age=age, reference=reference,
            move_duration=self._move.duration, error=error, gain_correction=self._gain,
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
        self._predictor = _predictor(self._actuator, self._target)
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
            return 'late', None, self._gain * phi_ref
        if self._settings['stale_feedback'] == 'feedforward':
            return 'feedforward', None, self._gain * phi_ref
        return 'zero', None, 0.0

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

    def _remember(self, t, beyond):
        """Keep the output beyond the feedforward for predictions over the feedback_timeout."""
        self._inputs.append((t, beyond))
        horizon = t - self._settings['feedback_timeout']
        while len(self._inputs) > 1 and self._inputs[1][0] <= horizon:
            self._inputs.popleft()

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
        self._predictor = _predictor(self._actuator, setpoint)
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
        return float(model_phi(self._actuator, alpha, rate, acceleration))

    def _closed_loop(self, t, phi_ref, alpha, dt):
        """Advance the integral action over ``dt``; return (strain error, unlimited phi)."""
        taken, strain, _ = self._measurements.latest
        then, rate_then, _ = self._move.at(max(taken, self._move.start))
        x1, _, _ = geometry.derivatives(float(then))
        deviation, rate = self._predictor.predict(
            strain - float(geometry.strain(then)),
            self._measurements.rate() - x1 * float(rate_then) / geometry.REST_LENGTH,
            self._inputs, taken, t)
        error, rate_error = -deviation, -rate
        gain = sensitivity(float(alpha))
        feedback = gain * (self._settings['proportional_gain'] * error
                           + self._settings['derivative_gain'] * rate_error)
        phi_eq = equilibrium_phi(self._move.target)
        bound = FEEDBACK_AUTHORITY * self._gain * phi_eq
        clipped = min(max(feedback, -bound), bound)
        command = self._gain * phi_ref + clipped
        if not math.isfinite(command):
            return error, command
        limited = ((command >= self._phi_max and error > 0.0)
                   or (command <= 0.0 and error < 0.0) or clipped != feedback)
        if dt > 0.0 and not limited:
            limit = self._settings['integral_error_limit'] * self._target
            fed = min(max(error, -limit), limit)
            increment = self._settings['integral_gain'] * gain * fed / phi_eq * dt
            if increment > 0.0:
                ceiling = self._phi_max / max(phi_ref, phi_eq)
                self._gain = max(self._gain, min(self._gain + increment, ceiling))
            else:
                self._gain = max(self._gain + increment, 0.0)
        return error, self._gain * phi_ref + clipped


AUTOTUNE_STRAINS = (0.01, 0.05)
"""The operating range, strain, that autotune() designs for by default."""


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
