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

"""Invariants of the model over the paper's whole parameter range (hypothesis)."""

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from lsoda_reference import mechanical_energy
import numpy as np

from hasel_ros.model import geometry
from hasel_ros.model.actuator import compose, FILMS, SHELLS
from hasel_ros.model.simulator import simulate

# Materials and Methods: two films, three shells, oils 4.6 mPa s - 9.5 Pa s;
# loads and voltages around the paper's (phi from below the threshold to ~10).
actuators = st.builds(
    lambda film, shell, viscosity, mass, amplitude: compose(
        film, shell, '0.96Pas', load_mass=mass, amplitude=amplitude).with_values(
            viscosity=viscosity),
    film=st.sampled_from(sorted(FILMS)), shell=st.sampled_from(sorted(SHELLS)),
    viscosity=st.floats(np.log(4.6e-3), np.log(9.5)).map(np.exp),
    mass=st.floats(0.05, 2.0), amplitude=st.floats(500.0, 10000.0))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actuator=actuators, on_fraction=st.floats(0.05, 0.95),
       reversal=st.booleans())
def test_square_wave_keeps_the_state_physical(actuator, on_fraction, reversal):
    # Two cycles of 0.4 s, switched at random instants, at 2 kHz.
    times = np.arange(0.0, 0.8, 5e-4)
    phase = (times % 0.4) / 0.4
    sign = np.where(reversal & (times >= 0.4), -1.0, 1.0)
    voltages = np.where(phase < on_fraction, actuator.amplitude, 0.0) * sign
    trajectory = simulate(actuator, times, voltages)
    for values in (trajectory.stroke, trajectory.velocity, trajectory.strain):
        assert np.all(np.isfinite(values))
    assert np.all(trajectory.strain >= 0.0)
    assert np.all(trajectory.strain <= geometry.MAX_STRAIN)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actuator=actuators, on_time=st.floats(0.002, 0.3))
def test_energy_never_increases_once_the_voltage_is_off(actuator, on_time):
    times = np.arange(0.0, on_time + 0.5, 2e-4)
    trajectory = simulate(actuator, times, np.where(times < on_time, actuator.amplitude, 0.0))
    mass, gravity = actuator.load_mass, actuator.gravity
    energy = mechanical_energy(trajectory.stroke, trajectory.velocity, mass, gravity)
    after = energy[times >= on_time]
    assert np.all(np.diff(after) <= 1e-9 * mass * gravity * actuator.rest_length)
