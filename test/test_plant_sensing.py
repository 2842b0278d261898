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

"""The plant's self-sensing: electrical_states and its diagnostics."""

import math

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from test_plant_loop import Log

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model.actuator import PouchStack
from hasel_ros.nodes.plant import PlantNode
from hasel_ros.sensing.capacitance_map import CapacitanceMap
from hasel_ros.sensing.self_sensing import calibration_of
from hasel_ros.testing.probe import latest_status

RESISTANCE = 2e7
"""Ohm: the rig's series resistance."""


def preset(name, **changes):
    values = {key: value for key, value in load_parameters(preset_path(name)).items()
              if key in ('width', 'length', 'film_thickness', 'relative_permittivity',
                         'viscosity', 'load_mass', 'eta', 'gravity')}
    return {**values, 'series_resistance': RESISTANCE, **changes}


def make_plant(harness, **overrides):
    parameters = [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(PlantNode(context=harness.context, parameter_overrides=parameters))


def hold(harness, publisher, volts, seconds):
    """Publish ``volts`` at 50 Hz for ``seconds`` of wall time."""
    timer = harness.node.create_timer(0.02, lambda: publisher.publish(Float64(data=volts)))
    harness.spin_for(seconds)
    harness.node.destroy_timer(timer)


def hold_for_samples(harness, publisher, volts, states, count):
    """Publish ``volts`` at 50 Hz until ``count`` more ``states`` have come (10 s at most)."""
    start = len(states)
    timer = harness.node.create_timer(0.02, lambda: publisher.publish(Float64(data=volts)))
    harness.spin_until(lambda: len(states) >= start + count, 10.0)
    harness.node.destroy_timer(timer)


def sensed_run(harness, **overrides):
    """Run a plant at 0 V until it senses (1.6 s at least), then 6 kV for 800 samples."""
    plant = make_plant(harness, **overrides)
    states = harness.record(JointState, 'joint_states')
    electrical = harness.record(JointState, 'electrical_states')
    command = harness.node.create_publisher(Float64, 'voltage_command', 10)
    harness.spin_until(lambda: command.get_subscription_count() > 0 and electrical, 10.0)
    hold(harness, command, 0.0, 1.6)
    # On a loaded machine the sampler misses samples, and the offset takes 1 s of them.
    timer = harness.node.create_timer(0.02, lambda: command.publish(Float64(data=0.0)))
    harness.spin_until(lambda: any(math.isfinite(m.position[0]) for m in electrical[-50:]), 10.0)
    harness.node.destroy_timer(timer)
    # Samples, not wall time: on a loaded machine simulated time runs behind the clock.
    hold_for_samples(harness, command, 6000.0, states, 800)
    return plant, states, electrical


def strains(states, electrical, parameters):
    """Return (stroke strain, sensed strain) at the stamps both topics have."""
    stack = PouchStack.from_mapping(parameters)
    capacitance_map = CapacitanceMap(stack.pouch, calibration=calibration_of(parameters))
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in electrical}
    stroke, sensed = [], []
    for state in states:
        match = by_stamp.get((state.header.stamp.sec, state.header.stamp.nanosec))
        if match is not None and math.isfinite(match.position[0]):
            stroke.append(state.position[0] / stack.rest_length)
            sensed.append(float(capacitance_map.strain(match.position[0])))
    return np.array(stroke), np.array(sensed)


def test_electrical_states_give_the_capacitance_that_maps_to_the_stroke(harness):
    parameters = preset('fig3_inertial')
    _, states, electrical = sensed_run(harness, **parameters)
    stroke, sensed = strains(states, electrical, parameters)
    assert len(sensed) > 500
    on = stroke > 0.5 * stroke.max()
    assert on.sum() > 300
    assert sensed[on] == pytest.approx(stroke[on], abs=0.02 * stroke.max())
    last = electrical[-1]
    assert last.name == ['hasel']
    peak = max(m.velocity[0] for m in electrical)           # the step's charging current
    assert 0.3 * 6000.0 / RESISTANCE < peak < 6000.0 / RESISTANCE
    assert last.effort[0] == pytest.approx(6000.0, rel=0.01)       # the pouch's voltage


def test_a_separate_strip_senses_the_strain_and_the_drive_stays_the_drive(harness):
    parameters = preset('fig3_viscous', sensing_electrode='separate',
                        sensing_probe_amplitude=1000.0, sensing_probe_frequency=25.0,
                        sensing_probe_window=0.08, current_noise=1e-7,
                        simulated_time=True, time_scale=1.0)    # no sample missed
    _, states, electrical = sensed_run(harness, **parameters)
    stroke, sensed = strains(states, electrical, parameters)
    assert len(sensed) > 500
    on = stroke > 0.5 * stroke.max()
    assert on.sum() > 100
    # the strip's capacitance (a fifth of the pouch's) maps to the stroke's strain of a
    # quarter window before (the lock-in's lag: 20 samples) while the pouch zips
    lag = 20
    late, early = sensed[lag:][on[lag:]], stroke[:-lag][on[lag:]]
    assert np.sqrt(np.mean((late - early) ** 2)) < 0.05 * stroke.max()  # the goal: 5 %
    assert np.sqrt(np.mean((sensed[on] - stroke[on]) ** 2)) < 0.1 * stroke.max()
    assert math.isnan(electrical[-1].effort[0])             # the strip's voltage: not monitored
    assert states[-1].effort[0] == 6000.0                   # the drive, without the probe
    assert max(abs(m.velocity[0]) for m in electrical) < 1.5 * 1000.0 / (RESISTANCE / 0.2)


