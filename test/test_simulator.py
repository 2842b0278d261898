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

"""The stepping simulator: accuracy, invariants, stops and its interface."""

import math

from lsoda_reference import mechanical_energy, static_force
import numpy as np
import pytest
from transition_reference import reference_transition_times

from hasel_ros.model import geometry, transitions
from hasel_ros.model.simulator import ActuatorSimulator, simulate

RATE = 1000.0


def step_response(actuator, on_time, voltage=None, rate=RATE):
    """Simulate a voltage step of on_time seconds followed by as long at 0 V."""
    times = np.arange(0.0, 2 * on_time, 1 / rate)
    voltage = actuator.amplitude if voltage is None else voltage
    return simulate(actuator, times, np.where(times < on_time, voltage, 0.0))


@pytest.mark.parametrize('viscosity, on_time', [(0.96, 3.0), (9.5, 30.0), (4.6e-3, 12.0)])
def test_stepping_agrees_with_event_located_reference(make_fig3, viscosity, on_time):
    actuator = make_fig3(viscosity)
    trajectory = step_response(actuator, on_time)
    e_eq = actuator.equilibrium_strain()
    rise = transitions.rise_time(trajectory.time, trajectory.strain, 0.0, e_eq)
    fall = transitions.fall_time(trajectory.time, trajectory.strain, on_time, e_eq)
    # The reference: scipy's event-located integration, another code path.
    reference = reference_transition_times(actuator.phi(), actuator.eta * actuator.tau_ratio)
    assert rise == pytest.approx(reference[0] * actuator.tau_inertial, rel=5e-3)
    assert fall == pytest.approx(reference[1] * actuator.tau_inertial, rel=5e-3)


def test_converges_to_the_closed_form_equilibrium(viscous, inertial):
    for actuator, on_time in ((viscous, 3.0), (inertial, 12.0)):
        trajectory = step_response(actuator, on_time)
        settled = trajectory.strain[int(on_time * RATE) - 1]
        assert settled == pytest.approx(actuator.equilibrium_strain(), rel=1e-3)
        assert trajectory.strain[-1] == 0.0


def test_regimes_look_as_in_the_paper(viscous, inertial):
    e_eq = viscous.equilibrium_strain()
    smooth = step_response(viscous, 3.0).strain[:3000]
    assert np.all(np.diff(smooth) >= -1e-12) and smooth.max() <= e_eq * (1 + 1e-6)
    # The model's inertial response overshoots e_eq by more than 200 % (doc/model.md).
    assert step_response(inertial, 2.0).strain.max() > 3.0 * e_eq


@pytest.mark.parametrize('viscosity, on_time, off_time, dt', [
    (4.6e-3, 0.012, 3.0, 1e-4), (0.96, 0.3, 3.0, 1e-4), (9.5, 2.0, 20.0, 1e-3)])
def test_mechanical_energy_never_increases_with_the_voltage_off(
        make_fig3, viscosity, on_time, off_time, dt):
    actuator = make_fig3(viscosity)
    # Switch off mid-stroke, while the load still moves.
    times = np.arange(0.0, on_time + off_time, dt)
    trajectory = simulate(actuator, times, np.where(times < on_time, 6000.0, 0.0))
    after = mechanical_energy(trajectory.stroke, trajectory.velocity,
                              actuator.load_mass, actuator.gravity)[times >= on_time]
    scale = actuator.load_mass * actuator.gravity * actuator.rest_length
    assert after[0] > 1e-3 * scale
    assert np.all(np.diff(after) <= 1e-9 * scale)
    assert after[-1] == 0.0


def test_inelastic_stops_keep_alpha_inside(inertial):
    # phi = 40: the overshoot reaches the fully zipped stop.
    voltage = inertial.voltage_for_phi(40.0)
    simulator = ActuatorSimulator(inertial)
    strains = []
    for k in range(3000):
        state = simulator.advance(1e-4, voltage if k < 1500 else 0.0)
        assert geometry.ALPHA_UNZIPPED <= state.alpha <= geometry.ALPHA_ZIPPED
        strains.append(state.strain)
    assert max(strains) == pytest.approx(geometry.MAX_STRAIN, rel=1e-3)
    assert strains[-1] == 0.0 and state.velocity == 0.0


def test_below_the_zipping_threshold_nothing_moves(viscous):
    voltage = viscous.voltage_for_phi(0.99 * geometry.PHI_ZIPPING_THRESHOLD)
    trajectory = step_response(viscous, 0.5, voltage=voltage)
    assert np.all(trajectory.stroke == 0.0) and np.all(trajectory.velocity == 0.0)


def test_polarity_does_not_matter_and_batch_equals_stepping(inertial):
    times = np.arange(0.0, 0.3, 1e-3)
    positive = simulate(inertial, times, np.where(times < 0.1, 6000.0, 0.0))
    negative = simulate(inertial, times, np.where(times < 0.1, -6000.0, 0.0))
    np.testing.assert_array_equal(positive.stroke, negative.stroke)
    simulator = ActuatorSimulator(inertial)
    stepped = [0.0] + [simulator.advance(t_next - t, 6000.0 if t < 0.1 else 0.0).stroke
                       for t, t_next in zip(times[:-1], times[1:])]
    np.testing.assert_array_equal(positive.stroke, stepped)


def test_reset_and_parameter_changes(viscous):
    simulator = ActuatorSimulator(viscous)
    for _ in range(200):
        moving = simulator.advance(1e-3, 6000.0)
    assert moving.strain > 0.0 and simulator.time == pytest.approx(0.2)
    heavier = viscous.with_values(load_mass=1.2)
    simulator.set_actuator(heavier, reset=False)
    assert simulator.state() == moving and simulator.actuator is heavier
    simulator.set_actuator(viscous)
    rest = simulator.state()
    assert (rest.time, rest.stroke, rest.velocity, rest.alpha) == (
        0.0, 0.0, 0.0, geometry.ALPHA_UNZIPPED)


@pytest.mark.parametrize('dt, voltage', [(0.0, 0.0), (-1e-3, 0.0), (math.nan, 0.0),
                                         (1e-3, math.nan), (1e-3, math.inf)])
def test_bad_steps_are_refused_without_changing_the_state(viscous, dt, voltage):
    simulator = ActuatorSimulator(viscous)
    simulator.advance(0.1, 6000.0)
    before = simulator.state()
    with pytest.raises(ValueError):
        simulator.advance(dt, voltage)
    assert simulator.state() == before


def test_simulate_checks_its_arrays(viscous):
    with pytest.raises(ValueError, match='strictly increasing'):
        simulate(viscous, [0.0, 0.1, 0.1], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='same'):
        simulate(viscous, [0.0, 0.1], [0.0])
    with pytest.raises(ValueError, match='finite'):
        simulate(viscous, [0.0, 0.1], [math.nan, 0.0])


def test_static_force_sign_at_the_unzipped_stop(viscous):
    alpha = geometry.ALPHA_UNZIPPED
    below = viscous.coefficients(viscous.voltage_for_phi(0.11))
    above = viscous.coefficients(viscous.voltage_for_phi(0.13))
    assert static_force(alpha, below) < 0.0 < static_force(alpha, above)
