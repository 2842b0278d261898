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

"""The plant node in control_mode strain: setpoint, trajectory and joint command topics."""

import math

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from hasel_ros.config.node_settings import PLANT
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control.joint_control import Setpoints
from hasel_ros.model.actuator import PouchStack
from hasel_ros.nodes.plant import PlantNode
from hasel_ros.testing.probe import latest_status

VISCOUS = {name: value for name, value in load_parameters(preset_path('fig3_viscous')).items()
           if name in PLANT}
REST_LENGTH = PouchStack.from_mapping(VISCOUS).rest_length


def make_plant(harness, **overrides):
    """Return a viscous Fig. 3 plant in strain mode on simulated time at real-time pace."""
    values = {**VISCOUS, 'control_mode': 'strain', 'simulated_time': True, 'time_scale': 1.0,
              **overrides}
    parameters = [Parameter(name, value=value) for name, value in values.items()]
    return harness.add(PlantNode(context=harness.context, parameter_overrides=parameters))


class Republisher:
    """Publishes ``message`` every 50 ms from the harness (a stream of setpoints)."""

    def __init__(self, harness, message_type, topic, message=None):
        self.message = message
        self.publisher = harness.node.create_publisher(message_type, topic, 10)
        harness.node.create_timer(0.05, self._tick)

    def _tick(self):
        if self.message is not None:
            self.publisher.publish(self.message)


def strains(states):
    """Return the first joint's strain in each recorded joint_states sample."""
    return np.array([state.position[0] / REST_LENGTH for state in states])


def control_values(diagnostics):
    """Return the newest control status's key-values."""
    return latest_status(diagnostics, 'control')[1]


def test_a_strain_setpoint_is_tracked_in_the_plants_loop(harness):
    make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    Republisher(harness, Float64, 'strain_setpoint', Float64(data=0.03))
    harness.spin_until(lambda: len(states) > 1500, 20.0)
    assert strains(states[-200:]) == pytest.approx(0.03, rel=0.02)
    harness.spin_until(lambda: control_values(diagnostics).get('goal') == 'setpoint', 5.0)
    values = control_values(diagnostics)
    assert values['control mode'] == 'strain' and float(values['setpoint']) == 0.03
    assert abs(float(values['tracking error'])) < 0.001


def trajectory_message(names, times, positions, stamp_ns=0):
    message = JointTrajectory(joint_names=names)
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
    for t, position in zip(times, positions):
        seconds, nanoseconds = divmod(round(t * 1e9), 10 ** 9)
        message.points.append(JointTrajectoryPoint(
            positions=list(position), time_from_start=Duration(sec=seconds, nanosec=nanoseconds)))
    return message


def test_a_joint_trajectory_is_followed_and_its_last_point_held(harness):
    make_plant(harness, command_timeout=2.0)
    states = harness.record(JointState, 'joint_states')
    publisher = harness.node.create_publisher(JointTrajectory, 'joint_trajectory', 10)
    harness.spin_until(lambda: publisher.get_subscription_count() and states, 10.0)
    points = [0.01, 0.03, 0.02]
    publisher.publish(trajectory_message(['hasel'], [0.5, 1.0, 1.5],
                                         [[p * REST_LENGTH] for p in points]))
    sent = len(states)
    harness.spin_until(lambda: len(states) > sent + 2500, 20.0)
    late = strains(states[sent + 2000:])
    assert late == pytest.approx(0.02, rel=0.02)
    assert strains(states[sent:]).max() == pytest.approx(0.03, rel=0.05)


def test_joint_commands_position_is_a_stroke_setpoint(harness):
    make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    Republisher(harness, JointState, 'joint_commands',
                JointState(name=['hasel'], position=[0.02 * REST_LENGTH]))
    harness.spin_until(lambda: len(states) > 1500, 20.0)
    assert strains(states[-200:]) == pytest.approx(0.02, rel=0.02)


def test_joint_commands_effort_is_a_voltage_in_voltage_mode(harness):
    make_plant(harness, control_mode='voltage')
    states = harness.record(JointState, 'joint_states')
    Republisher(harness, JointState, 'joint_commands', JointState(name=['hasel'], effort=[3000.0]))
    harness.spin_until(lambda: states and states[-1].effort[0] == 3000.0, 10.0)


def wait_for_refusals(harness, diagnostics, count, reason):
    def refused():
        """Return whether the control diagnostics counted the refusals."""
        values = control_values(diagnostics)
        return (int(values.get('refused goals', 0)) >= count
                and reason in values.get('last refusal', ''))
    harness.spin_until(refused, 10.0)


