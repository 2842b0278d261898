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
The plant's sample topics: joint_states, amplifier_monitor and electrical_states.

SampleTopics publishes each PlantSample of the plant's loop
(hasel_ros.plant_loop) while the plant is configured, active or not (as
ros2_control reads a hardware component's states while it is inactive), on
plain publishers of a plant node:
``joint_states`` (sensor_msgs/JointState: stroke m, velocity m/s, effort =
the monitored voltage, else the applied one, V), ``amplifier_monitor``
(sensor_msgs/BatteryState of the first joint, where the backend monitors
the amplifier) and, for self-sensed joints, ``electrical_states``
(sensor_msgs/JointState: position = the capacitance F, NaN where it is no
measurement; velocity = the monitored current A; effort = the pouch voltage
V; doc/interface.md).
"""

import math

from builtin_interfaces.msg import Time as TimeMessage
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Header

from hasel_ros.nodes.joint_state_frame import JointStateFrame
from hasel_ros.nodes.rclpy_private import publish_serialized

SAMPLE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
"""joint_states' and electrical_states': reliable, 1000 deep."""


class SampleTopics:
    """The publishers of a plant's samples, and the count published."""

    def __init__(self, node, names):
        """Create the publishers on ``node`` for the joints ``names``."""
        self.frame = JointStateFrame(names)
        self.published = 0
        """joint_states messages published."""
        self.joint_states = node.create_publisher(JointState, 'joint_states', SAMPLE_QOS)
        self._monitor = node.create_publisher(BatteryState, 'amplifier_monitor', 100)
        self._electrical = node.create_publisher(JointState, 'electrical_states', SAMPLE_QOS)

    def rename(self, names):
        """Name the joints of the next samples ``names``."""
        self.frame = JointStateFrame(names)

    def publish(self, sample):
        """Publish one PlantSample on every topic it has values for."""
        readings = sample.readings
        effort = np.where(np.isfinite(readings.voltage), readings.voltage, sample.applied)
        if sample.probes is not None:   # the drive: the probe is a sensing signal
            effort = effort - sample.probes
        self.joint_states.publish(self.frame.serialize(sample.stamp_ns, readings.stroke,
                                                       readings.velocity, effort))
        self.published += 1
        voltage, current = float(readings.voltage[0]), float(readings.current[0])
        if math.isfinite(voltage) or math.isfinite(current):  # a monitor: one actuator
            self._monitor.publish(BatteryState(
                header=Header(stamp=time_message(sample.stamp_ns)), voltage=voltage,
                current=current, charge=math.nan, capacity=math.nan,
                design_capacity=math.nan, percentage=math.nan, present=True))
        if sample.sensed is not None:
            capacitance, pouch = electrical_state(sample.sensed)
            self._electrical.publish(self.frame.serialize(sample.stamp_ns, capacitance,
                                                          readings.current, pouch))

    def publish_span(self, span):
        """
        Publish a SampleSpan (hasel_ros.sample_span) on joint_states, one message a sample.

        Its samples have no monitor: the effort is the applied voltage.
        """
        efforts = np.broadcast_to(span.applied, span.stroke.shape)
        publish_serialized(self.joint_states, self.frame.serialize_each(
            span.stamps_ns, span.stroke, span.velocity, efforts))
        self.published += len(span)


def electrical_state(sensed):
    """
    Return (capacitance F, pouch voltage V) per joint of ``sensed`` (SensedStrains or None).

    The capacitance is NaN where it is no measurement; the charge is their product.
    """
    capacitance = [s.estimate.capacitance if s is not None and s.valid else math.nan
                   for s in sensed]
    pouch = [math.nan if s is None else s.estimate.pouch_voltage for s in sensed]
    return capacitance, pouch


def time_message(nanoseconds):
    """Return builtin_interfaces/Time of ``nanoseconds``."""
    seconds, remainder = divmod(nanoseconds, 1_000_000_000)
    return TimeMessage(sec=seconds, nanosec=remainder)
