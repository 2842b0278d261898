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

"""Shared fixtures: the paper's Fig. 3 actuators, the install tree, ROS test harness."""

import os
from pathlib import Path
import re
import signal
import subprocess
import time

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model.actuator import Actuator
from hasel_ros.testing.stack import STOP_TIMEOUT

REPO = Path(__file__).resolve().parent.parent
INSTALL = Path(os.environ.get('HASEL_ROS_INSTALL', REPO / 'install')) / 'hasel_ros'

FIG3 = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
"""The paper's Fig. 3 actuator as config/fig3_viscous.yaml gives it."""


def fig3(viscosity):
    """Return the Fig. 3 actuator (12 x 4 cm L0WS shell, 0.6 kg, 6 kV) with an oil, Pa s."""
    return FIG3.with_values(viscosity=viscosity)


@pytest.fixture
def make_fig3():
    """Return the function fig3(viscosity)."""
    return fig3


@pytest.fixture
def viscous():
    return fig3(0.96)


@pytest.fixture
def inertial():
    return fig3(4.6e-3)


@pytest.fixture(scope='session')
def repo():
    """Return the repository root."""
    return REPO


@pytest.fixture(scope='session')
def install_tree():
    """Return the colcon install prefix install/hasel_ros; fail if it is not built."""
    if not (INSTALL / 'share' / 'hasel_ros' / 'package.xml').is_file():
        pytest.fail(f'no colcon install tree at {INSTALL}; run ./run_tests.sh')
    return INSTALL


@pytest.fixture
def ros_domain(hasel_domain):
    """Give the test its own ROS_DOMAIN_ID (and localhost discovery) for every process."""
    # The test kit's fixture (hasel_ros.testing): its domain locks keep every test
    # on the machine, ours or a downstream package's, on a domain of its own.
    return hasel_domain


@pytest.fixture
def processes(ros_domain):
    """
    Yield a list for the test's node processes; stop those still running at the end.

    SIGINT first, as Ctrl-C would: a node killed outright leaves its DDS
    participant and its Fast DDS shared-memory segments behind for the
    processes of later tests.  SIGKILL only after the testing kit's
    STOP_TIMEOUT s, as its stacks do.
    """
    started = []
    yield started
    for process in started:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    for process in started:
        try:
            process.communicate(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()


class Harness:
    """A test-side ROS node: publishes commands, records topics, spins until a condition."""

    def __init__(self, context, namespace='/'):
        """Create the node in ``context`` under ``namespace``."""
        self.context = context
        self.node = rclpy.create_node('harness', namespace=namespace, context=context)
        self.executor = EventsExecutor(context=context)
        self.executor.add_node(self.node)
        self.received = {}

    def record(self, message_type, topic, depth=1000):
        """Keep every message of ``topic`` in ``self.received[topic]``."""
        self.received[topic] = []
        self.node.create_subscription(
            message_type, topic, self.received[topic].append,
            QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))
        return self.received[topic]

    def add(self, node):
        """Spin another in-process node together with the harness."""
        self.executor.add_node(node)
        return node

    def wait_for_publishers(self, topics, timeout=20.0):
        """Spin until each of ``topics`` has a publisher in the graph."""
        def discovered():
            """Return whether every topic has a publisher."""
            return all(self.node.count_publishers(topic) for topic in topics)
        self.spin_until(discovered, timeout)

    def spin_for(self, seconds):
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, condition, timeout):
        """Spin until ``condition()`` holds; fail the test after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s: {condition.__doc__ or condition}')
            self.executor.spin_once(timeout_sec=0.01)


class LoggedLines:
    """
    The lines that the in-process nodes' loggers write to standard error (pytest's capfd).

    Not /rosout: rcl keeps one rosout publisher per logger name, and a node
    destroyed while a newer one of the same name lives unregisters it, so
    that the newer node's lines never reach the topic (rcl's own warning in
    logging_rosout.c, ros2/rcl#984); a test file creates one plant after another.
    """

    LINE = re.compile(r'^\[(?P<level>[A-Z]+)\] \[[0-9.]+\] \[(?P<name>[^\]]+)\]: (?P<text>.*)$')

    def __init__(self, capfd):
        """Read from ``capfd``."""
        self._capfd, self._lines = capfd, []

    def texts(self, name, level=None):
        """Return node ``name``'s lines so far, of ``level`` ('INFO', 'WARN', ...) if given."""
        for line in self._capfd.readouterr().err.splitlines():
            match = self.LINE.match(line)
            if match:
                self._lines.append((match['name'], match['level'], match['text']))
        return [text for node, kind, text in self._lines
                if node == name and level in (None, kind)]


@pytest.fixture
def logged(capfd):
    """Return the LoggedLines of the test's in-process nodes."""
    return LoggedLines(capfd)


@pytest.fixture
def harness(ros_domain):
    """Yield a Harness in a fresh rclpy context on the test's own domain."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    created = Harness(context)
    yield created
    for node in created.executor.get_nodes():
        # Remove before destroying: destroy_node() wakes the node's executor.
        created.executor.remove_node(node)
        node.destroy_node()
    created.executor.shutdown()
    rclpy.try_shutdown(context=context)