@pytest.mark.parametrize('bad, reason', [
    (Float64(data=math.nan), 'outside the reachable'),
    (Float64(data=math.inf), 'outside the reachable'),
    (Float64(data=0.5), 'outside the reachable'),
    (Float64(data=-0.01), 'outside the reachable'),
])
def test_bad_setpoints_are_refused_and_the_last_good_one_kept(harness, bad, reason):
    make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    good = Republisher(harness, Float64, 'strain_setpoint', Float64(data=0.02))
    harness.spin_until(lambda: len(states) > 1200, 20.0)
    bad_publisher = harness.node.create_publisher(Float64, 'strain_setpoint', 10)
    bad_publisher.publish(bad)
    wait_for_refusals(harness, diagnostics, 1, reason)
    assert good.message.data == 0.02
    assert strains(states[-100:]) == pytest.approx(0.02, rel=0.02)


def bad_trajectories():
    far = 0.5 * REST_LENGTH
    return [
        (trajectory_message(['elbow'], [0.5], [[0.0]]), "unknown joint 'elbow'"),
        (trajectory_message([f'j{k}' for k in range(1000)], [0.5], [[0.0] * 1000]),
         '1000 joint names'),
        (trajectory_message(['hasel'], np.arange(1, 10 ** 5 + 1) * 1e-4,
                            np.full((10 ** 5, 1), 0.01 * REST_LENGTH)), 'points'),
        (trajectory_message(['hasel'], [0.5, 0.4], [[0.0], [0.0]]), 'increase'),
        (trajectory_message(['hasel'], [0.5], [[far]]), 'outside the reachable'),
        (trajectory_message(['hasel'], [0.5], [[math.nan]]), 'non-finite'),
        (trajectory_message(['hasel'], [0.5], [[0.0, 0.0]]), 'one position per joint'),
    ]


def test_bad_trajectories_are_refused_with_the_reason(harness):
    make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    publisher = harness.node.create_publisher(JointTrajectory, 'joint_trajectory', 10)
    harness.spin_until(lambda: publisher.get_subscription_count() and states, 10.0)
    for count, (message, reason) in enumerate(bad_trajectories(), start=1):
        publisher.publish(message)
        wait_for_refusals(harness, diagnostics, count, reason)
    assert {state.effort[0] for state in states} == {0.0}


def test_a_setpoint_array_of_the_wrong_length_is_refused(harness):
    make_plant(harness, joints=['a', 'b'])
    states = harness.record(JointState, 'joint_states')
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    publisher = harness.node.create_publisher(Float64MultiArray, 'strain_setpoint', 10)
    harness.spin_until(lambda: publisher.get_subscription_count() and states, 10.0)
    publisher.publish(Float64MultiArray(data=[0.01, 0.02, 0.03]))
    wait_for_refusals(harness, diagnostics, 1, '3 strain setpoints for 2 joints')


def test_voltage_mode_refuses_strain_goals_and_strain_mode_voltage_commands(harness):
    plant = make_plant(harness, control_mode='voltage')
    states = harness.record(JointState, 'joint_states')
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    setpoint = harness.node.create_publisher(Float64, 'strain_setpoint', 10)
    harness.spin_until(lambda: setpoint.get_subscription_count() and states, 10.0)
    setpoint.publish(Float64(data=0.02))
    wait_for_refusals(harness, diagnostics, 1, 'needs control_mode strain')
    assert plant.set_parameters([Parameter('control_mode', value='strain')])[0].successful
    voltage = harness.node.create_publisher(Float64, 'voltage_command', 10)
    harness.spin_until(lambda: voltage.get_subscription_count(), 10.0)
    voltage.publish(Float64(data=3000.0))
    harness.spin_until(lambda: 'control_mode is strain' in plant.loop.refused_reason, 5.0)


def test_control_mode_changes_only_at_0_volts(harness):
    plant = make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    Republisher(harness, Float64, 'strain_setpoint', Float64(data=0.02))
    harness.spin_until(lambda: states and abs(states[-1].effort[0]) > 0.0, 10.0)
    gain = plant.values['proportional_gain'] + 1.0
    for name, value in (('control_mode', 'voltage'), ('proportional_gain', gain)):
        result = plant.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and 'only at 0 V' in result.reason
    assert plant.values['control_mode'] == 'strain'
    assert plant.loop.control is not None


def test_on_simulated_time_the_batches_wait_for_the_strain_modes_command_streams(harness):
    plant = make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    voltage = harness.node.create_publisher(Float64, 'voltage_command', 10)
    harness.spin_until(lambda: states and voltage.get_subscription_count(), 10.0)
    assert not plant.commands.commanded()           # voltages are not its commands now
    setpoint = harness.node.create_publisher(Float64, 'strain_setpoint', 10)
    harness.spin_until(lambda: setpoint.get_subscription_count(), 10.0)
    harness.spin_until(plant.commands.commanded, 10.0)
    plant.loop.control.offer(Setpoints({0: 0.02}))
    assert plant.loop.command_waiting               # a goal waits, as a command would
