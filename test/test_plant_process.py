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

"""The installed plant executable as a process in a namespace, over topics."""

import contextlib
import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from hasel_ros.analysis import recording
from hasel_ros.config.node_settings import FIG3_VISCOUS
from hasel_ros.model.actuator import Actuator
from hasel_ros.testing.probe import status_in

NAMESPACE = '/rig/finger1'


def start_plant(install_tree, *parameters):
    arguments = ['--ros-args', '-r', f'__ns:={NAMESPACE}']
    for assignment in parameters:
        arguments += ['-p', assignment]
    return subprocess.Popen([str(install_tree / 'lib' / 'hasel_ros' / 'plant'), *arguments],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture
def plant_process(install_tree, processes):
    """Return start(*parameters): a plant in NAMESPACE that the test's end stops."""
    def start(*parameters):
        processes.append(start_plant(install_tree, *parameters))
        return processes[-1]
    return start


def hold(harness, publisher, states, volts, seconds, timeout=20.0):
    """
    Publish ``volts`` at 50 Hz until the plant has applied them for ``seconds``.

    Counted in sample time, over one unbroken run of samples at ``volts``:
    commands lost before the plant's reader matched, samples still in flight
    and a stalled machine all leave it the same.  Return the run's last index.
    """
    deadline = time.monotonic() + timeout + seconds
    run_start, checked = None, len(states)
    while time.monotonic() < deadline:
        publisher.publish(Float64(data=volts))
        harness.spin_for(0.02)
        for index in range(checked, len(states)):
            if states[index].effort[0] != volts:
                run_start = None
            elif run_start is None:
                run_start = index
        checked = len(states)
        if run_start is not None and (stamp_seconds(states[checked - 1])
                                      - stamp_seconds(states[run_start]) >= seconds):
            return checked - 1
    pytest.fail(f'the plant did not apply {volts} V for {seconds} s')


def stamp_seconds(state):
    return recording.stamp_seconds(state.header.stamp)


def test_voltage_step_contracts_to_the_closed_form_equilibrium(harness, plant_process):
    plant_process('joint_name:=finger1_hasel')
    states = harness.record(JointState, f'{NAMESPACE}/joint_states')
    command = harness.node.create_publisher(Float64, f'{NAMESPACE}/voltage_command', 10)
    harness.spin_until(lambda: command.get_subscription_count() > 0 and len(states) > 10, 20.0)
    contracted = states[hold(harness, command, states, 6000.0, 3.0)]
    released = states[hold(harness, command, states, 0.0, 3.0)]
    actuator = Actuator.from_mapping(FIG3_VISCOUS)
    e_eq = actuator.equilibrium_strain()
    assert contracted.name == ['finger1_hasel'] and list(contracted.effort) == [6000.0]
    assert contracted.position[0] / actuator.rest_length == pytest.approx(e_eq, rel=0.01)
    assert abs(contracted.velocity[0]) < 1e-6
    assert released.position[0] < 1e-3 * contracted.position[0]
    stamps = [stamp_seconds(state) for state in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # Velocity is the derivative of position: central differences while moving,
    # over consecutive samples.  Sample k is read under the voltage applied at
    # k - 1; the sample right after a switch, still in the viscous response's
    # sub-millisecond velocity transient, is left out (effort k - 2 = k - 1 = k).
    moving = [k for k in range(2, len(states) - 1)
              if abs(states[k].velocity[0]) > 1e-3 and stamps[k + 1] - stamps[k - 2] < 0.0035
              and len({states[j].effort[0] for j in (k - 2, k - 1, k)}) == 1]
    assert len(moving) > 100
    for k in moving:
        slope = (states[k + 1].position[0] - states[k - 1].position[0]) / (
            stamps[k + 1] - stamps[k - 1])
        assert slope == pytest.approx(states[k].velocity[0], rel=0.05)
    efforts = {state.effort[0] for state in states}
    assert efforts == {0.0, 6000.0}


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_cleanly_at_zero_volts(harness, plant_process, signum):
    process = plant_process()
    states = harness.record(JointState, f'{NAMESPACE}/joint_states')
    command = harness.node.create_publisher(Float64, f'{NAMESPACE}/voltage_command', 10)
    harness.spin_until(lambda: command.get_subscription_count() > 0 and len(states) > 10, 20.0)
    hold(harness, command, states, 6000.0, 0.0)
    process.send_signal(signum)
    output, _ = process.communicate(timeout=10)
    assert process.returncode == 0, output
    harness.spin_until(lambda: list(states[-1].effort) == [0.0], 5.0)
    harness.spin_for(0.1)
    assert list(states[-1].effort) == [0.0]
    assert 'stopped at 0 V' in output


def test_bad_parameter_file_value_exits_with_a_message(plant_process):
    process = plant_process('load_mass:=-0.6')
    output, _ = process.communicate(timeout=20)
    assert process.returncode == 1
    assert 'load_mass must be a finite number in [0.001, 100] kg' in output
    assert 'Traceback' not in output


def test_simulated_time_publishes_the_clock_with_the_samples(harness, plant_process):
    plant_process('simulated_time:=true', 'time_scale:=20.0')
    states = harness.record(JointState, f'{NAMESPACE}/joint_states')
    clock = harness.record(Clock, '/clock')
    harness.spin_until(lambda: len(clock) > 50 and len(states) > 2000, 20.0)
    clock_times = [c.clock.sec + 1e-9 * c.clock.nanosec for c in clock]
    assert all(b > a for a, b in zip(clock_times, clock_times[1:]))
    # The clock stands on the 1 ms sample grid of the samples.
    assert all(abs(t * 1e3 - round(t * 1e3)) < 1e-6 for t in clock_times)
    # Samples 1 ms apart; a test that falls behind at 20 kHz may lose some, so
    # gaps are whole periods and the smallest is one.
    steps = np.diff(sorted(stamp_seconds(state) for state in states)) * 1e3
    assert min(steps) == pytest.approx(1.0) and np.allclose(steps, np.round(steps))


# The flooder runs at the lowest priority: the test judges what the commands
# cost the plant, not the CPU that a busy loop takes from a 2-core machine.
FLOODER = """
import os, sys, time
import rclpy
os.nice(19)
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node('flooder')
publisher = node.create_publisher(Float64, sys.argv[1], 10)
while publisher.get_subscription_count() == 0:
    time.sleep(0.01)
print('flooding', flush=True)
deadline, count = time.monotonic() + float(sys.argv[2]), 0
while time.monotonic() < deadline:
    publisher.publish(Float64(data=5000.0))
    count += 1
print(count, flush=True)
"""


def samples_between(states, start, seconds):
    """Stamps (s) of the samples in [start, start + seconds)."""
    stamps = np.array([stamp_seconds(state) for state in states])
    return np.sort(stamps[(stamps >= start) & (stamps < start + seconds)])


def taken_share(arrays, start, seconds):
    """
    Share of its deadlines that the plant met in [start, start + seconds) (s), by its diagnostics.

    From the totals of ``samples`` and ``missed deadlines`` in the first and
    the last ``timing`` status stamped within the window: the plant's own
    count, which samples that a subscriber failed to take do not change.
    """
    timing = [status_in(array, 'timing')[1] for array in arrays
              if start <= stamp_seconds(array) < start + seconds]
    totals = [(float(values['samples']), float(values['missed deadlines']))
              for values in timing if values]
    assert len(totals) >= 3, f'{len(totals)} timing statuses in the window'
    samples, missed = np.subtract(totals[-1], totals[0])
    return samples / (samples + missed)


FLOOD_ROUNDS = 3
"""Quiet-then-flooded rounds the flood test may take: the machine's own stalls (a shared VM
here) last seconds and hit quiet and flooded windows alike; a plant that the flood
starves loses in every round."""

FLOODED_SHARE = 0.5
"""
Share of its quiet-window rate of met deadlines that the plant keeps under the flood.

On this 2-core VM the flooder takes a core and the plant's executor the other:
in December 2026 the flooded share was 0.62-0.94 of the quiet one (quiet
0.64-0.99 from run to run), the same for the plant of 1769b20; 0.9, the
earlier bound, failed two runs in three of either.
"""


def quiet_then_flooded(harness, states, arrays, window):
    """
    Return (quiet share, flooded share, commands published, flooded samples' times).

    The shares of deadlines met (taken_share) in a quiet window of ``window`` s
    and in the next one under a flood of voltage commands.
    """
    quiet_start = stamp_seconds(states[-1])
    harness.spin_until(lambda: stamp_seconds(states[-1]) > quiet_start + window + 0.1, 30.0)
    flooder = subprocess.Popen([sys.executable, '-c', FLOODER, f'{NAMESPACE}/voltage_command',
                                str(window + 2.0)], stdout=subprocess.PIPE, text=True)
    try:
        assert flooder.stdout.readline().strip() == 'flooding'
        harness.spin_until(lambda: states[-1].effort[0] == 5000.0, 10.0)
        flood_start = stamp_seconds(states[-1])
        harness.spin_until(lambda: stamp_seconds(states[-1]) > flood_start + window + 0.1,
                           30.0)
        published = int(flooder.communicate(timeout=30)[0])
    finally:
        flooder.kill()
    harness.spin_until(lambda: states[-1].effort[0] == 0.0, 10.0)    # the watchdog
    return (taken_share(arrays, quiet_start, window), taken_share(arrays, flood_start, window),
            published, samples_between(states, flood_start, window))


def test_a_command_flood_does_not_starve_the_plant(harness, plant_process):
    plant_process('command_timeout:=0.5')
    states = harness.record(JointState, f'{NAMESPACE}/joint_states', depth=20000)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    harness.spin_until(lambda: len(states) > 10, 20.0)
    rounds = []
    for _ in range(FLOOD_ROUNDS):
        quiet, flooded, published, times = quiet_then_flooded(harness, states, arrays, 4.0)
        assert published > 10 * len(times)                # a flood: many commands per sample
        rounds.append((round(quiet, 3), round(flooded, 3), float(np.diff(times).max())))
        if flooded >= FLOODED_SHARE * quiet and rounds[-1][2] <= 0.050:
            return
    pytest.fail(f'in every round the flood cost the plant over {1 - FLOODED_SHARE:.0%} of its '
                f'deadlines, or a gap over 50 ms (quiet share, flooded share, largest gap s): '
                f'{rounds}')


BUSY = 'while True:\n    pass\n'
"""One CPU-bound loop."""


@contextlib.contextmanager
def busy_cores():
    """Keep every core busy meanwhile: one CPU-bound loop per core, at normal priority."""
    loops = [subprocess.Popen([sys.executable, '-c', BUSY]) for _ in range(os.cpu_count())]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def stamp_ns(state):
    return state.header.stamp.sec * 1_000_000_000 + state.header.stamp.nanosec


def one_grid(states, period_ns=1_000_000):
    """
    Return whether every sample lies on the 1 ms grid of the first: one plant's.

    A plant stamps sample k at its start's ROS time + k periods, so another
    plant's samples lie off the grid (by the ns between the two starts).
    """
    origin = stamp_ns(states[0])
    return all((stamp_ns(state) - origin) % period_ns == 0 for state in states)


def assert_refused(process):
    """Assert that ``process`` was a plant refused for the joint 'hasel'."""
    output, _ = process.communicate(timeout=10)
    assert process.returncode == 1, output
    assert "joint 'hasel' is already" in output and 'one plant per actuator' in output, output
    assert 'Traceback' not in output


@pytest.mark.parametrize('attempt', range(3))
def test_a_second_plant_for_the_same_joint_is_refused_on_a_busy_machine(
        harness, plant_process, attempt):
    """
    With every core busy, the second plant exits 1 at start, before it publishes.

    Three times: the check on DDS discovery alone refused 11 of 20 such tries.
    """
    plant_process()
    states = harness.record(JointState, f'{NAMESPACE}/joint_states')
    harness.spin_until(lambda: len(states) > 10, 20.0)
    with busy_cores():
        second = plant_process()

        def exited_or_published():
            """Return whether the second plant exited or a sample of it came."""
            return second.poll() is not None or not one_grid([states[0], states[-1]])
        harness.spin_until(exited_or_published, 30.0)
    assert one_grid(states), 'the second plant published'
    assert_refused(second)


def test_of_two_plants_started_at_once_for_one_joint_one_runs(harness, plant_process):
    """Two plants started at once for one joint: one runs, the other exits 1 at start."""
    plants = [plant_process(), plant_process()]
    states = harness.record(JointState, f'{NAMESPACE}/joint_states')

    def one_exited_and_one_publishes():
        """Return whether a plant exited and samples came."""
        return any(plant.poll() is not None for plant in plants) and len(states) > 10
    harness.spin_until(one_exited_and_one_publishes, 30.0)
    harness.spin_for(1.0)
    running = [plant for plant in plants if plant.poll() is None]
    assert len(running) == 1 and one_grid(states)
    assert_refused(next(plant for plant in plants if plant.poll() is not None))
