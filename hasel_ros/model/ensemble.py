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
Many actuators at once, each with its own parameters and its own voltage history.

The integrator is hasel_ros.model.integrator's, actuator by actuator exactly as
hasel_ros.model.simulator steps one, compiled, with the actuators split over one
thread per core (the kernels release the GIL):
simulate_batch() for whole histories, BatchSimulator for a plant that steps
several actuators sample by sample, transition_times() for the model's rise
and fall times of many actuators (the sweep executable's), and
normalized_transition_times() for them in units of tau_i, at (phi, damping):
the package's one solver of the transitions (hasel_ros.model.prediction's direct
simulation outside its table).  simulate_batch() also takes a
concurrent.futures.Executor, to spread the actuators over processes or
machines (hasel_ros.parallel).  Call warm_up(batch=True)
(hasel_ros.model.integrator) before time-critical use.
"""

from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
import math
import os

import numpy as np

from hasel_ros.model import geometry, integrator, transitions
from hasel_ros.model.simulator import (
    ActuatorState,
    check_history,
    FIRST_STEP,
    SimulationError,
    Trajectory,
)
from hasel_ros.parallel import run_pieces, spans

_SAMPLE_FIELDS = len(ActuatorState._fields)
# The state array starts with the fields of an ActuatorState, in order.

PARALLEL_MIN = 64
"""From this many actuators on, BatchSimulator.advance() uses all cores."""


@lru_cache(maxsize=1)
def _pool():
    return ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                              thread_name_prefix='hasel_ros.model.ensemble')


def _on_all_cores(kernel, rows, *arguments, shared=()):
    """
    Call kernel(*arguments) on blocks of ``rows`` rows, one block per core, and wait.

    Array arguments are split by rows, but for the positions in ``shared``
    and scalars, passed whole.  Returns the kernels' results, a list.
    """
    if rows < PARALLEL_MIN:
        return [kernel(*arguments)]
    cores = min(os.cpu_count() or 1, rows)
    if cores <= 1:
        return [kernel(*arguments)]
    edges = np.linspace(0, rows, cores + 1).astype(int)

    def block(a, b):
        return [x[a:b] if isinstance(x, np.ndarray) and i not in shared else x
                for i, x in enumerate(arguments)]

    futures = [_pool().submit(kernel, *block(a, b)) for a, b in zip(edges[:-1], edges[1:])]
    return [f.result() for f in futures]


def _parameters(actuators, rtol):
    return np.array([integrator.parameters(a, rtol) for a in actuators]).reshape(
        len(actuators), integrator.PARAM_SIZE)


def _rest_states(actuators, params=None):
    states = np.array([integrator.rest_state(FIRST_STEP * a.tau_inertial)
                       for a in actuators]).reshape(len(actuators), integrator.STATE_SIZE)
    for state, row in zip(states, () if params is None else params):
        integrator.update_outputs(state, row)
    return states


class BatchSimulator:
    """
    Several actuators advanced together, one sample at a time, each under its own voltage.

    All start at rest, unzipped, at time 0; actuator i is stepped exactly as an
    ActuatorSimulator of actuators[i] would be.
    """

    def __init__(self, actuators, rtol=integrator.RTOL):
        """Create the simulator of a sequence of hasel_ros.model.actuator.Actuator."""
        self._actuators = list(actuators)
        if not self._actuators:
            raise ValueError('a batch needs at least one actuator')
        self._rtol = rtol
        self._params = _parameters(self._actuators, rtol)
        self.reset()

    @property
    def actuators(self):
        """The simulated actuators' parameters, a tuple."""
        return tuple(self._actuators)

    @property
    def time(self):
        """Simulated time, s (the same for every actuator)."""
        return float(self._states[0, integrator.STATE_TIME])

    def reset(self, index=None):
        """
        Return every actuator to rest (unzipped, zero velocity, 0 V) at time 0.

        With ``index``, only that actuator, and the time goes on.
        """
        if index is None:
            self._states = _rest_states(self._actuators, self._params)
            return
        time = self.time
        self._states[index] = integrator.rest_state(
            FIRST_STEP * self._actuators[index].tau_inertial)
        self._states[index, integrator.STATE_TIME] = time
        integrator.update_outputs(self._states[index], self._params[index])

    def set_actuator(self, index, actuator, reset=True, voltage=0.0):
        """
        Change actuator ``index``'s parameters; with ``reset`` it returns to rest.

        Without reset its motion goes on from the present state (meant for a
        new load mass, which leaves the geometry as it is); a pouch that now
        charges and did not starts at the ``voltage`` (V) it held.
        """
        was_charging = self._params[index, integrator.PARAM_CONDUCTANCE] > 0.0
        self._actuators[index] = actuator
        self._params[index] = integrator.parameters(actuator, self._rtol)
        if reset:
            self.reset(index)
            return
        state = self._states[index]
        if actuator.charging and not was_charging:
            state[integrator.STATE_CHARGE] = voltage * integrator.pouch_capacitance(
                state[integrator.STATE_ALPHA], self._params[index])
        integrator.update_outputs(state, self._params[index])

    def electrical(self):
        """
        Return (voltage V, current A) arrays: each pouch's voltage and the current into it.

        NaN for an ideal source (no series resistance, no current limit).
        """
        return (self._states[:, integrator.STATE_VOLTAGE].copy(),
                self._states[:, integrator.STATE_CURRENT].copy())

    def state(self):
        """Return the present state as an ActuatorState of arrays (one entry per actuator)."""
        time, *fields = self._states[:, :_SAMPLE_FIELDS].T.copy()
        return ActuatorState(float(time[0]), *fields)

    def advance(self, dt, voltages):
        """Hold voltages[i] (V) on actuator i for ``dt`` (s, > 0); return the state at the end."""
        dt = float(dt)
        voltages = np.asarray(voltages, dtype=float)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'time step must be finite and positive, got {dt!r} s')
        if voltages.shape != (len(self._actuators),) or not np.isfinite(voltages).all():
            raise ValueError(f'voltages must be {len(self._actuators)} finite values, V')
        states = self._states.copy()
        failed = (integrator.advance_each(states, self._params, dt, voltages)
                  if len(states) < PARALLEL_MIN else
                  sum(_on_all_cores(integrator.advance_each, len(states), states,
                                    self._params, dt, voltages)))
        if failed:
            raise SimulationError(f'integrator failed after t = {self.time:.6g} s')
        self._states = states
        return self.state()

    def advance_through(self, times, voltages):
        """
        Hold voltages[i] (V) on actuator i through ``times`` (s, increasing).

        Return (stroke m, velocity m/s), arrays (n_actuators, len(times)): the
        state at each time, as advance() to each in turn gives it, in one
        compiled run (the present state at a time not after ``time``); the
        state ends at the last time.
        """
        times = np.asarray(times, dtype=float)
        present = int(np.count_nonzero(times <= self.time))
        times = np.concatenate(([self.time], times[present:]))
        voltages = np.asarray(voltages, dtype=float)
        if not (np.isfinite(times).all() and (np.diff(times) > 0.0).all()):
            raise ValueError('times must be finite and increase, s')
        if voltages.shape != (len(self._actuators),) or not np.isfinite(voltages).all():
            raise ValueError(f'voltages must be {len(self._actuators)} finite values, V')
        states = self._states.copy()
        shape = (len(states), times.size)
        stroke, velocity, strain = np.empty(shape), np.empty(shape), np.empty(shape)
        failures = np.empty(len(states), dtype=np.int64)
        _on_all_cores(integrator.run_histories, len(states), states, self._params, times,
                      np.repeat(voltages[:, None], times.size, axis=1), stroke, velocity,
                      strain, failures, shared=(2,))
        if (failures >= 0).any():
            raise SimulationError(f'integrator failed after t = {self.time:.6g} s')
        self._states = states
        return (np.concatenate((np.repeat(stroke[:, :1], present, axis=1), stroke[:, 1:]), axis=1),
                np.concatenate((np.repeat(velocity[:, :1], present, axis=1), velocity[:, 1:]),
                               axis=1))


