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

"""The private rclpy APIs of hasel_ros.nodes.rclpy_private still do what the nodes need."""

import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from hasel_ros.nodes.rclpy_private import (
    parameter_overrides,
    PrivateApiChanged,
    publish_serialized,
    rcl_error,
)


def test_parameter_overrides_hold_the_command_line_and_the_constructors(ros_domain, tmp_path):
    path = tmp_path / 'params.yaml'
    path.write_text('/**:\n  ros__parameters:\n    viscosity: 0.5\n'
                    'other:\n  ros__parameters:\n    load_mass: 9.0\n')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain,
               args=['--ros-args', '--params-file', str(path), '-p', 'seed:=7'])
    try:
        node = rclpy.create_node('plant', context=context,
                                 parameter_overrides=[Parameter('amplitude', value=100.0)])
        values = {name: p.value for name, p in parameter_overrides(node).items()}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert values == {'viscosity': 0.5, 'seed': 7, 'amplitude': 100.0}


def test_a_bad_command_line_raises_rcl_error(tmp_path):
    error = rcl_error()
    assert issubclass(error, Exception)
    context = rclpy.Context()
    with pytest.raises(error):
        rclpy.init(context=context, args=['--ros-args', '--params-file',
                                          str(tmp_path / 'missing.yaml')])
    rclpy.try_shutdown(context=context)


def test_a_changed_api_is_reported_by_name():
    with pytest.raises(PrivateApiChanged, match='_parameter_overrides'):
        parameter_overrides(object())


def test_serialized_messages_are_published_in_order(ros_domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        node = rclpy.create_node('serialized', context=context)
        heard = []
        node.create_subscription(String, 'said', lambda message: heard.append(message.data), 10)
        publisher = node.create_publisher(String, 'said', 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        for _ in range(50):                 # until the subscription is matched
            if publisher.get_subscription_count():
                break
            executor.spin_once(timeout_sec=0.05)
        publish_serialized(publisher, [serialize_message(String(data=f'{index}'))
                                       for index in range(5)])
        for _ in range(50):
            if len(heard) == 5:
                break
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert heard == ['0', '1', '2', '3', '4']
