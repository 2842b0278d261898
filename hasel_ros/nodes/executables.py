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
Entry points of the plant, command and observer executables: their usage without ROS.

``plant --help`` (``ros2 run hasel_ros plant --help``) prints the node's
usage at once, importing neither rclpy nor the model; any other command
line starts the node (hasel_ros.nodes.<name>.main).  A node has no options
of its own: the arguments from ``--ros-args`` up to ``--`` are rcl's, and a
``-h`` among them is not a request for this usage.
"""

import importlib
import os
import sys

SUMMARIES = {
    'plant': 'Peano-HASEL actuators on ROS 2, simulated or on a real amplifier: applies\n'
             'voltage_command through the safety layer, publishes joint_states (stroke m,\n'
             'velocity m/s, applied voltage V) and /diagnostics.',
    'command': 'commands for actuators: a voltage waveform on voltage_command (open loop),\n'
               "or strain setpoints for the plant's controller on joint_commands (closed loop).",
    'observer': 'strain, regime, rise and fall times of an actuator, cycle by cycle, from\n'
                "joint_states, beside the model's prediction.",
}
"""What each node does, for its usage."""

USAGE = """\
usage: {name} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r __ns:=/NS]]

{name}: {summary}

It takes ROS arguments only, after --ros-args:
  -p NAME:=VALUE       one parameter, SI units (e.g. -p load_mass:=0.6)
  --params-file FILE   a ROS 2 parameter file ("/**: ros__parameters: ..."), such
                       as the presets in share/hasel_ros/config
  -r __ns:=/NS         the node's namespace
Every parameter with its unit and range: doc/interface.md; what the node does:
doc/nodes.md."""
"""The usage of a node, formatted with its name and summary."""


def user_arguments(argv):
    """Return the command line ``argv`` without its ROS arguments (--ros-args ... --)."""
    kept, ros = [], False
    for token in argv:
        if token == '--ros-args':
            ros = True
        elif ros and token == '--':
            ros = False
        elif not ros:
            kept.append(token)
    return kept


def wants_help(argv):
    """Whether the command line ``argv`` (program name first) asks for -h or --help."""
    return any(token in ('-h', '--help') for token in user_arguments(argv)[1:])


def single_threaded_blas():
    """
    Make numpy's BLAS (OpenBLAS) run in the calling thread; call it before numpy is imported.

    A node's matrices are tiny, and a BLAS thread pool that wakes its
    threads on a busy 2-core machine made the strain controller's 3 x 3
    matrix exponential (scipy.linalg.expm) take 8 ms instead of 12 us: in
    the plant's sampling thread, 8 missed samples at 1 kHz.  A value the
    caller set is kept.
    """
    for variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS'):
        os.environ.setdefault(variable, '1')


def start(name, args=None):
    """Print node ``name``'s usage if ``args`` (default sys.argv) asks, else run the node."""
    if wants_help(sys.argv if args is None else args):
        print(USAGE.format(name=name, summary=SUMMARIES[name]))
        return 0
    single_threaded_blas()
    return importlib.import_module(f'hasel_ros.nodes.{name}').main(args)


def plant(args=None):
    """Entry point of the plant executable."""
    return start('plant', args)


def command(args=None):
    """Entry point of the command executable."""
    return start('command', args)


def observer(args=None):
    """Entry point of the observer executable."""
    return start('observer', args)
