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
The model's extensions at one voltage: whether the actuator can move, and its step times.

check_can_move() refuses an operating point at which the extensions hold
the actuator still (the leakage through the series resistance or the current
limit keeps the pouch's voltage below the zipping threshold) or nearly so (a
stiffness, or another mechanical term, that leaves less than MIN_MOTION of
the load-only stroke).
transition_times() gives the rise and fall times of a charging pouch
(series resistance or current limit) by simulating its step response with
the compiled integrator in chunks, bounded in simulated time by TIME_LIMIT
time scales (time_scale(): the mechanical one, the RC time and the
current-limited charging time); hasel_ros.model.prediction.check_charging
refuses a charging time beyond MAX_RC_RATIO tau_i.
"""

import math

import numpy as np

from hasel_ros.model import geometry, integrator, terms, transitions
from hasel_ros.model.actuator import ACTUATOR_SETTINGS
from hasel_ros.model.simulator import FIRST_STEP, SimulationError

MIN_MOTION = 0.01
"""Least share of the load-only equilibrium strain that a stiffness must leave the actuator."""

TIME_LIMIT = 1e3
"""Simulated-time bound of one transition, in time_scale() units."""

MAX_RC_RATIO = 1e4
"""
Largest charging time (RC, or C V / current_limit) in units of tau_i that is simulated.

The step response is sampled at time_scale() / (64 REFINE) where it crosses a level;
beyond 1e4 tau_i of charging those samples are coarser than the mechanics (tau_i),
and finer ones would need more than the budget of CHUNK samples per time_scale() / 64.
"""

CHUNK = 256
"""Samples per chunk of the step response; a chunk is time_scale() / 64 long."""

REFINE = 256
"""Sub-samples of the chunk's sample interval in which a crossing is located."""


class CannotMove(ValueError):
    """The extensions hold the actuator (nearly) still at this voltage: nothing to simulate."""


def check_can_move(actuator, voltage=None):
    """
    Raise CannotMove if the extensions keep ``actuator`` still at ``voltage`` (V).

    ``voltage`` defaults to the amplitude; one below the zipping threshold of
    the paper's model is not refused here (the model then does not move).
    """
    voltage = abs(actuator.amplitude if voltage is None else voltage)
    threshold = actuator.voltage_for_phi(geometry.PHI_ZIPPING_THRESHOLD)
    if voltage <= threshold:
        return
    settled = abs(actuator.settled_voltage(voltage))
    if settled <= threshold:
        cause = (f'the current limit {actuator.current_limit:g} A through the leakage '
                 f'{actuator.leakage_resistance:g} Ohm' if actuator.current_limit > 0.0 and
                 settled < voltage * actuator.leakage_resistance
                 / (actuator.leakage_resistance + actuator.source_resistance)
                 else f'the leakage {actuator.leakage_resistance:g} Ohm against the series '
                      f'resistance {actuator.series_resistance:g} Ohm')
        raise CannotMove(f'at {voltage:g} V {cause} holds the pouch at {settled:.4g} V, below '
                         f'its zipping threshold of {threshold:.4g} V: the actuator cannot move')
    free = float(geometry.equilibrium_strain(actuator.phi(settled)))
    elastic = actuator.equilibrium_strain(voltage)
    if elastic < MIN_MOTION * free:
        springs = ' and '.join(f'the {name} {getattr(actuator, name):g} '
                               f'{ACTUATOR_SETTINGS[name].unit}'
                               for name, _ in terms.force_terms() if getattr(actuator, name))
        raise CannotMove(f'at {voltage:g} V {springs} holds the '
                         f'strain at {elastic:.3g}, {elastic / free * 1e2:.2g} % of the '
                         f'{free:.3g} the load alone allows: the actuator cannot move')


def capacitance_parameters(actuator):
    """
    Return the parameter array of ``actuator`` with its capacitance terms, F.

    integrator.pouch_capacitance(alpha, it) is one pouch's capacitance; the
    terms depend on the geometry and the films alone, so an ideal source's
    actuator gets them too (as if charged through 1 Ohm).
    """
    return integrator.parameters(
        actuator.with_values(series_resistance=actuator.series_resistance or 1.0))


def pouch_capacitance(actuator, alpha):
    """One pouch's capacitance at ``alpha`` (rad), F: zipped and unzipped parts (doc/model.md)."""
    return integrator.pouch_capacitance(alpha, capacitance_parameters(actuator))