PIECE_ACTUATORS = 64
"""Actuators in one task of simulate_batch() on an executor."""


def _histories(times, rtol, piece):
    """
    Run piece = (actuators, voltages) from rest: (stroke, velocity, strain, failures).

    Arrays (n, n_samples), m, m/s, -; failures[i] >= 0 is the sample after
    which actuator i failed, -1 when it did not.  A task of simulate_batch().
    """
    actuators, voltages = piece
    shape = voltages.shape
    stroke, velocity, strain = np.empty(shape), np.empty(shape), np.empty(shape)
    failures = np.empty(len(actuators), dtype=np.int64)
    _on_all_cores(integrator.run_histories, len(actuators), _rest_states(actuators),
                  _parameters(actuators, rtol), times, voltages, stroke, velocity,
                  strain, failures, shared=(2,))
    return stroke, velocity, strain, failures


def simulate_batch(actuators, times, voltages, rtol=integrator.RTOL, executor=None):
    """
    Simulate each actuator from rest at times[0], actuator i under voltages[i, k] on [t_k, t_k+1).

    ``times`` (s, strictly increasing) is shared, ``voltages`` (V) has one
    row per actuator.  Returns a Trajectory whose stroke, velocity, strain and
    voltage are arrays (n_actuators, n_samples); row i equals
    hasel_ros.model.simulator.simulate(actuators[i], times, voltages[i]).
    With a concurrent.futures.Executor, PIECE_ACTUATORS actuators a task
    (hasel_ros.parallel); the result is the same to the bit.
    """
    actuators = list(actuators)
    times, voltages = check_history(times, voltages)
    if voltages.shape != (len(actuators), times.size):
        raise ValueError(f'voltages must be an array ({len(actuators)}, {times.size}): one '
                         'row per actuator, one column per time')
    if executor is None:
        stroke, velocity, strain, failures = _histories(times, rtol, (actuators, voltages))
    else:
        pieces = [(actuators[rows.start:rows.stop], voltages[rows.start:rows.stop])
                  for rows in spans(len(actuators), PIECE_ACTUATORS)]
        parts = run_pieces(_histories, pieces, times, rtol, executor=executor)
        stroke, velocity, strain, failures = (np.concatenate(arrays) for arrays in zip(*parts))
    failed = np.flatnonzero(failures >= 0)
    if failed.size:
        raise SimulationError(f'integrator failed on actuator {failed[0]} after t = '
                              f'{times[failures[failed[0]]]:.6g} s')
    return Trajectory(time=times, voltage=voltages, stroke=stroke, velocity=velocity,
                      strain=strain)


