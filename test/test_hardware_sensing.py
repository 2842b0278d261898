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

"""Self-sensing through the hardware bridge: a serial plant on the emulator's pty."""

import math

from emulator_process import running
import numpy as np
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from test_hardware_plant import serial_plant
from test_plant_loop import active_loop
from test_plant_node import Commander
from test_plant_sensing import preset, RESISTANCE

from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import PouchStack
from hasel_ros.sensing.capacitance_map import CapacitanceMap
from hasel_ros.sensing.charge_estimator import MIN_REST
from hasel_ros.sensing.self_sensing import JointSensing, SelfSensing, SETTLE_RC, TOLERANCE

SUCCESS = TransitionCallbackReturn.SUCCESS

RATE = 1000.0
"""Hz: the emulator's samples, and the plant's (its default sample_rate)."""

AMPLITUDE = 6000.0
"""V, the step."""

NOISE = 1e-3 * AMPLITUDE / RESISTANCE
"""
A: the current monitor's noise, 0.1 % of the step's current AMPLITUDE / R.

At 1 % the pouch voltage V - R I scatters by 1 %, and the strain near
full contraction by 3 % of it per sample, on the simulated backend too.
"""

OFFSET = 1e-6
"""A: the monitor's offset; uncorrected, it would add 3 % to the step's charge in 0.25 s."""

SEED = 3
"""Of the monitor's noise."""

REST = 1.6
"""s at 0 V at least before the step (10 R C_zipped = 0.37 s, then 1 s for the offset)."""


@pytest.fixture
def emulator(tmp_path):
    """Start emulators at RATE in the test's directory (stopped after the harness)."""
    starter = running(tmp_path)
    start = next(starter)
    yield lambda *options, **kwargs: start('--rate', f'{RATE:g}', *options, **kwargs)
    next(starter, None)


def stamp_ns(message):
    """Return a message's header stamp, ns."""
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def outputs(device, count):
    """Return the device's output voltage at each of its first ``count`` samples, V."""
    result, level, at = np.zeros(count), 0.0, 0
    for when, name, value in device.entries():
        if name == 'voltage':
            tick = round(when * RATE)
            result[at:tick] = level
            level, at = value, tick
    result[at:] = level
    return result


def simulated(parameters, voltages, start):
    """
    Return (currents A, SensedStrains) of the simulated backend's plant loop at each sample.

    Its current monitor is the emulator's (the same noise, from the same
    first sample); ``voltages[k]`` is applied from sample k on; self-sensing
    starts at sample ``start``, as the serial plant's did at its activation.
    """
    stack = PouchStack.from_mapping(parameters)
    backend = SimulatedBackend(stack.pouch, stack.units_in_series,
                               monitors=CurrentMonitor(NOISE, OFFSET, seed=SEED))
    loop, _ = active_loop(backend)
    currents, sensed = [], []
    for index, voltage in enumerate(voltages):
        if index == start:
            loop.sensing = JointSensing([SelfSensing(stack, 1.0 / RATE)], [False])
        loop.offer([float(voltage)])
        sample = loop.step(index)
        currents.append(float(sample.readings.current[0]))
        sensed.append(sample.sensed[0] if sample.sensed else None)
    return np.array(currents), sensed