def charging_time(actuator, voltage=None):
    """Return the charging time at ``voltage`` (V): R C and C V / current_limit at e_eq, s."""
    voltage = abs(actuator.amplitude if voltage is None else voltage)
    params = integrator.parameters(actuator)
    alpha = geometry.equilibrium_alpha(actuator.phi(actuator.settled_voltage(voltage)),
                                       actuator.elastic_ratio)
    capacitance = integrator.pouch_capacitance(alpha, params)
    result = actuator.source_resistance * capacitance
    if actuator.current_limit > 0.0:
        result += capacitance * voltage / actuator.current_limit
    return result


def time_scale(actuator, voltage=None):
    """Time scale of the step response, s: (1 + 24 eta tau_v / tau_i) tau_i + charging_time()."""
    return ((1.0 + 24.0 * actuator.eta * actuator.tau_ratio) * actuator.tau_inertial
            + charging_time(actuator, voltage))


def _first_crossing(state, params, voltage, level, rising, dt, limit):
    """Advance ``state`` under ``voltage`` to the strain ``level``: the time, s, or NaN."""
    times = np.arange(CHUNK + 1) * dt
    volts = np.full(CHUNK + 1, float(voltage))
    stroke, velocity, strain = (np.empty(CHUNK + 1) for _ in range(3))
    elapsed = 0.0
    while elapsed < limit:
        start = state.copy()
        if integrator.run_history(state, params, times, volts, stroke, velocity, strain) >= 0:
            raise SimulationError(f'integrator failed after t = {elapsed:.6g} s')
        reached = strain >= level if rising else strain <= level
        if reached.any():
            k = max(int(np.argmax(reached)), 1)
            return elapsed + _refine(start, params, volts, times[k - 1], dt, level, rising)
        elapsed += CHUNK * dt
    return math.nan


def _refine(state, params, volts, before, dt, level, rising):
    """Re-run from ``state`` to ``before`` s, then locate the crossing within one ``dt``."""
    if before > 0.0:
        integrator.run_history(state, params, np.array([0.0, before]), volts[:2],
                               *(np.empty(2) for _ in range(3)))
    times = np.linspace(0.0, dt, REFINE + 1)
    strain = np.empty(REFINE + 1)
    integrator.run_history(state, params, times, np.full(REFINE + 1, volts[0]),
                           np.empty(REFINE + 1), np.empty(REFINE + 1), strain)
    crossing = transitions.first_crossing(times, strain, 0.0, level, rising)
    return before + (dt if crossing is None else crossing)


def transition_times(actuator, voltage=None):
    """
    Return (t_rise, t_fall), s, of a charging ``actuator`` (one pouch) at ``voltage`` (V).

    The rise from rest, unzipped and uncharged, to 0.9 e_eq; the fall from
    rest at the equilibrium, charged to the settled voltage, at 0 V, to
    0.1 e_eq; e_eq honours the stiffness and the leakage.  NaN past
    TIME_LIMIT time scales (hasel_ros.model.prediction.check_charging refuses a
    charging time beyond MAX_RC_RATIO tau_i).
    """
    voltage = actuator.amplitude if voltage is None else voltage
    params = integrator.parameters(actuator)
    settled = actuator.settled_voltage(voltage)
    alpha_eq = geometry.equilibrium_alpha(actuator.phi(settled), actuator.elastic_ratio)
    e_eq = float(geometry.strain(alpha_eq))
    scale = time_scale(actuator, voltage)
    dt, limit = scale / 64.0, TIME_LIMIT * scale
    state = integrator.rest_state(FIRST_STEP * actuator.tau_inertial)
    rise = _first_crossing(state, params, voltage, transitions.RISE_FRACTION * e_eq, True, dt,
                           limit)
    state = integrator.rest_state(FIRST_STEP * actuator.tau_inertial)
    state[integrator.STATE_ALPHA] = alpha_eq
    state[integrator.STATE_CONTACT] = (integrator.CONTACT_HIGH if alpha_eq == geometry.ALPHA_ZIPPED
                                       else integrator.CONTACT_NONE)
    state[integrator.STATE_CHARGE] = settled * integrator.pouch_capacitance(alpha_eq, params)
    fall = _first_crossing(state, params, 0.0, transitions.FALL_FRACTION * e_eq, False, dt,
                           limit)
    return rise, fall
