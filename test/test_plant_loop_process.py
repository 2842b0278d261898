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

"""The plant node with its loop in a process of its own (loop_process: true)."""

import os
from pathlib import Path
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger
from test_hardware_plant import armed, emulator, serial_plant, voltages  # noqa: F401
from test_loop_process import _running
from test_plant_control import Republisher, REST_LENGTH, VISCOUS
from test_plant_node import (
    Commander,
    connect,
    emergency_stop,
    stamp_nanoseconds,
    wait_for_diagnostics,
    wait_for_effort,
)

from hasel_ros.model.actuator import ParameterError
from hasel_ros.nodes.plant import PlantNode

PERIOD_NS = 1_000_000


def make_plant(harness, **overrides):
    values = {'loop_process': True, **overrides}
    parameters = [Parameter(name, value=value) for name, value in values.items()]
    return harness.add(PlantNode(context=harness.context, parameter_overrides=parameters))


def _children():
    """Return the pids of this process's children that run."""
    found = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == os.getpid() and fields[0] != 'Z':
            found.append(int(stat.parent.name))
    return found


def test_commands_reach_the_loop_and_a_stalled_executor_does_not_stall_it(harness):
    plant = make_plant(harness)
    states, command = connect(harness)
    assert plant.loop.process.process.is_alive()
    Commander(harness, command, 3000.0)
    wait_for_effort(harness, states, 3000.0)
    before = len(states)
    stall_ns = plant.get_clock().now().nanoseconds
    end = time.monotonic() + 0.3
    while time.monotonic() < end:       # the node's process busy in Python, not spinning
        sum(range(1000))
    harness.spin_for(0.2)
    stamps = np.array([stamp_nanoseconds(state) for state in states[before - 1:]])
    # The loop sampled while the node's process was busy, and every sample it
    # took reached joint_states, one JointState each, in order.
    during = stamps[(stamps > stall_ns) & (stamps < stall_ns + 300_000_000)]
    assert len(during) > 100
    assert np.all(np.diff(stamps) > 0) and np.all((stamps - stamps[0]) % PERIOD_NS == 0)
    assert plant.loop.process.ring.lost == 0


def test_the_watchdog_and_the_emergency_stop_hold_zero_volts_in_the_child(harness):
    make_plant(harness, command_timeout=0.3, slew_rate=1e6)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    states, command = connect(harness)
    command.publish(Float64(data=6000.0))
    wait_for_effort(harness, states, 6000.0)
    wait_for_effort(harness, states, 0.0, timeout=2.0)
    efforts = [state.effort[0] for state in states]
    on = next(index for index, effort in enumerate(efforts) if effort > 0.0)
    off = efforts.index(0.0, on)
    # taken at the time of the sample before, tripped at the first sample 0.3 s after it
    commanded_at = stamp_nanoseconds(states[on - 1])
    assert stamp_nanoseconds(states[off - 1]) - commanded_at < 300_000_000 + 1000
    assert stamp_nanoseconds(states[off]) - commanded_at > 300_000_000 - 1000
    wait_for_diagnostics(harness, diagnostics, lambda status, values: (
        values.get('watchdog trips') == '1' and status.level == status.WARN))
    Commander(harness, command, 6000.0)
    wait_for_effort(harness, states, 6000.0)
    emergency_stop(harness, True)
    wait_for_effort(harness, states, 0.0)
    stopped = len(states)
    harness.spin_for(0.3)
    assert {state.effort[0] for state in states[stopped:]} == {0.0}


def test_strain_goals_are_tracked_by_the_childs_controller(harness):
    values = {**VISCOUS, 'control_mode': 'strain'}
    plant = make_plant(harness, **values)
    states = harness.record(JointState, 'joint_states')
    Republisher(harness, Float64, 'strain_setpoint', Float64(data=0.03))
    harness.spin_until(lambda: len(states) > 1500, 20.0)
    assert np.array([s.position[0] for s in states[-200:]]) / REST_LENGTH == pytest.approx(
        0.03, rel=0.02)
    assert plant.loop.control.status(0, plant.loop.time)['setpoint'] == 0.03


def test_a_parameter_change_and_a_reset_reach_the_childs_backend(harness, logged):
    plant = make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    harness.spin_until(lambda: plant.active and states, 10.0)
    assert plant.set_parameters([Parameter('width', value=0.03)])[0].successful
    changed = [text for text in logged.texts('plant', 'INFO') if 'parameters changed' in text]
    assert changed == ['parameters changed: width (reset: hasel)']
    client = harness.node.create_client(Trigger, '/plant/reset')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    harness.spin_until(future.done, 5.0)
    assert future.result().success and 'at rest at t = ' in future.result().message


