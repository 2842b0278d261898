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
launch/hasel.launch.py under launch_testing: three nodes, their topics, 0 V at the end.

launch_testing's pytest plugin runs this module (or ``launch_test
test/test_launch.py``): the launch file comes up in a namespace on
simulated time, the active tests wait for the nodes and every topic, and
after launch_testing shuts the launch down (SIGINT, as Ctrl-C) the
post-shutdown tests require exit status 0 from every node and 0 V as the
last voltage_command and joint_states effort.  launch, launch_ros and
launch_testing are not on PyPI, so without a full ROS 2 install this module
is skipped.
"""

import os
import unittest

import pytest

REASON = ('launch_testing and launch_ros are not installed (not on PyPI); this runs on a full '
          'ROS 2 Jazzy install')
pytest.importorskip('launch_testing', reason=REASON)
pytest.importorskip('launch_ros', reason=REASON)

from ament_index_python.packages import get_package_share_directory  # noqa: E402
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
import launch_testing  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from hasel_ros.testing.domain import claim_domain  # noqa: E402
from hasel_ros.testing.probe import Probe  # noqa: E402

NAMESPACE = '/gripper/finger1'
TOPICS = [f'{NAMESPACE}/{name}' for name in (
    'joint_states', 'voltage_command', 'strain', 'rise_time', 'fall_time', 'regime')] + [
    '/diagnostics', '/clock']
NODES = {('plant', NAMESPACE), ('command', NAMESPACE), ('observer', NAMESPACE)}

STATE = {}
"""The domain lock and the probe, shared by the active and the post-shutdown tests."""


@pytest.mark.launch_test
def generate_test_description():
    """Launch the installed hasel.launch.py in NAMESPACE, simulated time, own domain."""
    domain, STATE['lock'] = claim_domain()
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    probe = STATE['probe'] = Probe(domain)
    STATE['commands'] = probe.record(f'{NAMESPACE}/voltage_command', Float64, depth=10, keep=1)
    STATE['states'] = probe.record(f'{NAMESPACE}/joint_states', JointState, depth=10, keep=1)
    launch_file = os.path.join(get_package_share_directory('hasel_ros'), 'launch',
                               'hasel.launch.py')
    return LaunchDescription([
        IncludeLaunchDescription(PythonLaunchDescriptionSource(launch_file), launch_arguments={
            'namespace': NAMESPACE.strip('/'), 'simulated_time': 'true',
            'time_scale': '5.0'}.items()),
        launch_testing.actions.ReadyToTest(),
    ])


class TestRunning(unittest.TestCase):
    """While the launch runs."""

    def test_three_nodes_and_every_topic_in_the_namespace(self):
        """plant, command and observer run in NAMESPACE and publish every topic."""
        probe = STATE['probe']
        probe.spin_until(lambda: NODES <= set(probe.node.get_node_names_and_namespaces()), 60.0)
        probe.wait_for_topics(TOPICS, timeout=60.0)

    def test_the_plant_applies_the_square_wave(self):
        """The plant applies a voltage: the 0 V at the end is the stop's doing."""
        states = STATE['states']
        STATE['probe'].spin_until(lambda: states and states[-1].effort[0] != 0.0, 60.0)


@launch_testing.post_shutdown_test()
class TestAfterCtrlC(unittest.TestCase):
    """After launch_testing's SIGINT."""

    def test_every_node_exits_with_status_0(self, proc_info):
        """Ctrl-C ends every node with exit status 0."""
        launch_testing.asserts.assertExitCodes(proc_info)

    def test_the_last_voltage_is_0_v(self):
        """The last voltage_command and joint_states effort are 0 V."""
        commands, states = STATE['commands'], STATE['states']
        probe = STATE['probe']
        try:
            probe.spin_until(lambda: commands and states and commands[-1].data == 0.0
                             and states[-1].effort[0] == 0.0, 10.0)
        finally:
            probe.close()
            STATE['lock'].close()
