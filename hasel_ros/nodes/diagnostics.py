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

"""REP 107 diagnostics: one DiagnosticStatus per part of a node."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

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


def _text(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)
