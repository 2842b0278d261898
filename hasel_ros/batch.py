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

The integrator is hasel_ros.integrator's, actuator by actuator exactly as
hasel_ros.simulator steps one, compiled, with the actuators split over one
thread per core (the kernels release the GIL):
simulate_batch() for whole histories, BatchSimulator for a plant that steps
several actuators sample by sample, transition_times() for the model's rise
and fall times of many actuators (the sweep executable's).  Call
warm_up(batch=True) (hasel_ros.integrator) before time-critical use.
"""

from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
import math
import os

import numpy as np

from hasel_ros import geometry, integrator, transitions
from hasel_ros.simulator import check_history, FIRST_STEP, Sample, SimulationError, Trajectory

_SAMPLE_FIELDS = len(Sample._fields)
# The state array starts with the fields of a Sample, in order.

PARALLEL_MIN = 64
"""From this many actuators on, BatchSimulator.advance() uses all cores."""


@lru_cache(maxsize=1)
def _pool():
    return ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                              thread_name_prefix='hasel_ros.batch')


def _on_all_cores(kernel, rows, *arguments, shared=()):
    """
    Call kernel(*arguments) on blocks of ``rows`` rows, one block per core, and wait.

    Array arguments are split by rows, but for the positions in ``shared``
    and scalars, passed whole.  Returns the kernels' results, a list.
    """
    cores = min(os.cpu_count() or 1, rows)
    if cores <= 1 or rows < PARALLEL_MIN:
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


def _rest_states(actuators):
    return np.array([integrator.rest_state(FIRST_STEP * a.tau_inertial)
                     for a in actuators]).reshape(len(actuators), integrator.STATE_SIZE)


class BatchSimulator:
    """
    Several actuators advanced together, one sample at a time, each under its own voltage.

    All start at rest, unzipped, at time 0; actuator i is stepped exactly as an
    ActuatorSimulator of actuators[i] would be.
    """

    def __init__(self, actuators, rtol=integrator.RTOL):
        """Create the simulator of a sequence of hasel_ros.actuator.Actuator."""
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
            self._states = _rest_states(self._actuators)
            return
        time = self.time
        self._states[index] = integrator.rest_state(
            FIRST_STEP * self._actuators[index].tau_inertial)
        self._states[index, integrator.STATE_TIME] = time

    def set_actuator(self, index, actuator, reset=True):
        """
        Change actuator ``index``'s parameters; with ``reset`` it returns to rest.

        Without reset its motion goes on from the present state (meant for a
        new load mass, which leaves the geometry as it is).
        """
        self._actuators[index] = actuator
        self._params[index] = integrator.parameters(actuator, self._rtol)
        if reset:
            self.reset(index)
        else:
            integrator.update_outputs(self._states[index], self._params[index])

    def state(self):
        """Return the present state as a Sample of arrays (one entry per actuator); time is s."""
        time, *fields = self._states[:, :_SAMPLE_FIELDS].T.copy()
        return Sample(float(time[0]), *fields)

    def advance(self, dt, voltages):
        """Hold voltages[i] (V) on actuator i for ``dt`` (s, > 0); return the state at the end."""
        dt = float(dt)
        voltages = np.asarray(voltages, dtype=float)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'time step must be finite and positive, got {dt!r} s')
        if voltages.shape != (len(self._actuators),) or not np.isfinite(voltages).all():
            raise ValueError(f'voltages must be {len(self._actuators)} finite values, V')
        states = self._states.copy()
        squared = voltages * voltages
        failed = (integrator.advance_each(states, self._params, dt, squared)
                  if len(states) < PARALLEL_MIN else
                  sum(_on_all_cores(integrator.advance_each, len(states), states,
                                    self._params, dt, squared)))
        if failed:
            raise SimulationError(f'integrator failed after t = {self.time:.6g} s')
        self._states = states
        return self.state()


def simulate_batch(actuators, times, voltages, rtol=integrator.RTOL):
    """
    Simulate each actuator from rest at times[0], actuator i under voltages[i, k] on [t_k, t_k+1).

    ``times`` (s, strictly increasing) is shared, ``voltages`` (V) has one
    row per actuator.  Returns a Trajectory whose stroke, velocity, strain and
    voltage are arrays (n_actuators, n_samples); row i equals
    hasel_ros.simulator.simulate(actuators[i], times, voltages[i]).
    """
    actuators = list(actuators)
    times, voltages = check_history(times, voltages)
    if voltages.shape != (len(actuators), times.size):
        raise ValueError(f'voltages must be an array ({len(actuators)}, {times.size}): one '
                         'row per actuator, one column per time')
    shape = voltages.shape
    stroke, velocity, strain = np.empty(shape), np.empty(shape), np.empty(shape)
    failures = np.empty(len(actuators), dtype=np.int64)
    _on_all_cores(integrator.run_histories, len(actuators), _rest_states(actuators),
                  _parameters(actuators, rtol), times, voltages * voltages, stroke, velocity,
                  strain, failures, shared=(2,))
    failed = np.flatnonzero(failures >= 0)
    if failed.size:
        raise SimulationError(f'integrator failed on actuator {failed[0]} after t = '
                              f'{times[failures[failed[0]]]:.6g} s')
    return Trajectory(time=times, voltage=voltages, stroke=stroke, velocity=velocity,
                      strain=strain)


def _alpha_at_strain(target):
    """Invert geometry.strain (monotonic in alpha) on an array of strains, by bisection."""
    low = np.full(target.shape, geometry.ALPHA_UNZIPPED)
    high = np.full(target.shape, geometry.ALPHA_ZIPPED)
    for _ in range(55):
        middle = 0.5 * (low + high)
        above = geometry.strain(middle) > target
        high = np.where(above, middle, high)
        low = np.where(above, low, middle)
    return 0.5 * (low + high)


def transition_times(actuators, voltages=None, rtol=integrator.RTOL):
    """
    Return the model's (t_rise, t_fall) of every actuator, two arrays in s.

    As in hasel_ros.prediction: the rise from rest, unzipped, under the
    voltage (V, default: each actuator's amplitude) to 90 % of e_eq; the fall
    from rest at the zipped equilibrium, at 0 V, to 10 % of e_eq; crossings
    located within the step.  NaN below the zipping threshold, and where a
    transition takes longer than 1e3 (1 + 24 eta tau_v / tau_i) tau_i.
    """
    actuators = list(actuators)
    if voltages is None:
        voltages = [a.amplitude for a in actuators]
    voltages = np.asarray(voltages, dtype=float).reshape(len(actuators))
    phi = np.array([a.phi(v) for a, v in zip(actuators, voltages)])
    zips = phi > geometry.PHI_ZIPPING_THRESHOLD
    e_eq = np.asarray(geometry.equilibrium_strain(np.where(zips, phi, 1.0)), dtype=float)
    tau_i = np.array([a.tau_inertial for a in actuators])
    damping = np.array([a.eta * a.tau_ratio for a in actuators])
    out = np.empty((len(actuators), 2))
    _on_all_cores(
        integrator.transition_times, len(actuators), _parameters(actuators, rtol),
        voltages * voltages,
        np.asarray(geometry.equilibrium_alpha(np.where(zips, phi, 1.0)), dtype=float),
        _alpha_at_strain(transitions.RISE_FRACTION * e_eq),
        _alpha_at_strain(transitions.FALL_FRACTION * e_eq),
        1e3 * (1.0 + 24.0 * damping) * tau_i, FIRST_STEP * tau_i, out)
    out[~zips] = np.nan
    return out[:, 0], out[:, 1]
