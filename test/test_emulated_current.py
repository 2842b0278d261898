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

"""The emulated device's current monitor: the model's amplifier current, as the simulated one."""

import math

import numpy as np
import pytest

from hasel_ros.cli import emulator as emulator_cli
from hasel_ros.hardware import protocol
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.emulated_device import Device
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import PouchStack
from hasel_ros.model.charging import pouch_capacitance
from hasel_ros.model.simulator import ActuatorSimulator

RATE = 200.0
"""Samples per second, Hz."""


def run(actuator, setpoints, units=1, monitor=None, slew=4e5):
    """Command setpoints[k] (V) before sample k; return the device's parsed samples."""
    identity = protocol.Identity(1, 8000.0, slew, RATE, 1.0, 'unit')
    unit = Device(actuator, identity, units_in_series=units, monitor=monitor)
    samples = []
    for k, setpoint in enumerate(setpoints):
        now = k / RATE
        if k == 1:
            assert unit.handle(b'ARM\n', now) == b'OK ARM\n'
        if k >= 1:
            assert unit.handle(f'V {setpoint:.1f}\n'.encode(), now) == b'OK V\n'
        samples.append(protocol.parse_line(unit.tick()))
    return samples


def square(count, period=80):
    """Return ``count`` setpoints: 0 V, then 6 kV and 0 V by turns, ``period`` samples each."""
    return [6000.0 if (k // (period // 2)) % 2 else 0.0 for k in range(count)]


def test_the_current_is_the_simulated_backends_at_every_sample(viscous):
    # A stack of two behind 2e7 Ohm, the output slewing: the device reports at sample
    # k the current at the end of the period it held sample k-1's voltage; so does a
    # SimulatedBackend read at k after applying sample k-1's voltage.
    actuator = viscous.with_values(series_resistance=2e7)
    samples = run(actuator, square(400), units=2)
    backend = SimulatedBackend(actuator, 2)
    expected = []
    for k, sample in enumerate(samples):
        expected.append(backend.read(k / RATE).current)
        backend.apply(sample.voltage)
    reported = np.array([sample.current for sample in samples])
    assert [s.voltage for s in samples[39:44]] == [0.0, 2000.0, 4000.0, 6000.0, 6000.0]
    assert reported[0] == reported[40] == 0.0 < reported[41]
    assert np.max(np.abs(reported)) > 1e-4
    # The same model stepped the same way; the line carries 9 significant digits.
    assert reported == pytest.approx(np.array(expected), rel=5e-9, abs=1e-16)


def test_noise_and_offset_show_and_a_saturated_monitor_reads_full_scale(viscous):
    actuator = viscous.with_values(series_resistance=2e7)
    # At rest at 0 V the current is 0: the readings are the offset and the noise.
    rest = run(actuator, [0.0] * 4000, monitor=CurrentMonitor(2e-6, 5e-7, seed=3))
    values = np.array([sample.current for sample in rest])
    assert np.mean(values) == pytest.approx(5e-7, abs=4 * 2e-6 / math.sqrt(values.size))
    assert np.std(values) == pytest.approx(2e-6, rel=0.05)
    free = np.array([s.current for s in run(actuator, square(160))])
    clipped = np.array([s.current for s in run(actuator, square(160),
                                                monitor=CurrentMonitor(full_scale=5e-5))])
    inside = np.abs(free) < 5e-5
    assert np.max(np.abs(free)) > 1e-4 and np.all(np.abs(clipped) <= 5e-5)
    assert np.all(clipped[~inside] == np.sign(free[~inside]) * 5e-5)
    assert np.all(clipped[inside] == free[inside])


def test_an_ideal_source_reports_the_mean_current_of_the_pouch_charge(viscous):
    # No R, no current limit: the mean current over each period, the change of the
    # pouch's charge C(alpha) V over it (its step included) / T; so they add up to
    # the charge at the end of the period, under the voltage held over it.
    samples = run(viscous, square(160), units=3)
    model = PouchStack(viscous, 3).model_pouch
    simulator = ActuatorSimulator(model)
    charge = [0.0]
    for previous in samples[:-1]:
        alpha = simulator.advance(1.0 / RATE, previous.voltage).alpha
        charge.append(3 * pouch_capacitance(model, alpha) * previous.voltage)
    reported = np.array([sample.current for sample in samples])
    assert np.cumsum(reported) / RATE == pytest.approx(charge, rel=1e-9, abs=1e-9 * max(charge))
    # The step to 2 kV at sample 40 is in the mean over the period after it: C dV / T.
    rest = ActuatorSimulator(model).state().alpha
    assert reported[40] == 0.0
    assert reported[41] == pytest.approx(3 * RATE * 2000.0 * pouch_capacitance(model, rest),
                                         rel=0.01)


def test_the_emulator_takes_the_monitor_from_the_plant_parameters():
    monitor = emulator_cli.current_monitor({'current_noise': 1e-6, 'current_offset': -2e-7,
                                            'current_full_scale': 0.0, 'seed': 4})
    assert (monitor.noise_stddev, monitor.offset, monitor.full_scale) == (1e-6, -2e-7, math.inf)
    assert emulator_cli.current_monitor({'current_full_scale': 1e-3}).full_scale == 1e-3
    assert emulator_cli.current_monitor({}).ideal
