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

"""The installed plant on the /clock of another process (use_sim_time), over topics."""

import math
import signal
import subprocess

from clock_process import Clock
import pytest
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from hasel_ros.config.paramfile import preset_path
from hasel_ros.model.simulator import ActuatorSimulator

START = 1000.0
"""s: the outside clock's first time, far from the plant's own 0."""

STEP = 1e-3
"""s per /clock message: the plant's sample period at 1000 Hz."""

RATE = 500.0
"""/clock messages per real second: the clock runs at half real time."""

MS = 1_000_000


def stamp_ns(state):
    return Time.from_msg(state.header.stamp).nanoseconds


def start(install_tree, tmp_path, name, *arguments):
    """Start the installed executable ``name``; its output goes to ``tmp_path``/name.log."""
    with (tmp_path / f'{name}.log').open('w') as log:
        return subprocess.Popen([str(install_tree / 'lib' / 'hasel_ros' / name), *arguments],
                                stdout=log, stderr=subprocess.STDOUT)


@pytest.fixture
def outside_clock(ros_domain):
    """Yield a Clock (test/clock_process.py) on the test's domain; stop it at the end."""
    clock = Clock(START, STEP, RATE)
    yield clock
    clock.stop()


def test_the_plant_samples_an_outside_clock_at_its_times_and_stands_when_it_stands(
        harness, processes, install_tree, tmp_path, outside_clock, viscous):
    simulator, rise = ActuatorSimulator(viscous), [0.0]

    def rise_at(interval_ns):
        """Return the stroke of the Fig. 3 actuator ``interval_ns`` after 6 kV came, m."""
        periods, rest = divmod(interval_ns, MS)
        assert rest == 0, f'{interval_ns} ns is not a whole number of periods'
        while len(rise) <= periods:    # one period at a time, as the plant's model steps
            rise.append(simulator.advance(STEP, 6000.0).stroke)
        return rise[periods]
    rise_at(300 * MS)       # the model's first steps in this process, before the commands

    processes.append(start(install_tree, tmp_path, 'plant', '--ros-args', '--params-file',
                           str(preset_path('fig3_viscous')), '-p', 'use_sim_time:=true'))
    states = harness.record(JointState, 'joint_states')
    command = harness.node.create_publisher(Float64, 'voltage_command', 10)
    commanding = harness.node.create_timer(0.02, lambda: command.publish(Float64(data=6000.0)))
    harness.spin_until(lambda: command.get_subscription_count() > 0 and states, 30.0)

    def risen():
        """Return whether the plant applied 6 kV for 0.2 s of the clock."""
        on = [stamp_ns(state) for state in states if state.effort[0] == 6000.0]
        return on and on[-1] - on[0] >= 200 * MS
    harness.spin_until(risen, 30.0)
    on = next(index for index, state in enumerate(states) if state.effort[0] == 6000.0)
    start_ns = stamp_ns(states[on])

    def off_the_rise(rising):
        """Return the samples of ``rising`` that are not the model's rise at their stamps."""
        return [(stamp_ns(state) - start_ns, state.position[0]) for state in rising
                if not math.isclose(state.position[0], rise_at(stamp_ns(state) - start_ns),
                                    rel_tol=1e-3, abs_tol=1e-12)]

    # Every sample is one of the clock's times, a period apart: no wall time in them.
    stamps = [stamp_ns(state) for state in states]
    assert (stamps[0] - round(START * 1e9)) % MS == 0
    assert {later - earlier for earlier, later in zip(stamps, stamps[1:])} == {MS}
    assert off_the_rise(states[on:]) == []

    # Paused for 1 s of real time (twice command_timeout), and no command meanwhile.
    paused_ns = outside_clock.pause()
    commanding.cancel()
    harness.spin_for(1.0)
    assert max(stamp_ns(state) for state in states) <= paused_ns
    outside_clock.run()
    commanding.reset()
    harness.spin_until(lambda: stamp_ns(states[-1]) >= paused_ns + 100 * MS, 30.0)
    after = [state for state in states if stamp_ns(state) > paused_ns]
    assert stamp_ns(after[0]) == paused_ns + MS
    # The watchdog counted the clock's time, and the actuator did not move while it stood.
    assert {state.effort[0] for state in after} == {6000.0}
    assert off_the_rise(after) == []


def test_a_launchs_shared_file_runs_the_three_nodes_on_the_simulators_clock(
        harness, processes, install_tree, tmp_path, outside_clock):
    # One file for every node of a launch, as with a simulator (Gazebo): its
    # use_sim_time and parameters of its own in /**.
    shared = tmp_path / 'shared.yaml'
    shared.write_text(preset_path('fig3_viscous').read_text().replace(
        '  ros__parameters:\n', '  ros__parameters:\n    use_sim_time: true\n'
        '    update_rate: 100\n    physics:\n      max_step_size: 0.001\n', 1))
    names = ('plant', 'observer', 'command')
    processes.extend(start(install_tree, tmp_path, name, '--ros-args', '--params-file',
                           str(shared)) for name in names)
    states = harness.record(JointState, 'joint_states')
    strains = harness.record(Float64, 'strain')

    def driven():
        """Return whether the command's 6 kV reached the plant and the observer reports."""
        return strains and any(state.effort[0] == 6000.0 for state in states)
    harness.spin_until(driven, 60.0)
    # the command's start_delay and the plant's samples are on the clock, from 1000 s on
    assert min(stamp_ns(state) for state in states) >= round(START * 1e9)
    for name, process in zip(names, processes):
        assert process.poll() is None, (tmp_path / f'{name}.log').read_text()
        process.send_signal(signal.SIGINT)
    for name, process in zip(names, processes):
        log = (tmp_path / f'{name}.log').read_text()
        assert process.wait(timeout=20.0) == 0, log
        assert ('[INFO]' in log and "ignoring what the parameter file's wildcard section gives "
                'and no hasel_ros node declares: update_rate, physics.max_step_size' in log), log
