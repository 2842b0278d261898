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
One actuator's hasel_ros executables as separate processes, and their 0 V stop.

The executables are the installed ones, found like ``ros2 run`` finds them:
the first prefix of ``AMENT_PREFIX_PATH`` whose ament index lists
hasel_ros, then ``lib/hasel_ros/<executable>``.  Each process inherits the
test's environment (the domain of ``hasel_domain``) and writes its output to
a log file.  ``Stack.stop`` sends SIGINT, waits for every process by
condition, kills one that outlives STOP_TIMEOUT, and then requires exit
status 0 and 0 V as the last voltage_command and the last joint_states
effort.
"""

import os
from pathlib import Path
import signal
import subprocess

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from hasel_ros.config.paramfile import preset_path

NODES = ('plant', 'command', 'observer')
"""The executables a stack runs by default, one process each."""

STOP_TIMEOUT = 20.0
"""s a process has to exit after SIGINT before it is killed."""

LAST_MESSAGE_TIMEOUT = 5.0
"""s to wait, after the processes exited, for their last messages to arrive."""


def executable(name, package='hasel_ros'):
    """Return the path of ``package``'s installed executable ``name`` (ament index)."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        if (Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / package).is_file():
            path = Path(prefix) / 'lib' / package / name
            if not path.is_file():
                raise FileNotFoundError(f'{package} in {prefix} has no executable {name!r}')
            return path
    raise FileNotFoundError(f'no {package} in AMENT_PREFIX_PATH ({", ".join(prefixes) or "empty"})'
                            '; source the workspace (install/setup.bash) first')


class Stack:
    """plant, command and observer (or bringup) of one actuator in ``namespace``, as processes."""

    def __init__(self, probe, log_directory, namespace='', preset=None, params=None,
                 parameters=None, nodes=NODES, simulated_time=False, time_scale=1.0):
        """
        Start the ``nodes`` (names of executables: plant, command, observer or bringup).

        ``preset`` (a file in hasel_ros' config/) or ``params`` (a parameter
        file) describes the actuator; ``parameters`` ({name: value}) override
        it for every node.  On ``simulated_time`` the plant owns /clock at
        ``time_scale`` and the others follow it.  ``probe`` (a Probe) watches
        the last voltage_command and joint_states for the stop.
        """
        self.probe = probe
        self.namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self.log_directory = Path(log_directory)
        self.params_file = preset_path(preset) if preset else params
        self.parameters = dict(parameters or {})
        self.simulated_time = simulated_time
        self.time_scale = time_scale
        self._last = {topic: probe.record(self.topic(topic), message_type, depth=10, keep=1)
                      for topic, message_type in (('voltage_command', Float64),
                                                  ('joint_states', JointState))}
        self.processes = {}
        for node in nodes:
            self.start(node)

    def topic(self, name):
        """Return the full name of the stack's topic ``name`` (``joint_states``)."""
        return name if name.startswith('/') else f'{self.namespace}/{name}'

    def start(self, node):
        """Start the executable ``node`` of the stack; return its Popen."""
        log = (self.log_directory / f'{node}.log').open('w')
        self.processes[node] = subprocess.Popen(
            [str(executable(node)), *self._arguments(node)], stdout=log,
            stderr=subprocess.STDOUT, text=True)
        log.close()
        return self.processes[node]

    def _arguments(self, node):
        parameters = dict(self.parameters)
        arguments = []
        if node == 'bringup':
            arguments = ['--namespace', self.namespace or '/']
            if self.simulated_time:
                arguments += ['--simulated-time', '--time-scale', str(self.time_scale)]
        elif node == 'plant':
            parameters.update(simulated_time=self.simulated_time, time_scale=self.time_scale)
        else:
            parameters['use_sim_time'] = self.simulated_time
        if self.params_file and node == 'bringup':
            arguments += ['--params', str(self.params_file)]
        arguments.append('--ros-args')
        if self.params_file and node != 'bringup':
            arguments += ['--params-file', str(self.params_file)]
        if self.namespace and node != 'bringup':
            arguments += ['-r', f'__ns:={self.namespace}']
        for name, value in parameters.items():
            arguments += ['-p', f'{name}:={_literal(value)}']
        return arguments

    def wait_for_topics(self, names=('joint_states', 'voltage_command', 'strain'), timeout=30.0):
        """Spin the probe until each of the stack's topics ``names`` has a publisher."""
        self.probe.wait_for_topics([self.topic(name) for name in names], timeout)

    def set_parameters(self, node, timeout=30.0, **values):
        """Set parameters of the running ``node`` (plant, command, observer) over its service."""
        client = AsyncParameterClient(self.probe.node, f'{self.namespace}/{node}')
        self.probe.spin_until(client.services_are_ready, timeout)
        future = client.set_parameters([Parameter(name, value=value)
                                        for name, value in values.items()])
        self.probe.spin_until(future.done, timeout)
        refused = [result.reason for result in future.result().results if not result.successful]
        assert not refused, f'{node} refused {values}: {refused}'

    def log(self, node):
        """Return what the process ``node`` printed so far."""
        return (self.log_directory / f'{node}.log').read_text()

    def stop(self):
        """SIGINT every process; fail unless all exit with status 0 and the last voltage is 0 V."""
        running = [p for p in self.processes.values() if p.poll() is None]
        for process in running:
            process.send_signal(signal.SIGINT)
        problems = []
        try:
            self.probe.spin_until(lambda: all(p.poll() is not None for p in running),
                                  STOP_TIMEOUT)
        except pytest.fail.Exception:
            problems.append(f'still running {STOP_TIMEOUT} s after SIGINT, killed')
        for node, process in self.processes.items():
            if process.poll() is None:
                process.kill()
            process.wait()
            if process.returncode != 0:
                problems.append(f'{node} exited with status {process.returncode}:\n'
                                f'{self.log(node)[-2000:]}')

        def last_voltages():
            """Return the last voltage_command and joint_states effort heard, V."""
            commands, states = self._last['voltage_command'], self._last['joint_states']
            return ([commands[-1].data] if commands else []) + (
                [states[-1].effort[0]] if states and len(states[-1].effort) else [])

        def at_zero_volts():
            return all(voltage == 0.0 for voltage in last_voltages())
        try:
            self.probe.spin_until(at_zero_volts, LAST_MESSAGE_TIMEOUT)
        except pytest.fail.Exception:
            problems.append(f'the last voltage_command and joint_states effort are '
                            f'{last_voltages()} V, not 0 V')
        assert not problems, f'stack {self.namespace or "/"}: ' + '; '.join(problems)


def _literal(value):
    """Return ``value`` as a ROS command-line parameter literal."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_literal(item) for item in value) + ']'
    return str(value)
