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
One actuator: plant, command and observer in a namespace, on one parameter file.

    ros2 launch hasel_ros hasel.launch.py namespace:=gripper/finger1 \
        params_file:=/path/to/actuator.yaml simulated_time:=true

On simulated time the plant owns /clock and the other two nodes follow it.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Declare the arguments and the three nodes."""
    namespace = LaunchConfiguration('namespace')
    params_file = LaunchConfiguration('params_file')
    simulated = ParameterValue(LaunchConfiguration('simulated_time'), value_type=bool)
    time_scale = ParameterValue(LaunchConfiguration('time_scale'), value_type=float)
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the actuator, e.g. gripper/finger1'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('hasel_ros'), 'config', 'fig3_viscous.yaml']),
            description='ROS 2 parameter file describing the actuator for all nodes'),
        DeclareLaunchArgument('simulated_time', default_value='false',
                              description='the plant owns /clock; the others follow it'),
        DeclareLaunchArgument('time_scale', default_value='1.0',
                              description='simulated seconds per real second (0 = max)'),
        Node(package='hasel_ros', executable='plant', namespace=namespace,
             parameters=[params_file, {'simulated_time': simulated,
                                       'time_scale': time_scale}]),
        Node(package='hasel_ros', executable='command', namespace=namespace,
             parameters=[params_file, {'use_sim_time': simulated}]),
        Node(package='hasel_ros', executable='observer', namespace=namespace,
             parameters=[params_file, {'use_sim_time': simulated}]),
    ])
