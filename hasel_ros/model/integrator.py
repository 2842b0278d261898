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
The compiled integrator of the equation of motion (eqs. 6-8), for any voltage history.

The public surface of the compiled model, in four modules:
hasel_ros.model.kernels (the equation of motion: geometry, the one
generalized force of every term, the pouch's capacitance and circuit; the
state and parameter layouts), hasel_ros.model.rodas4 (the RODAS4 method,
its step control and the location of a crossing within a step),
hasel_ros.model.stepping (advance() over a sample, the stops, the batch
drivers) and hasel_ros.model.compiled (where the kernels come from).  Here:
their names that Python uses, the ENTRY_POINTS (the kernels Python calls:
the ahead-of-time build's, hasel_ros.model.compiled, when there is one),
parameters() that packs an actuator's terms into the parameter array, the
state at rest, and warm_up().

Every kernel is compiled with numba (cache=True: compiled once per machine
and kept on disk) and releases the GIL (nogil), so that threads run kernels
on several cores at once (hasel_ros.model.ensemble); call warm_up() before
the first time-critical sample, or have tools/build_kernels.py build them
ahead of time (tools/setup.sh does), which loads at once and imports
neither numba nor scipy.
"""

import math

import numpy as np

from hasel_ros.model import compiled, dynamics, geometry, terms
from hasel_ros.model.actuator import LIQUID_PERMITTIVITY
from hasel_ros.model.compiled import AHEAD_OF_TIME, compiled_module_name, JIT_OPTIONS  # noqa: F401
from hasel_ros.model.kernels import (  # noqa: F401 (the public surface)
    acceleration,
    amplifier_current,
    capacitance,
    charged_jacobian,
    charged_rates,
    CONTACT_HIGH,
    CONTACT_LOW,
    CONTACT_NONE,
    generalized_force,
    jacobian,
    outputs,
    PARAM_ATOL,
    PARAM_CHARGE_ATOL,
    PARAM_CONDUCTANCE,
    PARAM_CURRENT_LIMIT,
    PARAM_ELECTROSTATIC,
    PARAM_FRINGE_CAPACITANCE,
    PARAM_FRINGE_RATIO,
    PARAM_GRAVITY,
    PARAM_LEAKAGE,
    PARAM_LENGTH,
    PARAM_RESTORING,
    PARAM_RTOL,
    PARAM_SIZE,
    PARAM_VISCOUS,
    PARAM_ZIPPED_CAPACITANCE,
    pouch_capacitance,
    RESTORING_SLOTS,
    shape,
    STATE_ALPHA,
    STATE_CHARGE,
    STATE_CONTACT,
    STATE_CURRENT,
    STATE_RATE,
    STATE_SIZE,
    STATE_STEP,
    STATE_STRAIN,
    STATE_STROKE,
    STATE_TIME,
    STATE_VELOCITY,
    STATE_VOLTAGE,
    update_outputs,
)
from hasel_ros.model.rodas4 import CHARGE_RTOL, rodas4_charged, rodas4_step  # noqa: F401
from hasel_ros.model.stepping import (  # noqa: F401
    advance,
    advance_each,
    advance_sample,
    FAILED,
    OK,
    run_histories,
    run_history,
    transition_times,
)

if terms.RESTORING_POWERS != RESTORING_SLOTS:
    raise ImportError(f'the kernels have {RESTORING_SLOTS} restoring-force slots, the terms '
                      f'{terms.RESTORING_POWERS} powers')

RTOL = 1e-6
"""Default relative local error target of a step."""

ATOL = 1e-10
"""Default absolute local error target, rad of alpha (see rodas4.attempt for alpha')."""

_ONE, _TWO = 'f8[:]', 'f8[:, :]'
ENTRY_POINTS = {
    'run_history': f'i8({_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE})',
    'run_histories': f'void({_TWO}, {_TWO}, {_ONE}, {_TWO}, {_TWO}, {_TWO}, {_TWO}, i8[:])',
    'advance_sample': f'i8({_ONE}, {_ONE}, f8, f8)',
    'advance_each': f'i8({_TWO}, {_TWO}, f8, {_ONE})',
    'update_outputs': f'void({_ONE}, {_ONE})',
    'pouch_capacitance': f'f8(f8, {_ONE})',
    'transition_times': f'void({_TWO}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_ONE}, {_TWO})',
}
"""The kernels that Python calls, and their numba signatures: what the ahead-of-time build has."""

if AHEAD_OF_TIME:
    globals().update({name: getattr(compiled.module, name) for name in ENTRY_POINTS})



CHARGE_ATOL = 1e-4
"""Absolute local error target of the charge, V times the zipped pouch's capacitance."""


def parameters(actuator, rtol=RTOL, atol=ATOL):
    """
    Return the parameter array of ``actuator`` (hasel_ros.model.actuator.Actuator).

    Its extensions are taken as one pouch's: for a stack, pass the stack's
    model_pouch (hasel_ros.model.actuator.PouchStack).
    """
    unit = actuator.coefficients(1.0)
    result = np.zeros(PARAM_SIZE)
    result[PARAM_GRAVITY] = unit.gravity
    result[PARAM_ELECTROSTATIC] = unit.electrostatic
    result[PARAM_VISCOUS] = unit.viscous
    result[PARAM_RTOL] = rtol
    result[PARAM_ATOL] = atol
    result[PARAM_LENGTH] = actuator.length
    for name, power in terms.force_terms():
        result[PARAM_RESTORING + power - 1] += (getattr(actuator, name)
                                                * actuator.length ** (power - 1)
                                                / actuator.load_mass)
    if actuator.charging:
        result[PARAM_CONDUCTANCE] = 1.0 / actuator.source_resistance
        result[PARAM_CURRENT_LIMIT] = actuator.current_limit or math.inf
        if actuator.leakage_resistance > 0.0:
            result[PARAM_LEAKAGE] = 1.0 / actuator.leakage_resistance
        zipped = actuator.zipped_capacitance
        result[PARAM_ZIPPED_CAPACITANCE] = 2.0 * zipped
        result[PARAM_FRINGE_CAPACITANCE] = (0.5 * dynamics.VACUUM_PERMITTIVITY
                                            * LIQUID_PERMITTIVITY * actuator.width)
        result[PARAM_FRINGE_RATIO] = (actuator.length * actuator.relative_permittivity
                                      / (actuator.effective_thickness * LIQUID_PERMITTIVITY))
        result[PARAM_CHARGE_ATOL] = CHARGE_ATOL * zipped
    return result


def rest_state(first_step):
    """Return the state at rest, unzipped, uncharged, at time 0; ``first_step`` s: first trial."""
    result = np.zeros(STATE_SIZE)
    result[STATE_ALPHA] = geometry.ALPHA_UNZIPPED
    result[STATE_STEP] = first_step
    result[STATE_CONTACT] = CONTACT_LOW
    result[STATE_VOLTAGE] = result[STATE_CURRENT] = math.nan
    return result


def _warm_up_parameters():
    """Parameters of a small charged actuator: the kernels' every path, for warm_up."""
    result = np.zeros((1, PARAM_SIZE))
    result[0, :PARAM_RESTORING] = (245.0, 1e-5, 10.0, RTOL, ATOL, 0.04)
    result[0, PARAM_CONDUCTANCE:] = (1e-6, math.inf, 0.0, 1e-9, 1e-12, 100.0, 1e-13)
    return result


def warm_up(batch=False):
    """
    Compile, or load from the on-disk cache, the kernels of the stepper (and of the batch).

    The first call of a kernel in a process otherwise does it: seconds with a
    cold cache, a fraction of a second with a warm one, nothing with the
    ahead-of-time build (AHEAD_OF_TIME).  Call it before the first
    time-critical sample.
    """
    params = _warm_up_parameters()
    states = rest_state(1e-4)[np.newaxis, :]
    times = np.array([0.0, 1e-3])
    volts = np.full((1, 2), 6e3)
    out = np.empty((3, 1, 2))
    outputs(geometry.ALPHA_UNZIPPED, 0.0, 0.04)
    pouch_capacitance(1.0, params[0])
    run_history(states[0], params[0], times, volts[0], out[0, 0], out[1, 0], out[2, 0])
    advance_sample(states[0], params[0], 1e-3, 6e3)
    if batch:
        failures = np.empty(1, dtype=np.int64)
        run_histories(states, params, times, volts, out[0], out[1], out[2], failures)
        advance_each(states, params, 1e-3, volts[:, 0])
        level = np.array([0.5])
        transition_times(params, volts[:, 0] ** 2, level, level, level, level, level,
                         np.empty((1, 2)))


def warm_up_batch_stepper():
    """
    Compile (or load) only the kernels that hasel_ros.model.ensemble.BatchSimulator steps with.

    What the plant needs before its first sample: a fraction of warm_up(batch=True).
    """
    params = _warm_up_parameters()
    states = rest_state(1e-4)[np.newaxis, :]
    update_outputs(states[0], params[0])
    advance_each(states, params, 1e-3, np.array([6e3]))