TIME_LIMIT = 1e3
"""
Simulated-time bound of one transition, in units of (1 + 24 eta tau_v / tau_i) tau_i.

The rise and the fall of the model last at most a few (1 + 24 eta tau_v / tau_i)
tau_i; a transition not over by this bound is reported as NaN.  It bounds the
run time too, with the integrator's step limit as the last resort: its steps
are sized by the motion (measured: <= 7 ms a point over the range of
hasel_ros.model.prediction.predict()).
"""


def _transition_times(params, squared_voltages, phi, damping, tau_i, time_limit, kappa=None):
    """
    Rise and fall times, an array (n, 2), in the time unit of ``params`` (one row per point).

    Row i: the actuator of params[i] under squared_voltages[i] (V^2), at
    dimensionless voltage phi[i], damping number damping[i] and stiffness
    ratio kappa[i] (None: none), tau_i[i] in that unit; NaN below the zipping
    threshold and past time_limit (None: TIME_LIMIT) (1 + 24 damping) tau_i.
    """
    zips = phi > geometry.PHI_ZIPPING_THRESHOLD
    kappa = np.zeros(phi.shape) if kappa is None else kappa
    alpha_eq = np.array([geometry.equilibrium_alpha(p, k)
                         for p, k in zip(np.where(zips, phi, 1.0), kappa)],
                        dtype=float).reshape(phi.shape)
    e_eq = geometry.strain(alpha_eq)
    limit = TIME_LIMIT if time_limit is None else time_limit
    out = np.empty((phi.size, 2))
    _on_all_cores(
        integrator.transition_times, phi.size, params, squared_voltages, alpha_eq,
        geometry.alpha_at_strain(transitions.RISE_FRACTION * e_eq),
        geometry.alpha_at_strain(transitions.FALL_FRACTION * e_eq),
        limit * (1.0 + 24.0 * damping) * tau_i, FIRST_STEP * tau_i, out)
    out[~zips] = np.nan
    return out