def test_several_joints_are_one_joint_state_per_sample(harness):
    make_plant(harness, joints=['a', 'b', 'c'])
    states = harness.record(JointState, 'joint_states')
    publisher = harness.node.create_publisher(Float64MultiArray, 'voltage_commands', 10)
    harness.spin_until(lambda: publisher.get_subscription_count() and states, 10.0)
    republish = Republisher(harness, Float64MultiArray, 'voltage_commands')
    republish.message = Float64MultiArray(data=[1000.0, 2000.0, 3000.0])
    harness.spin_until(lambda: states and list(states[-1].effort) == [1000.0, 2000.0, 3000.0],
                       5.0)
    assert list(states[-1].name) == ['a', 'b', 'c']


def test_the_loop_process_killed_is_an_error_and_an_inactive_plant(harness, logged):
    plant = make_plant(harness)
    states, command = connect(harness)
    Commander(harness, command, 3000.0)
    wait_for_effort(harness, states, 3000.0)
    child = plant.loop.process.process
    os.kill(child.pid, signal.SIGKILL)
    harness.spin_until(lambda: not plant.active and plant._state_machine.current_state[1]
                       == 'inactive', 5.0)
    errors = logged.texts('plant', 'ERROR')
    assert any('plant loop process ended' in text for text in errors), errors
    assert plant.trigger_activate() == TransitionCallbackReturn.FAILURE
    assert plant.loop.fault.startswith('the plant loop process ended')
    assert plant.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
    assert plant.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert plant.trigger_activate() == TransitionCallbackReturn.SUCCESS
    count = len(states)
    harness.spin_until(lambda: len(states) > count + 100 and states[-1].effort[0] == 3000.0,
                       10.0)
    assert child.pid not in _children()


def test_a_device_whose_loop_process_is_killed_gets_0_volts_from_its_own_watchdog(
        emulator, harness, logged):  # noqa: F811
    device = emulator('--watchdog', '0.25')
    plant = serial_plant(harness, device.link, loop_process=True)
    assert plant.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert plant.trigger_activate() == TransitionCallbackReturn.SUCCESS
    Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10), 6000.0)
    harness.spin_until(lambda: 6000.0 in voltages(device), 15.0)
    os.kill(plant.loop.process.process.pid, signal.SIGKILL)
    harness.spin_until(lambda: voltages(device)[-1] == 0.0 and not armed(device), 15.0)
    assert [t for t, name, _ in device.entries() if name == 'watchdog']
    harness.spin_until(lambda: plant._state_machine.current_state[1] == 'inactive', 5.0)
    assert any('plant loop process ended' in text for text in logged.texts('plant', 'ERROR'))


def test_simulated_time_and_self_sensing_are_refused_with_the_reason(harness):
    with pytest.raises(ParameterError, match='loop_process: true samples on the steady clock'):
        make_plant(harness, simulated_time=True)
    plant = make_plant(harness, autostart=False, series_resistance=1e6)
    assert plant.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert plant.trigger_activate() == TransitionCallbackReturn.FAILURE


@pytest.mark.parametrize('signum', [signal.SIGKILL, signal.SIGINT])
def test_the_plant_process_ended_leaves_no_process_and_no_segment(install_tree, processes,
                                                                  signum):
    plant = subprocess.Popen(
        [str(install_tree / 'lib' / 'hasel_ros' / 'plant'), '--ros-args', '-p',
         'loop_process:=true', '-p', 'command_timeout:=0.2'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    processes.append(plant)
    deadline = time.monotonic() + 30.0
    child = None
    while child is None and time.monotonic() < deadline:
        time.sleep(0.1)
        children = _children_of(plant.pid)
        child = children[0] if children else None
    assert child is not None, 'no loop process started'
    while len(_segments_of(child)) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    segments = _segments_of(child)
    assert len(segments) == 2, 'the loop process maps no ring and command box'
    time.sleep(0.5)
    plant.send_signal(signum)
    output, _ = plant.communicate(timeout=20)
    if signum == signal.SIGINT:
        assert plant.returncode == 0 and 'leaked' not in output, output
    deadline = time.monotonic() + 10.0
    while _running(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _running(child)
    time.sleep(0.5)                     # the resource tracker removes the segments
    assert [name for name in segments if Path('/dev/shm', name).exists()] == []


def _children_of(pid):
    children = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != 'Z':
            children.append(int(stat.parent.name))
    return [child for child in children if 'resource_tracker' not in _command(child)]


def _command(pid):
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().decode(errors='replace')
    except OSError:
        return ''


def _segments_of(pid):
    try:
        maps = Path(f'/proc/{pid}/maps').read_text()
    except OSError:
        return []
    return sorted({line.split('/dev/shm/')[1].split()[0] for line in maps.splitlines()
                   if '/dev/shm/psm_' in line})
