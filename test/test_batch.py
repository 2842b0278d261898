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

"""The batch model: many actuators, each its own parameters and voltage history."""

import math

import numpy as np
import pytest
from voltage_histories import random_actuators

from hasel_ros.model import ensemble, geometry
from hasel_ros.model.simulator import ActuatorSimulator, simulate


@pytest.mark.parametrize('count', [3, ensemble.PARALLEL_MIN + 6])
def test_batch_equals_the_stepper_actuator_by_actuator(count):
    actuators = random_actuators(count, seed=count)
    times = np.arange(300) * 1e-3
    rng = np.random.default_rng(1)
    voltages = rng.uniform(-1.0, 1.0, (count, times.size)) * [[a.amplitude] for a in actuators]
    whole = ensemble.simulate_batch(actuators, times, voltages)
    stepped = ensemble.BatchSimulator(actuators)
    assert stepped.state().stroke.shape == (count,)
    rows = [stepped.advance(1e-3, voltages[:, k]).stroke for k in range(times.size - 1)]
    for i in range(0, count, max(1, count // 4)):
        single = ActuatorSimulator(actuators[i])
        strokes = [0.0] + [single.advance(1e-3, v).stroke for v in voltages[i, :-1]]
        np.testing.assert_allclose(whole.stroke[i], strokes, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose([r[i] for r in rows], strokes[1:], rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(whole.stroke[i], simulate(actuators[i], times,
                                                             voltages[i]).stroke, atol=1e-9)
    assert np.max(whole.strain) > 0.01 and np.all(whole.strain <= geometry.MAX_STRAIN)
    assert stepped.time == pytest.approx(times[-1])
    stepped.reset()
    assert stepped.time == 0.0 and np.all(stepped.state().stroke == 0.0)


@pytest.mark.parametrize('count', [3, ensemble.PARALLEL_MIN + 6])
def test_advancing_through_several_times_is_advancing_to_each_in_turn(count):
    actuators = random_actuators(count, seed=count + 1)
    voltages = [0.8 * a.amplitude for a in actuators]
    through, stepped = ensemble.BatchSimulator(actuators), ensemble.BatchSimulator(actuators)
    times = np.arange(0, 400) * 1e-3             # the first: the present time, read as it is
    strokes, velocities = through.advance_through(times, voltages)
    rows = [stepped.state()] + [stepped.advance(t - stepped.time, voltages) for t in times[1:]]
    assert np.array_equal(strokes, np.array([row.stroke for row in rows]).T)
    assert np.array_equal(velocities, np.array([row.velocity for row in rows]).T)
    assert through.time == stepped.time and np.max(strokes) > 0.0
    with pytest.raises(ValueError, match='increase'):
        through.advance_through([0.5, 0.5], voltages)
    with pytest.raises(ValueError, match='finite values'):
        through.advance_through([0.5], voltages[1:])
    assert through.time == stepped.time


def test_batch_checks_its_input():
    actuators = random_actuators(2)
    stepper = ensemble.BatchSimulator(actuators)
    before = stepper.state()
    for dt, voltages in ((1e-3, [1.0]), (0.0, [1.0, 1.0]), (1e-3, [math.nan, 1.0])):
        with pytest.raises(ValueError):
            stepper.advance(dt, voltages)
    assert stepper.state().time == before.time
    with pytest.raises(ValueError, match='one row per actuator'):
        ensemble.simulate_batch(actuators, [0.0, 1e-3], [[0.0, 0.0]])
    with pytest.raises(ValueError, match='at least one'):
        ensemble.BatchSimulator([])


def test_transition_times_are_nan_below_the_zipping_threshold(viscous):
    weak = viscous.voltage_for_phi(0.9 * geometry.PHI_ZIPPING_THRESHOLD)
    rise, fall = ensemble.transition_times([viscous, viscous], [weak, viscous.amplitude])
    assert math.isnan(rise[0]) and math.isnan(fall[0])
    assert 0.4 < rise[1] < 0.5 and 0.6 < fall[1] < 0.7


def test_normalized_transition_times_are_those_of_the_actuators(viscous, inertial):
    # The same transitions in units of tau_i: one solver, two parameterisations.
    actuators = [viscous, inertial]
    rise, fall = ensemble.transition_times(actuators)
    phi = [a.phi() for a in actuators]
    damping = [a.eta * a.tau_ratio for a in actuators]
    tau_i = np.array([a.tau_inertial for a in actuators])
    normalized = ensemble.normalized_transition_times(phi, damping)
    np.testing.assert_allclose(normalized[0] * tau_i, rise, rtol=1e-5)
    np.testing.assert_allclose(normalized[1] * tau_i, fall, rtol=1e-5)
    rise, fall = ensemble.normalized_transition_times(
        [[0.9 * geometry.PHI_ZIPPING_THRESHOLD], [1.0]], [1e-3, 1.0])     # broadcast (2, 2)
    assert rise.shape == fall.shape == (2, 2)
    assert np.isnan(rise[0]).all() and np.isnan(fall[0]).all()
    assert np.isfinite(rise[1]).all() and np.isfinite(fall[1]).all()