def test_an_ideal_source_publishes_no_electrical_states(harness):
    parameters = preset('fig3_inertial', series_resistance=0.0)
    make_plant(harness, **parameters)
    states = harness.record(JointState, 'joint_states')
    electrical = harness.record(JointState, 'electrical_states')
    harness.spin_until(lambda: len(states) > 200, 10.0)
    assert electrical == []


def test_a_saturated_current_monitor_gives_no_capacitance_while_it_saturates(harness):
    parameters = preset('fig3_inertial', current_full_scale=1e-4)   # the step takes 3e-4 A
    _, states, electrical = sensed_run(harness, **parameters)
    saturated = [m for m in electrical if m.velocity[0] >= 1e-4]
    assert saturated, 'the monitor never saturated'
    assert all(math.isnan(m.position[0]) for m in saturated)
    # the model observer predicts over the saturated samples: once the current is
    # within the full scale again, a capacitance (within 0.1 s: the first rise's
    # samples whose standard error exceeds the tolerance), at the zipped pouch's
    last = electrical.index(saturated[-1])
    assert all(math.isfinite(m.position[0]) for m in electrical[last + 100:])
    stack = PouchStack.from_mapping(parameters)
    capacitance_map = CapacitanceMap(stack.pouch)
    assert capacitance_map.strain(electrical[-1].position[0]) == pytest.approx(
        stack.pouch.equilibrium_strain(), rel=0.05)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    harness.spin_until(lambda: latest_status(diagnostics, 'self-sensing')[0] is not None, 5.0)
    _, values = latest_status(diagnostics, 'self-sensing')
    assert int(values['saturated']) >= 1


def test_the_plants_controller_on_capacitance_feedback_steps_and_stops_without_it():
    from hasel_ros.config.node_settings import PLANT_CONTROL_NAMES
    from hasel_ros.control.joint_control import JointControl, Setpoints
    from hasel_ros.hardware.backend import SimulatedBackend
    from hasel_ros.hardware.sensor import CurrentMonitor
    from hasel_ros.plant_loop import PlantLoop, SimulatedTime
    from hasel_ros.safety import GuardLimits
    from hasel_ros.sensing.self_sensing import JointSensing, SelfSensing

    values = {**load_parameters(preset_path('fig3_viscous')), 'series_resistance': RESISTANCE}
    stack = PouchStack.from_mapping(values)
    monitor = CurrentMonitor(0.01 * 6000.0 / RESISTANCE, 0.005 * 6000.0 / RESISTANCE, seed=1)
    backend = SimulatedBackend(stack.pouch, monitors=monitor)
    limits = GuardLimits(max_voltage=10000.0, command_timeout=0.5, slew_rate=0.0)
    loop = PlantLoop(('hasel',), limits, 1_000_000, Log(), simulated=SimulatedTime(1, 1, 1))
    loop.configure(backend, limits.max_voltage)
    settings = dict({name: values[name] for name in PLANT_CONTROL_NAMES if name in values},
                    max_voltage=limits.max_voltage)
    loop.control = JointControl([stack], [settings], 0.5, 1e-3)
    full_scale = 6000.0 / RESISTANCE                # the step's peak current
    loop.sensing = JointSensing([SelfSensing(stack, 1e-3, full_scale=full_scale)], [True])
    loop.activate()
    strains, sensed = [], []
    for index in range(2500):                   # 1.5 s at rest, then 1 s towards 3 %
        if index >= 1500 and index % 50 == 0:
            loop.control.offer(Setpoints({0: 0.03}))
        sample = loop.step(index)
        strains.append(sample.readings.stroke[0] / stack.rest_length)
        sensed.append(sample.sensed[0].strain)
    step = np.array(strains[1500:2450])          # before the first polarity reversal
    assert step.max() <= 1.05 * 0.03
    # The loop settles where its measurement says 3 %; the strain is there within twice
    # the measurement's standard error (at most the tolerance, 0.002: 7 % of 3 %).
    assert abs(np.nanmean(sensed[2400:2450]) - 0.03) <= 0.02 * 0.03
    assert abs(step[-1] - 0.03) <= 2 * 0.002
    # the monitor saturates: an offset beyond its full scale
    backend.monitors = [CurrentMonitor(offset=2.0 * full_scale, full_scale=full_scale)]
    applied = []
    for index in range(2500, 2800):
        loop.control.offer(Setpoints({0: 0.03}))
        applied.append(loop.step(index).applied[0])
    assert applied[-1] == 0.0                    # no measurement: a stale loop stops


def test_the_plant_refuses_a_bad_probe_and_keeps_its_values(harness):
    plant = make_plant(harness, **preset('fig3_viscous'), sensing_probe_amplitude=500.0,
                       sensing_probe_frequency=25.0, sensing_probe_window=0.08)
    for name, value, words in (('sensing_probe_amplitude', 1500.0, 'out of range'),
                               ('sensing_probe_frequency', 300.0, 'a quarter of the sample'),
                               ('sensing_probe_window', 0.05, 'fewer than 2'),
                               ('max_voltage', 4000.0, 'a tenth of max_voltage')):
        [result] = plant.set_parameters([Parameter(name, value=value)])
        assert not result.successful and words in result.reason
    assert plant.get_parameter('sensing_probe_amplitude').value == 500.0
    assert plant.get_parameter('max_voltage').value == 10000.0
    [result] = plant.set_parameters([Parameter('sensing_probe_amplitude', value=800.0)])
    assert result.successful
    harness.spin_until(lambda: plant.loop.sensing is not None, 10.0)
    assert plant.loop.sensing.sensings[0].probe.amplitude == 800.0