def transition_times(actuators, voltages=None, rtol=integrator.RTOL, time_limit=None):
    """
    Return the model's (t_rise, t_fall) of every actuator, two arrays in s.

    The rise from rest, unzipped, under the voltage (V, default: each
    actuator's amplitude) to 90 % of e_eq; the fall from rest at the zipped
    equilibrium, at 0 V, to 10 % of e_eq; crossings located within the step.
    NaN below the zipping threshold, and where a transition takes longer than
    time_limit (None: TIME_LIMIT) (1 + 24 eta tau_v / tau_i) tau_i.  With a
    stiffness, e_eq is its equilibrium's; a charging actuator (series
    resistance, current limit) is simulated by hasel_ros.model.charging.
    """
    from hasel_ros.model import charging
    actuators = list(actuators)
    if voltages is None:
        voltages = [a.amplitude for a in actuators]
    voltages = np.asarray(voltages, dtype=float).reshape(len(actuators))
    out = _transition_times(
        _parameters(actuators, rtol), voltages * voltages,
        np.array([a.phi(v) for a, v in zip(actuators, voltages)]),
        np.array([a.eta * a.tau_ratio for a in actuators]),
        np.array([a.tau_inertial for a in actuators]), time_limit,
        np.array([a.elastic_ratio for a in actuators]))
    for i, (actuator, voltage) in enumerate(zip(actuators, voltages)):
        if actuator.charging and actuator.phi(voltage) > geometry.PHI_ZIPPING_THRESHOLD:
            out[i] = charging.transition_times(actuator, voltage)
    return out[:, 0], out[:, 1]


def normalized_transition_times(phi, damping, rtol=integrator.RTOL, time_limit=None):
    """
    Return the model's (t_R / tau_i, t_F / tau_i) at (phi, damping), two arrays.

    ``damping`` is eta * tau_v / tau_i (>= 0); phi and damping broadcast.  The
    same transitions as transition_times(), of the normalized equation of
    motion (k_g = 1, k_e = phi / 4, k_v = 24 damping, time in tau_i), with the
    local error held to ``rtol`` of the travel alpha_eq - alpha0 rather than of
    alpha: near the zipping threshold the travel is a small part of alpha, and
    a tolerance on alpha alone would leave the rise time wrong by up to 1 %.
    NaN below the zipping threshold and past time_limit (None: TIME_LIMIT)
    (1 + 24 damping) tau_i.
    """
    phi, damping = np.broadcast_arrays(np.asarray(phi, dtype=float),
                                       np.asarray(damping, dtype=float))
    shape = phi.shape
    phi, damping = phi.ravel(), damping.ravel()
    alpha_eq = np.asarray(geometry.equilibrium_alpha(phi), dtype=float).reshape(phi.shape)
    travel = np.where(phi > geometry.PHI_ZIPPING_THRESHOLD,
                      (alpha_eq - geometry.ALPHA_UNZIPPED) / alpha_eq, 1.0)
    params = np.zeros((phi.size, integrator.PARAM_SIZE))
    params[:, integrator.PARAM_GRAVITY] = 1.0
    params[:, integrator.PARAM_ELECTROSTATIC] = 0.25     # k_e = phi / 4 at "V^2" = phi
    params[:, integrator.PARAM_VISCOUS] = 24.0 * damping
    params[:, integrator.PARAM_RTOL] = rtol * np.clip(travel, 1e-6, 1.0)
    params[:, integrator.PARAM_ATOL] = integrator.ATOL
    params[:, integrator.PARAM_LENGTH] = 1.0
    out = _transition_times(params, phi, phi, damping, np.ones(phi.size), time_limit)
    return out[:, 0].reshape(shape), out[:, 1].reshape(shape)
