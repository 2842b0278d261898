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
The drivers of the compiled model: advance a state over samples, at rest on a stop too.

advance() steps one actuator's state (hasel_ros.model.kernels' layout) over
one sample under the held voltage with RODAS4 (hasel_ros.model.rodas4),
the step size controlled to a local error target and carried from sample
to sample, so a new voltage at every sample costs no restart: a step is
only cut short at the end of a sample.  Stops: a step that leaves
[alpha0, pi/2] is cut back to the impact, found on the step's cubic
Hermite interpolant and refined by Newton on the step length; the shell
then rests (alpha' = 0) until the static force under the held voltage
pulls it away from the stop.  With the charge (PARAM_CONDUCTANCE > 0)
every step is a 3x3 RODAS4 step, and on a stop the charge goes on alone
until the force pulls the shell away, at the located instant.  Then the
batch entry points (run_history, run_histories, advance_each,
transition_times) that Python calls through hasel_ros.model.integrator.
"""

import math

from hasel_ros.model.compiled import jit
from hasel_ros.model.kernels import (
    _LOW,
    amplifier_current,
    capacitance,
    CONTACT_HIGH,
    CONTACT_LOW,
    CONTACT_NONE,
    held_charged,
    held_on_stop,
    PARAM_CONDUCTANCE,
    PARAM_ELECTROSTATIC,
    STATE_ALPHA,
    STATE_CHARGE,
    STATE_CONTACT,
    STATE_CURRENT,
    STATE_RATE,
    STATE_STEP,
    STATE_STRAIN,
    STATE_STROKE,
    STATE_TIME,
    STATE_VELOCITY,
    update_outputs,
)
from hasel_ros.model.rodas4 import (
    attempt,
    attempt_charged,
    crossing,
    interpolated_crossing,
    rodas4_charged,
    step_factor,
    stop_crossed,
)

OK, FAILED = 0, 1
"""Status returned by advance()."""

MAX_STEPS = 10_000_000
"""Steps, accepted or not, after which one advance() gives up."""


@jit
def advance(state, params, dt, voltage):
    """
    Advance ``state`` by ``dt`` (s) under the amplifier's held ``voltage`` (V).

    The state array is updated in place only on success; returns OK or
    FAILED (no finite step could be taken).
    """
    if params[PARAM_CONDUCTANCE] > 0.0:
        return advance_charged(state, params, dt, voltage)
    return advance_ideal(state, params, dt, voltage)


@jit
def advance_ideal(state, params, dt, voltage):
    """advance() of an ideal source (the paper's model, the mechanical terms): alpha, alpha'."""
    t = state[STATE_TIME]
    alpha = state[STATE_ALPHA]
    rate = state[STATE_RATE]
    h = state[STATE_STEP]
    contact = state[STATE_CONTACT]
    k_e = params[PARAM_ELECTROSTATIC] * (voltage * voltage)
    target = t + dt
    rejected = False
    steps = 0
    while t < target:
        if contact != CONTACT_NONE:
            if held_on_stop(alpha, contact, k_e, params):
                t = target
                break
            contact = CONTACT_NONE
        steps += 1
        if steps > MAX_STEPS or not h > 0.0:
            return FAILED
        remaining = target - t
        clipped = h >= remaining
        length = remaining if clipped else h
        alpha_new, rate_new, error = attempt(alpha, rate, length, k_e, params)
        if not error <= 1.0:        # also NaN
            h = length * step_factor(error, False)
            rejected = True
            continue
        factor = step_factor(error, rejected)
        rejected = False
        proposal = length * factor
        h = max(h, proposal) if clipped and factor >= 1.0 else proposal
        stop, beyond = stop_crossed(alpha, rate, alpha_new, rate_new, length)
        if stop == 0.0:
            t = target if clipped else t + length
            alpha, rate = alpha_new, rate_new
            continue
        if alpha == stop:
            # Pulled away, yet back on the stop within the step: shorter steps,
            # down to a rounding error, then it stays on the stop.
            if length > 1e-12 * (1.0 + abs(t)):
                h = 0.5 * length
                continue
            t = target
        else:
            impact = crossing(alpha, rate, alpha_new, rate_new, length, stop, beyond, k_e,
                              params)
            t = target if clipped and impact >= length else t + impact
        alpha, rate = stop, 0.0
        contact = CONTACT_LOW if stop == _LOW else CONTACT_HIGH
    _store(state, t, alpha, rate, h, contact)
    return OK


@jit
def _release(alpha, charge, length, voltage, params, contact):
    """Return (time s within a frozen step, Q C there) when the charge lifts the shell off."""
    lo, hi = 0.0, length
    for _ in range(48):
        middle = 0.5 * (lo + hi)
        if held_charged(alpha, rodas4_charged(alpha, 0.0, charge, middle, voltage, params,
                                               True)[2], contact, params):
            lo = middle
        else:
            hi = middle
    return hi, rodas4_charged(alpha, 0.0, charge, hi, voltage, params, True)[2]


@jit
def _impact_charged(alpha, rate, charge, alpha_end, rate_end, h, level, beyond, voltage,
                    params):
    """(Step length s to the first crossing of ``level`` rad, Q C there); see rodas4.crossing."""
    length = interpolated_crossing(alpha, rate, alpha_end, rate_end, h, level, beyond)
    for _ in range(8):
        a, b, q, _, _, _, _ = rodas4_charged(alpha, rate, charge, length, voltage, params, False)
        miss = a - level
        if abs(miss) <= 1e-14 or b == 0.0:
            break
        length = min(max(length - miss / b, 1e-3 * length), h)
    return length, rodas4_charged(alpha, rate, charge, length, voltage, params, False)[2]


@jit
def advance_charged(state, params, dt, voltage):
    """advance() of the charged model: (alpha, alpha', Q), the charge moving on a stop too."""
    t, alpha, rate = state[STATE_TIME], state[STATE_ALPHA], state[STATE_RATE]
    h, contact, charge = state[STATE_STEP], state[STATE_CONTACT], state[STATE_CHARGE]
    target = t + dt
    rejected = False
    steps = 0
    while t < target:
        if contact != CONTACT_NONE and not held_charged(alpha, charge, contact, params):
            contact = CONTACT_NONE
        steps += 1
        if steps > MAX_STEPS or not h > 0.0:
            return FAILED
        remaining = target - t
        clipped = h >= remaining
        length = remaining if clipped else h
        frozen = contact != CONTACT_NONE
        alpha_new, rate_new, charge_new, error = attempt_charged(
            alpha, rate, charge, length, voltage, params, frozen)
        if not error <= 1.0:        # also NaN
            h = length * step_factor(error, False)
            rejected = True
            continue
        factor = step_factor(error, rejected)
        rejected = False
        proposal = length * factor
        h = max(h, proposal) if clipped and factor >= 1.0 else proposal
        end = target if clipped else t + length
        if frozen:
            if not held_charged(alpha, charge_new, contact, params):
                length, charge_new = _release(alpha, charge, length, voltage, params, contact)
                end = target if clipped and length >= remaining else t + length
                contact = CONTACT_NONE
            t, charge = end, charge_new
            continue
        stop, beyond = stop_crossed(alpha, rate, alpha_new, rate_new, length)
        if stop == 0.0:
            t, alpha, rate, charge = end, alpha_new, rate_new, charge_new
            continue
        if alpha == stop:
            # Lifted, yet back on the stop within the step: it rests over the step.
            t, charge = end, charge_new
        else:
            impact, charge = _impact_charged(alpha, rate, charge, alpha_new, rate_new, length,
                                             stop, beyond, voltage, params)
            t = target if clipped and impact >= length else t + impact
        alpha, rate = stop, 0.0
        contact = CONTACT_LOW if stop == _LOW else CONTACT_HIGH
    _store(state, t, alpha, rate, h, contact)
    state[STATE_CHARGE] = charge
    state[STATE_CURRENT] = amplifier_current(voltage, charge / capacitance(alpha, params)[0],
                                             params)
    return OK


@jit
def _store(state, t, alpha, rate, h, contact):
    """Write time (s), alpha (rad), rate (rad/s), step (s) and contact into ``state``."""
    state[STATE_TIME] = t
    state[STATE_ALPHA] = alpha
    state[STATE_RATE] = rate
    state[STATE_STEP] = h
    state[STATE_CONTACT] = contact


@jit
def advance_sample(state, params, dt, voltage):
    """Call advance() under ``voltage`` (V), then update_outputs(); return advance()'s status."""
    status = advance(state, params, dt, voltage)
    update_outputs(state, params)
    return status


@jit
def run_history(state, params, times, voltages, stroke, velocity, strain):
    """
    Sample the model at ``times`` (s), holding voltages[k] (V) over [t_k, t_k+1).

    Writes stroke (m), velocity (m/s) and strain at every time, starting from
    ``state`` at times[0]; returns -1, or the sample k whose advance failed.
    """
    update_outputs(state, params)
    for k in range(times.size):
        if k > 0 and advance_sample(state, params, times[k] - times[k - 1],
                                    voltages[k - 1]) != OK:
            return k - 1
        stroke[k] = state[STATE_STROKE]
        velocity[k] = state[STATE_VELOCITY]
        strain[k] = state[STATE_STRAIN]
    return -1


@jit
def run_histories(states, params, times, voltages, stroke, velocity, strain, failures):
    """run_history() for every actuator (row); failures[i] is its return."""
    for i in range(states.shape[0]):
        failures[i] = run_history(states[i], params[i], times, voltages[i],
                                  stroke[i], velocity[i], strain[i])


@jit
def advance_each(states, params, dt, voltages):
    """advance_sample() for every actuator (row) on one core; returns how many failed."""
    failed = 0
    for i in range(states.shape[0]):
        failed += advance_sample(states[i], params[i], dt, voltages[i])
    return failed


@jit
def first_passage(alpha, params, squared_voltage, level, time_limit, first_step):
    """
    Time (s) from rest at ``alpha`` (rad) to the first crossing of ``level`` (rad).

    The voltage (its square, V^2) is held; NaN when the crossing is not reached
    within ``time_limit`` s.  The level must lie between alpha and the stop
    that the motion heads for, so no stop is met on the way.
    """
    k_e = params[PARAM_ELECTROSTATIC] * squared_voltage
    rising = level > alpha
    rate = 0.0
    t = 0.0
    h = first_step
    rejected = False
    for _ in range(MAX_STEPS):
        if not (t < time_limit and h > 0.0):
            break
        alpha_new, rate_new, error = attempt(alpha, rate, h, k_e, params)
        if not error <= 1.0:
            h *= step_factor(error, False)
            rejected = True
            continue
        if alpha_new >= level if rising else alpha_new <= level:
            return t + crossing(alpha, rate, alpha_new, rate_new, h, level, 1.0, k_e, params)
        t += h
        alpha, rate = alpha_new, rate_new
        h *= step_factor(error, rejected)
        rejected = False
    return math.nan


@jit
def transition_times(params, squared_voltages, alpha_eq, rise_levels, fall_levels,
                     time_limits, first_steps, out):
    """
    Rise and fall times (s) of every actuator (row of params).

    The rise runs from rest, unzipped, under the voltage to rise_levels; the
    fall from rest at alpha_eq, at 0 V, down to fall_levels (rad).  Row i of
    ``out`` gets (t_R, t_F); NaN past time_limits[i].
    """
    for i in range(params.shape[0]):
        out[i, 0] = first_passage(_LOW, params[i], squared_voltages[i], rise_levels[i],
                                  time_limits[i], first_steps[i])
        out[i, 1] = first_passage(alpha_eq[i], params[i], 0.0, fall_levels[i],
                                  time_limits[i], first_steps[i])