def test_the_capacitance_through_the_pty_is_the_simulated_backends_estimate(emulator,
                                                                             harness):
    parameters = preset('fig3_inertial')
    # The device's watchdog is not under test here (test_hardware_plant's are): a
    # pause of this process's threads in a full suite must not trip it.
    device = emulator('--watchdog', '1.0', '--set', f'series_resistance={RESISTANCE:g}',
                      '--set', f'current_noise={NOISE:g}', '--set', f'current_offset={OFFSET:g}',
                      '--set', f'seed={SEED}', preset='fig3_inertial')
    # Nor are lost samples (test_serial_backend's are): this process's threads,
    # paused in a full suite, may leave the pty unread for more than 2 samples;
    # nor the plant's own watchdog (test_hardware_plant's is), whose 0.5 s such a
    # pause of the in-process commander once outlasted.
    plant = serial_plant(harness, device.link, **dict(parameters, command_timeout=2.0),
                         **{'serial.max_counter_gap': 1000})
    states = harness.record(JointState, 'joint_states')
    electrical = harness.record(JointState, 'electrical_states')
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    commander = Commander(harness, harness.node.create_publisher(Float64, 'voltage_command',
                                                                 10), 0.0)

    def rested():
        """Wait for REST s of 0 V samples, the last one with a capacitance (the offset known)."""
        return electrical and stamp_ns(electrical[-1]) - stamp_ns(electrical[0]) >= REST * 1e9 \
            and math.isfinite(electrical[-1].position[0])
    harness.spin_until(rested, 15.0)

    def hold(volts, seconds):
        """Command ``volts`` until the device has output them for ``seconds`` of its time."""
        commander.volts, since = volts, len(states)

        def reached():
            """Wait for the commanded voltage held that long on the device's clock."""
            at = [stamp_ns(m) for m in states[since:] if m.effort[0] == volts]
            return at and at[-1] - at[0] >= seconds * 1e9
        harness.spin_until(reached, 15.0)
    hold(AMPLITUDE, 0.7)
    hold(0.0, 0.5)
    last = stamp_ns(states[-1])
    assert plant.trigger_deactivate() == SUCCESS
    harness.spin_for(0.2)                           # the last samples in flight

    # One electrical state per joint state, the same stamps (the device's clock),
    # while it was active (configured, inactive, it publishes joint states only).
    first = stamp_ns(electrical[0])
    states = [m for m in states if first <= stamp_ns(m) <= last]
    electrical = [m for m in electrical if stamp_ns(m) <= last]
    assert [stamp_ns(m) for m in electrical] == [stamp_ns(m) for m in states]
    assert electrical[0].name == ['hasel']
    stack = PouchStack.from_mapping(parameters)
    capacitance_map = CapacitanceMap(stack.pouch, stack.units_in_series)
    capacitance = np.array([m.position[0] for m in electrical])
    current = np.array([m.velocity[0] for m in electrical])
    held = np.array([m.effort[0] for m in states])      # the monitored voltage, V
    stroke = np.array([m.position[0] for m in states]) / stack.rest_length
    valid = np.isfinite(capacitance)
    sensed = np.full(len(capacitance), math.nan)
    sensed[valid] = [capacitance_map.strain(c) for c in capacitance[valid]]

    # The device's sample counter of each published sample: the first one on the
    # step's ramp is where the device's log has the output change to its voltage.
    first_on = int(np.argmax(held > 0.0))
    ramp = next(when for when, name, value in device.entries()
                if name == 'voltage' and value == held[first_on])
    stamps = np.array([stamp_ns(m) for m in electrical])
    ticks = np.round((stamps - stamps[first_on]) * RATE * 1e-9).astype(int) + round(ramp * RATE)
    voltages = outputs(device, ticks[-1] + 1)
    assert held == pytest.approx(voltages[ticks])
    simulated_current, reference = simulated(parameters, voltages, ticks[0])
    # The emulator's current is the simulated backend's, noise and all (9 digits).
    assert current == pytest.approx(simulated_current[ticks], rel=1e-8, abs=1e-14)

    # No capacitance, NaN, until the offset is measured at the held rest; from then
    # on one, with the voltage held and through the fall (the model observer's).
    settle = SETTLE_RC * RESISTANCE * capacitance_map.zipped      # then MIN_REST s of offset
    assert (ticks[np.argmax(valid)] - ticks[0]) / RATE >= settle + MIN_REST - 5.0 / RATE
    assert np.all(capacitance[valid] > 0.0)
    on = held == AMPLITUDE
    assert valid[on].all()
    assert valid[np.nonzero(on)[0][-1] + 1:].all()

    # The sensed strain follows the stroke sensor's (the model's stroke): within 5 %
    # of the largest strain with the voltage on (the first rise after start-up, the
    # observer's factors at their prior), everywhere within twice the largest
    # standard error that a sensed strain may have.
    largest = stroke[held > 0.0].max()
    assert np.abs(sensed - stroke)[valid & (held > 0.0)].max() < 0.05 * largest
    assert np.abs(sensed - stroke)[valid].max() < 2.0 * TOLERANCE
    assert sensed[on][-1] == pytest.approx(stack.pouch.equilibrium_strain(AMPLITUDE), rel=0.05)

    # And it is the simulated backend's estimate, sample for sample.
    expected = np.array([s.estimate.capacitance if s.valid else math.nan
                         for s in (reference[tick] for tick in ticks)])
    assert (np.isfinite(expected) == valid).mean() > 0.99
    both = valid & np.isfinite(expected)
    expected_strain = np.array([capacitance_map.strain(c) for c in expected[both]])
    assert sensed[both] == pytest.approx(expected_strain, abs=1e-3 * largest)
