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
REP 107 diagnostics: one DiagnosticStatus per part of a node.

Updater is shaped like diagnostic_updater's (that package is not on PyPI):
``add(part, task)`` registers a function that fills in a Status, and the
updater publishes every part on /diagnostics once a ``period`` (steady time),
named ``<node>: <part>`` with the actuator as hardware_id; a part of one
joint of a node with several is ``<node>: <joint>: <part>``, that joint its
hardware_id.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


def hardware_id(node, joint_name):
    """Identify the actuator by namespace and joint name (e.g. gripper/finger1/hasel)."""
    namespace = node.get_namespace().strip('/')
    return f'{namespace}/{joint_name}' if namespace else joint_name


def status(node, part, hardware, level, message, values):
    """Return a DiagnosticStatus named ``<node>: <part>`` with ``values`` as key-values."""
    name = node.get_fully_qualified_name().lstrip('/')
    return DiagnosticStatus(
        level=level, name=f'{name}: {part}', message=message, hardware_id=hardware,
        values=[KeyValue(key=key, value=_text(value)) for key, value in values.items()])


def array(node, statuses):
    """Wrap statuses in a DiagnosticArray stamped with the node's clock."""
    return DiagnosticArray(header=_header(node), status=list(statuses))


def _header(node):
    message = DiagnosticArray().header
    message.stamp = node.get_clock().now().to_msg()
    return message


def or_na(value):
    """Return ``value``, or 'n/a' for None or NaN: a value not measured yet."""
    return 'n/a' if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _text(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


class Status:
    """One part's level, message and key-values while its task fills them in."""

    def __init__(self):
        """Start OK with no message and no values."""
        self.level = OK
        self.message = ''
        self.values = {}

    def summary(self, level, message):
        """Set the level and the message."""
        self.level, self.message = level, message

    def merge_summary(self, level, message):
        """Raise the level to ``level`` if higher (its message first); join equal ones."""
        if level > self.level:
            self.level = level
            self.message = f'{message}; {self.message}' if self.message else message
        elif level == self.level and message:
            self.message = f'{self.message}; {message}' if self.message else message

    def add(self, key, value):
        """Add one key-value (floats are shown with 6 significant digits)."""
        self.values[key] = value


class Updater:
    """Publishes a node's parts on /diagnostics every ``period`` s of steady time."""

    def __init__(self, node, joint_name, period=1.0):
        """``joint_name()`` names the actuator (the hardware_id follows its changes)."""
        self._node = node
        self._joint_name = joint_name
        self._tasks = []
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        node.create_timer(period, self.update, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def add(self, part, task, joint=None):
        """Call ``task(status)`` for ``part`` (of ``joint``, if given) at every update."""
        self._tasks.append((part, task, joint))

    def update(self):
        """Run every task and publish the result now."""
        node_hardware = hardware_id(self._node, self._joint_name())
        statuses = []
        for part, task, joint in self._tasks:
            result = Status()
            task(result)
            hardware = node_hardware if joint is None else hardware_id(self._node, joint)
            name = part if joint is None else f'{joint}: {part}'
            statuses.append(status(self._node, name, hardware, result.level, result.message,
                                   result.values))
        self._publisher.publish(array(self._node, statuses))
