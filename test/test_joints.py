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

"""Several actuators in one plant, one command and one observer (``joints``)."""

import argparse
from dataclasses import replace
import math
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, String

from hasel_ros.analysis import cycle_analysis
from hasel_ros.cli import arguments
from hasel_ros.config.node_settings import OBSERVER
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control import waveforms
from hasel_ros.model import prediction
from hasel_ros.model.actuator import Actuator, ParameterError
from hasel_ros.model.ensemble import simulate_batch
from hasel_ros.model.simulator import simulate
from hasel_ros.nodes.command import CommandNode
from hasel_ros.nodes.emergency_stop import QOS as EMERGENCY_STOP_QOS
from hasel_ros.nodes.observer import observed_joints, ObserverNode
from hasel_ros.nodes.plant import PlantNode
from hasel_ros.settings import per_joint_values

FIG3 = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
JOINTS = ['thumb', 'index', 'middle']
LOADS = {'thumb': 0.2, 'index': 0.6, 'middle': 1.0}
"""kg: each joint its own load, so that each moves differently under one voltage."""


def make(harness, node_class, joints=JOINTS, **overrides):
    parameters = [Parameter('joints', value=joints)]
    parameters += [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(node_class(context=harness.context, parameter_overrides=parameters))


def loaded(**extra):
    return {f'{joint}.load_mass': load for joint, load in LOADS.items()} | extra


def statuses(arrays, suffix):
    return [status for array in arrays for status in array.status if status.name.endswith(suffix)]


@pytest.fixture
def plant_topics(harness):
    """Return (joint_states, voltage_commands publisher), matched with a plant of JOINTS."""
    plant = make(harness, PlantNode, command_timeout=0.3, **loaded())
    states = harness.record(JointState, 'joint_states', depth=5000)
    commands = harness.node.create_publisher(Float64MultiArray, 'voltage_commands', 10)
    harness.spin_until(lambda: commands.get_subscription_count() > 0 and states, 10.0)
    return plant, states, commands


def test_each_joint_is_its_own_actuator_with_its_own_parameters(harness, viscous, plant_topics):
    _, states, commands = plant_topics
    start = len(states)             # >= 1: the fixture waited for a sample at 0 V
    commands.publish(Float64MultiArray(data=[6000.0, 6000.0, -3000.0]))
    harness.spin_for(0.25)
    taken = states[start - 1:]
    assert all(list(message.name) == JOINTS for message in taken)
    stamps = np.array([m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in taken])
    assert np.all(np.diff(stamps) > 0)
    times = (stamps - stamps[0]) * 1e-9
    efforts = np.array([list(m.effort) for m in taken]).T
    strokes = np.array([list(m.position) for m in taken]).T
    first = int(np.argmax(efforts[0] != 0.0))
    assert first > 0 and set(efforts[:, -1]) == {6000.0, -3000.0}
    # From the last sample at rest on, each joint follows its own model exactly.
    times, efforts, strokes = times[first - 1:], efforts[:, first - 1:], strokes[:, first - 1:]
    for joint, effort, stroke in zip(JOINTS, efforts, strokes):
        actuator = replace(viscous, load_mass=LOADS[joint])
        expected = simulate(actuator, times, effort).stroke
        assert np.max(np.abs(stroke - expected)) < 1e-4 * np.max(np.abs(expected)), joint
    assert strokes[0, -1] > strokes[1, -1] > 0.0    # lighter load: further in 0.25 s


def test_a_wrong_or_partly_bad_command_array_is_refused_whole(harness, plant_topics):
    plant, states, commands = plant_topics
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    commands.publish(Float64MultiArray(data=[1000.0, 2000.0, 3000.0]))
    harness.spin_until(lambda: list(states[-1].effort) == [1000.0, 2000.0, 3000.0], 5.0)
    first = len(states)
    for bad in ([5000.0, 5000.0], [5000.0, math.nan, 5000.0], [5000.0, 5000.0, 5000.0, 5.0],
                [math.inf, 1.0, 1.0]):
        commands.publish(Float64MultiArray(data=bad))
        harness.spin_for(0.05)
        commands.publish(Float64MultiArray(data=[1000.0, 2000.0, 3000.0]))
        harness.spin_for(0.05)
    assert {tuple(m.effort) for m in states[first:]} == {(1000.0, 2000.0, 3000.0)}
    def counted():
        """Return whether the safety diagnostics counted the two arrays of the wrong length."""
        return any(value.key == 'refused voltage_commands of the wrong length'
                   and value.value == '2' for status in statuses(diagnostics, ': safety')
                   for value in status.values)
    harness.spin_until(counted, 5.0)


def test_watchdog_and_emergency_stop_hold_every_joint_at_zero(harness, plant_topics):
    _, states, commands = plant_topics
    commands.publish(Float64MultiArray(data=[4000.0, 5000.0, 6000.0]))
    harness.spin_until(lambda: list(states[-1].effort) == [4000.0, 5000.0, 6000.0], 5.0)
    harness.spin_for(0.45)                                  # silence > command_timeout 0.3 s
    assert list(states[-1].effort) == [0.0, 0.0, 0.0]
    commands.publish(Float64MultiArray(data=[4000.0, 5000.0, 6000.0]))
    harness.spin_until(lambda: list(states[-1].effort) == [4000.0, 5000.0, 6000.0], 5.0)
    stop = harness.node.create_publisher(Bool, '/emergency_stop', EMERGENCY_STOP_QOS)
    stop.publish(Bool(data=True))
    harness.spin_until(lambda: list(states[-1].effort) == [0.0, 0.0, 0.0], 5.0)
    for _ in range(5):
        commands.publish(Float64MultiArray(data=[4000.0, 5000.0, 6000.0]))
        harness.spin_for(0.02)
    assert list(states[-1].effort) == [0.0, 0.0, 0.0]


def test_a_joints_own_parameter_changes_only_that_joint(harness, plant_topics):
    plant, states, commands = plant_topics
    [result] = plant.set_parameters([Parameter('index.load_mass', value=-1.0)])
    assert not result.successful and 'index.load_mass' in result.reason
    [result] = plant.set_parameters([Parameter('index.viscosity', value='thick')])
    assert not result.successful and 'index.viscosity must be a finite number' in result.reason
    assert plant.get_parameter('index.load_mass').value == 0.6
    assert plant.set_parameters([Parameter('index.load_mass', value=0.2)])[0].successful
    assert plant.get_parameter('thumb.load_mass').value == 0.2
    assert plant.get_parameter('middle.load_mass').value == 1.0
    commands.publish(Float64MultiArray(data=[6000.0] * 3))
    harness.spin_until(lambda: states[-1].effort[0] == 6000.0, 5.0)
    harness.spin_for(0.2)
    thumb, index, middle = states[-1].position
    assert thumb == index > middle > 0.0        # index now carries the thumb's load


def test_parameters_of_a_joint_the_node_does_not_have_are_refused(harness):
    with pytest.raises(ParameterError, match="ring.viscosity: no joint 'ring' among joints"):
        make(harness, PlantNode, **{'ring.viscosity': 1.0})
    with pytest.raises(ParameterError, match='did you mean index.viscosity'):
        make(harness, ObserverNode, **{'index.viscosty': 1.0})
    with pytest.raises(ParameterError, match='joints must be a list of distinct names'):
        make(harness, CommandNode, joints=['a', 'a'])


def test_each_joint_gets_its_own_values_and_a_bad_one_is_named():
    values = {'joints': ('a', 'b'), 'joint_name': 'hasel', 'width': 0.12, 'b.width': 0.1}
    assert [(own['joint_name'], own['width']) for own in per_joint_values(values)] == [
        ('a', 0.12), ('b', 0.1)]
    assert per_joint_values({'width': 0.12}) == [{'width': 0.12}]     # no joints: its own
    observer = {name: setting.default for name, setting in OBSERVER.items()}
    with pytest.raises(ParameterError, match="^joint 'b': width must be"):
        observed_joints({**observer, 'joints': ('a', 'b'), 'b.width': 1e-6})


def test_the_command_node_names_the_joint_whose_value_it_refuses(harness):
    command = make(harness, CommandNode, max_voltage=8000.0)
    [result] = command.set_parameters([Parameter('index.amplitude', value=9000.0)])
    assert not result.successful
    assert result.reason == "joint 'index': amplitude 9000 V is above max_voltage 8000 V"


def test_a_hardware_plant_refuses_joints(harness):
    with pytest.raises(ParameterError, match='joints needs the simulated backend'):
        make(harness, PlantNode, backend='serial', device='/dev/null')


def test_the_command_node_drives_each_joint_with_its_own_signal(harness):
    commands = harness.record(Float64MultiArray, 'voltage_commands')
    make(harness, CommandNode, publish_rate=200.0, **{
        'thumb.waveform': 'constant', 'thumb.amplitude': 2000.0,
        'index.waveform': 'square', 'index.frequency': 1.0,
        'middle.mode': 'closed_loop'})
    setpoint = harness.node.create_publisher(Float64, 'middle/strain_setpoint', 10)
    harness.spin_until(lambda: len(commands) > 20 and setpoint.get_subscription_count(), 10.0)
    values = np.array([m.data for m in commands])
    assert values.shape[1] == 3
    assert set(values[:, 0]) == {2000.0}
    assert set(values[5:, 1]) == {6000.0}                   # first half of a 1 Hz square
    assert set(values[:, 2]) == {0.0}           # closed loop: the plant's controller's voltage


def test_the_observer_reports_each_joint_under_its_name(harness, viscous):
    observer = make(harness, ObserverNode, **loaded())
    rises = {joint: harness.record(Float64, f'{joint}/rise_time') for joint in JOINTS}
    regimes = {joint: harness.record(String, f'{joint}/regime') for joint in JOINTS}
    strains = harness.record(Float64MultiArray, 'strains', depth=5000)
    actuators = [replace(viscous, load_mass=LOADS[joint]) for joint in JOINTS]
    times = 100.0 + np.arange(3000) * 1e-3
    voltages = np.array([waveforms.square(times - 100.0, 6000.0, 0.5, start_delay=0.5,
                                          cycles=1)] * 3)
    trajectory = simulate_batch(actuators, times, voltages)
    publisher = harness.node.create_publisher(JointState, 'joint_states', 1000)
    harness.spin_until(lambda: publisher.get_subscription_count() > 0, 10.0)
    for k, time in enumerate(times):
        message = JointState(name=JOINTS, position=list(trajectory.stroke[:, k]),
                             velocity=[0.0] * 3, effort=list(voltages[:, k]))
        message.header.stamp.sec = int(time)
        message.header.stamp.nanosec = int(round((time - int(time)) * 1e9))
        publisher.publish(message)
        if k % 200 == 199:
            harness.spin_until(lambda k=k: len(strains) > k, 10.0)
    harness.spin_until(lambda: all(rises.values()) and len(strains) == times.size, 10.0)
    for i, joint in enumerate(JOINTS):
        offline = cycle_analysis.analyze(actuators[i], times, voltages[i], trajectory.stroke[i])
        assert [m.data for m in rises[joint]] == [offline.cycles[0].t_rise]
        assert regimes[joint][-1].data == 'viscous'
        assert strains[-1].data[i] == pytest.approx(trajectory.strain[i, -1])
    assert len({m.data for m in rises.values() for m in m}) == 3    # three different loads
    assert set(observer.analyzers) == set(JOINTS)


def test_bringup_runs_several_actuators_each_with_its_own_parameters(install_tree, ros_domain):
    result = subprocess.run(
        [str(install_tree / 'lib' / 'hasel_ros' / 'bringup'), '--preset', 'fig3_viscous',
         '--actuators', 'a', 'b', '--simulated-time', '--time-scale', '5', '--cycles', '1',
         '--summary', '--ros-args', '-p', 'frequency:=0.25', '-p', 'b.load_mass:=0.3'],
        capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    blocks = {line.split(':')[0]: line for line in result.stdout.splitlines()
              if ': measured regime' in line}
    assert set(blocks) == {'a', 'b'}
    rows = [line.split() for line in result.stdout.splitlines() if line.strip().startswith('1 ')]
    assert len(rows) == 2
    for joint, row, load in zip('ab', rows, (0.6, 0.3)):
        model = prediction.predict(replace(FIG3, load_mass=load))
        t_rise, t_fall = float(row[4]) * 1e-3, float(row[5]) * 1e-3
        assert t_rise == pytest.approx(model.t_rise, rel=0.01), joint
        assert t_fall == pytest.approx(model.t_fall, rel=0.01), joint
        assert 'viscous' in blocks[joint] and row[-1] == 'ok'


def test_the_documented_parameter_file_gives_each_joint_its_values(repo, tmp_path):
    text = (repo / 'doc' / 'multi.md').read_text()
    path = tmp_path / 'hand.yaml'
    path.write_text(text.split('```yaml\n', 1)[1].split('```', 1)[0])
    values = {}
    for joint in ('thumb', 'index', 'middle'):
        options = argparse.Namespace(preset=None, params=str(path), set=[], joint=joint)
        stack, parameters = arguments.load_settings(options)
        values[joint] = (stack.pouch.load_mass, stack.pouch.viscosity, parameters['waveform'],
                         parameters.get('mode', 'open_loop'))
    assert values == {'thumb': (0.2, 0.96, 'square', 'open_loop'),
                      'index': (0.6, 4.6e-3, 'sine', 'open_loop'),
                      'middle': (0.6, 0.96, 'square', 'closed_loop')}
