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
The plant's command topics: voltages, strain setpoints, trajectories, joint commands.

CommandTopics subscribes, relative to the plant's namespace:

- ``voltage_command``: std_msgs/Float64, V (one joint), or
  ``voltage_commands``: Float64MultiArray (several: one per joint, in the
  order of ``joints``), handed serialized to the loop, which decodes only
  the latest (``decode_voltages``) in control_mode voltage;
- ``strain_setpoint``: std_msgs/Float64 (one joint) or Float64MultiArray
  (several: one strain per joint, in the order of ``joints``), strain;
- ``joint_trajectory``: trajectory_msgs/JointTrajectory: ``joint_names``
  (the plant's joints, any subset), each point's ``positions`` in the unit
  of joint_states position (stroke, m), ``time_from_start`` on the plant's
  clock from ``header.stamp`` (zero: on arrival);
- ``joint_commands``: sensor_msgs/JointState as topic_based_ros2_control's
  TopicBasedSystem publishes it: per named joint, ``position`` (stroke
  setpoint, m) in control_mode strain, ``effort`` (voltage, V) in
  control_mode voltage.

Each other message becomes a goal of the loop's JointControl
(hasel_ros.control.joint_control), or a voltage command, or is refused
whole with the reason (logged, counted in diagnostics): nothing of a
refused message is applied, and the last good goal stays.
"""

from dataclasses import dataclass
import math

import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from hasel_ros.control.joint_control import Setpoints, Trajectory
from hasel_ros.control.trajectory import check_points, MAX_POINTS

MAX_TRAJECTORY_BYTES = 16 * 1024 * 1024
"""A serialized JointTrajectory larger than this is refused unread."""

COMMAND_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
"""voltage_command: only the latest command counts, so DDS drops the stale ones."""

GOAL_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)
"""Setpoints and joint commands: each counts (a goal for one joint, the next for another)."""

TRAJECTORY_QOS = QoSProfile(depth=2, history=HistoryPolicy.KEEP_LAST,
                            reliability=ReliabilityPolicy.RELIABLE)
"""Trajectories: a new one replaces the running one, and at most two of up to
MAX_TRAJECTORY_BYTES wait in the queue."""


def voltage_command_type(several):
    """Return the type of the plant's voltage commands: Float64MultiArray for ``several``."""
    return Float64MultiArray if several else Float64


def decode_voltages(several, command):
    """
    Return the voltages (V, one per joint) of a serialized voltage command, in the sampler.

    A joint command's voltages ({joint index: V}) come decoded already.
    """
    if isinstance(command, dict):
        return command
    data = deserialize_message(command, voltage_command_type(several)).data
    return data if several else (data,)


@dataclass
class GoalCounters:
    """Goal messages accepted and refused, and why the last was refused."""

    accepted: int = 0
    refused: int = 0
    last_refusal: str = ''


class CommandTopics:
    """The subscriptions of a PlantNode for its commands and goals (module docstring)."""

    def __init__(self, plant):
        """Subscribe on ``plant`` (a PlantNode: its loop, joints and logger)."""
        self._plant = plant
        self.counters = GoalCounters()
        several = plant.several
        self.voltage_subscription = plant.create_subscription(
            voltage_command_type(several), 'voltage_commands' if several else 'voltage_command',
            plant.loop.offer, COMMAND_QOS, raw=True)
        self.setpoint_subscription = plant.create_subscription(
            Float64MultiArray if several else Float64, 'strain_setpoint', self._on_setpoint,
            GOAL_QOS)
        plant.create_subscription(JointTrajectory, 'joint_trajectory', self._on_trajectory,
                                  TRAJECTORY_QOS, raw=True)
        self.joint_command_subscription = plant.create_subscription(
            JointState, 'joint_commands', self._on_joint_commands, GOAL_QOS)

    def commanded(self):
        """Return whether a node publishes commands: voltages, or in strain mode setpoints."""
        streams = ((self.voltage_subscription, self.joint_command_subscription)
                   if self._plant.loop.control is None else
                   (self.setpoint_subscription, self.joint_command_subscription))
        return any(self._plant.count_publishers(subscription.topic_name)
                   for subscription in streams)

    def _control(self, what):
        control = self._plant.loop.control
        if control is None:
            raise ValueError(f'{what} needs control_mode strain (it is voltage)'
                             if self._plant.values['control_mode'] == 'voltage'
                             else f'{what} needs an active plant')
        return control

    def _offer(self, decode, message):
        """Offer what ``decode(message)`` gives; refuse the message for its ValueError."""
        try:
            offer, goal = decode(message)
        except ValueError as error:
            self.counters.refused += 1
            self.counters.last_refusal = str(error)
            self._plant.get_logger().warn(f'refused goal: {error}', throttle_duration_sec=1.0)
            return
        self.counters.accepted += 1
        offer(goal)

    def _on_setpoint(self, message):
        self._offer(self._setpoints, message)

    def _on_trajectory(self, serialized):
        self._offer(self._trajectory, serialized)

    def _on_joint_commands(self, message):
        self._offer(self._joint_commands, message)

    def _setpoints(self, message):
        control = self._control('a strain setpoint')
        values = message.data if self._plant.several else [message.data]
        if len(values) != len(control):
            raise ValueError(f'{len(values)} strain setpoints for {len(control)} joints')
        return control.offer, Setpoints({index: control.check_setpoint(index, value)
                                         for index, value in enumerate(values)})

    def _indices(self, names):
        """Return the joint indices of ``names``; ValueError for unknown or repeated ones."""
        joints = self._plant.joints
        if not names:
            raise ValueError(f'no joint names (this plant has {", ".join(joints)})')
        if len(names) > len(joints):
            raise ValueError(f'{len(names)} joint names for a plant of '
                             f'{_count(len(joints), "joint")} ({", ".join(joints)})')
        repeated = [name for name in names if names.count(name) > 1]
        if repeated:
            raise ValueError(f'joint {repeated[0]!r} named {names.count(repeated[0])} times')
        unknown = [name for name in names if name not in joints]
        if unknown:
            raise ValueError(f'unknown joint {unknown[0]!r} (this plant has '
                             f'{", ".join(joints)})')
        return [joints.index(name) for name in names]

    def _trajectory(self, serialized):
        control = self._control('a trajectory')
        if len(serialized) > MAX_TRAJECTORY_BYTES:
            raise ValueError(f'a trajectory of {len(serialized)} bytes (at most '
                             f'{MAX_TRAJECTORY_BYTES})')
        message = deserialize_message(serialized, JointTrajectory)
        indices = self._indices(list(message.joint_names))
        if not 1 <= len(message.points) <= MAX_POINTS:
            raise ValueError(f'a trajectory has 1 to {MAX_POINTS} points, not '
                             f'{len(message.points)}')
        if any(len(point.positions) != len(indices) for point in message.points):
            raise ValueError(f'a point without one position per joint ({len(indices)})')
        offsets = [point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec
                   for point in message.points]
        positions = np.array([point.positions for point in message.points], dtype=float)
        loop = self._plant.loop
        stamp_ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        start = loop.time if stamp_ns == 0 else (stamp_ns - loop.stamp_ns(0)) * 1e-9
        strains = {}
        for column, index in enumerate(indices):
            times, strains[index] = check_points(
                offsets, positions[:, column] / control.rest_lengths[index],
                control.reachable[index])
        return control.offer, Trajectory(start + times, strains)

    def _joint_commands(self, message):
        names = list(message.name)
        control = self._plant.loop.control
        field = 'effort' if control is None else 'position'
        values = list(getattr(message, field))
        if len(values) != len(names):
            raise ValueError(f'{_count(len(names), "name")} but {_count(len(values), field)} '
                             f'(control_mode {"voltage" if control is None else "strain"} '
                             f'takes one {field} per name)')
        indices = self._indices(names)
        if control is None:
            bad = [(name, value) for name, value in zip(names, values)
                   if not math.isfinite(value)]
            if bad:
                raise ValueError(f'a non-finite effort (voltage) {bad[0][1]!r} for joint '
                                 f'{bad[0][0]!r}')
            return self._plant.loop.offer, dict(zip(indices, values))
        return control.offer, Setpoints({
            index: control.check_setpoint(index, value / control.rest_lengths[index])
            for index, value in zip(indices, values)})


def _count(number, noun):
    """Return e.g. '1 position', '2 names': ``number`` and ``noun``, plural unless 1."""
    return f'{number} {noun}{"" if number == 1 else "s"}'
