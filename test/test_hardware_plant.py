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

"""The plant as a managed node on the serial backend, against the emulator on a pty."""

import math
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from emulator_process import running
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Bool, Float64
from test_plant_node import Commander

from hasel_ros.model.prediction import predict
from hasel_ros.nodes.emergency_stop import QOS as EMERGENCY_STOP_QOS
from hasel_ros.nodes.observer import ObserverNode
from hasel_ros.nodes.plant import PlantNode
from hasel_ros.testing.probe import latest_status

SUCCESS = TransitionCallbackReturn.SUCCESS


@pytest.fixture
def emulator(tmp_path):
    """Start emulators (1 kHz samples unless told otherwise) in the test's directory."""
    starter = running(tmp_path)
    start = next(starter)

    def start_at_1khz(*options, **kwargs):
        return start('--rate', '1000', *options, **kwargs)
    yield start_at_1khz
    next(starter, None)


def serial_plant(harness, device, **overrides):
    parameters = [Parameter('backend', value='serial'), Parameter('device', value=str(device))]
    parameters += [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(PlantNode(context=harness.context, parameter_overrides=parameters))


def voltages(device):
    """Return the output voltages the device logged, V, in order."""
    return [value for _, name, value in device.entries() if name == 'voltage']


def armed(device):
    """Whether the device's log ends armed."""
    states = [value for _, name, value in device.entries() if name == 'armed']
    return bool(states and states[-1])


def test_starts_disarmed_and_arms_only_when_activated(emulator, harness):
    device = emulator()
    plant = serial_plant(harness, device.link)
    states = harness.record(JointState, 'joint_states')
    command = harness.node.create_publisher(Float64, 'voltage_command', 10)
    Commander(harness, command, 6000.0)
    harness.spin_for(1.0)
    assert states == [] and not armed(device) and set(voltages(device)) <= {0.0}
    change = harness.node.create_client(ChangeState, '/plant/change_state')
    get = harness.node.create_client(GetState, '/plant/get_state')
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        assert change.wait_for_service(timeout_sec=5.0)
        future = change.call_async(ChangeState.Request(
            transition=Transition(id=transition)))
        harness.spin_until(future.done, 10.0)
        assert future.result().success
    future = get.call_async(GetState.Request())
    harness.spin_until(future.done, 5.0)
    assert future.result().current_state.label == 'active'
    # effort is the amplifier's monitored voltage: it ramps at the device's slew.
    harness.spin_until(lambda: states and states[-1].effort[0] == pytest.approx(6000.0), 10.0)
    harness.spin_until(lambda: armed(device) and 6000.0 in voltages(device), 15.0)
    assert plant.trigger_deactivate() == SUCCESS
    harness.spin_until(lambda: not armed(device) and voltages(device)[-1] == 0.0, 15.0)


def test_monitored_voltage_and_current_are_published(emulator, harness):
    device = emulator()
    plant = serial_plant(harness, device.link)
    monitor = harness.record(BatteryState, 'amplifier_monitor')
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10), 3000.0)
    harness.spin_until(lambda: monitor and monitor[-1].voltage == pytest.approx(3000.0), 10.0)
    assert math.isfinite(monitor[-1].current) and monitor[-1].header.stamp.sec > 0


def test_a_square_wave_through_the_bridge_times_like_the_model(emulator, harness, viscous):
    from hasel_ros.nodes.command import CommandNode
    device = emulator()
    plant = serial_plant(harness, device.link)
    harness.add(ObserverNode(context=harness.context))
    rises = harness.record(Float64, 'rise_time')
    falls = harness.record(Float64, 'fall_time')
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    harness.add(CommandNode(context=harness.context, parameter_overrides=[
        Parameter('frequency', value=0.25), Parameter('cycles', value=1)]))
    harness.spin_until(lambda: rises and falls, 30.0)
    model = predict(viscous)
    assert rises[0].data == pytest.approx(model.t_rise, rel=0.02)
    assert falls[0].data == pytest.approx(model.t_fall, rel=0.02)
    assert max(abs(v) for v in voltages(device)) == 6000.0


@pytest.mark.parametrize('fault, cause', [
    ('trip', 'amplifier trip'), ('dropout', 'sensor dropout'),
    ('disconnect', 'serial error or disconnect'), ('monitor', 'monitored voltage'),
    ('garble', 'garbage')])
def test_a_fault_is_zero_volts_error_and_needs_a_re_arm(emulator, harness, fault, cause):
    device = emulator('--fault', f'{fault}@3+1')
    plant = serial_plant(harness, device.link)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10), 3000.0)

    def reported():
        """Return whether the actuator's diagnostics are ERROR naming the cause."""
        status, _ = latest_status(arrays, 'actuator')
        return status is not None and status.level == status.ERROR and cause in status.message
    harness.spin_until(reported, 20.0)
    harness.spin_until(lambda: voltages(device)[-1] == 0.0 and not armed(device), 15.0)
    assert 3000.0 in voltages(device)
    harness.spin_for(0.5)                           # it stays at 0 V, not re-armed by itself
    assert voltages(device)[-1] == 0.0

    def re_armed():
        """Activate again until the fault has cleared and 3000 V are back."""
        if not plant.active:
            plant.trigger_activate()
        return plant.active and voltages(device)[-1] == 3000.0 and armed(device)
    harness.spin_until(re_armed, 30.0)


def test_refused_commands_never_reach_the_device(emulator, harness):
    device = emulator('--max-voltage', '8000')
    plant = serial_plant(harness, device.link, max_voltage=5000.0, voltage_limit=9000.0)
    command = harness.node.create_publisher(Float64, 'voltage_command', 10)
    commander = Commander(harness, command, 4000.0)
    assert plant.trigger_configure() == SUCCESS
    harness.spin_for(0.5)                           # configured, not armed: nothing goes out
    assert set(voltages(device)) <= {0.0}
    assert plant.trigger_activate() == SUCCESS
    harness.spin_until(lambda: 4000.0 in voltages(device), 15.0)
    for bad in (math.nan, math.inf, 1e12, -1e12):
        commander.volts = bad
        harness.spin_for(0.2)
    harness.spin_until(lambda: -5000.0 in voltages(device), 15.0)
    assert max(abs(v) for v in voltages(device)) == 5000.0
    assert all(math.isfinite(v) for v in voltages(device))


def test_max_voltage_above_the_device_limit_is_refused(emulator, harness):
    device = emulator('--max-voltage', '5000')
    plant = serial_plant(harness, device.link)          # max_voltage 10 kV by default
    assert plant.trigger_configure() != SUCCESS
    plant = serial_plant(harness, device.link, max_voltage=5000.0, joint_name='second')
    assert plant.trigger_configure() == SUCCESS
    [result] = plant.set_parameters([Parameter('max_voltage', value=6000.0)])
    assert not result.successful and '5000' in result.reason


def armed_at_3000_volts(harness, device):
    """Return a plant on ``device``, configured, active and commanded to 3000 V."""
    plant = serial_plant(harness, device.link)
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10), 3000.0)
    harness.spin_until(lambda: 3000.0 in voltages(device), 15.0)
    return plant


def test_emergency_stop_disarms_and_re_arming_needs_release_and_activate(emulator, harness):
    device = emulator()
    plant = armed_at_3000_volts(harness, device)
    latch = harness.node.create_publisher(Bool, '/emergency_stop', EMERGENCY_STOP_QOS)
    latch.publish(Bool(data=True))
    harness.spin_until(lambda: voltages(device)[-1] == 0.0 and not armed(device), 10.0)
    harness.spin_until(lambda: not plant.active, 5.0)
    assert plant.trigger_activate() != SUCCESS       # refused while latched
    latch.publish(Bool(data=False))
    harness.spin_for(0.5)
    assert voltages(device)[-1] == 0.0 and not armed(device)
    assert plant.trigger_activate() == SUCCESS
    harness.spin_until(lambda: voltages(device)[-1] == 3000.0, 15.0)


def test_a_limit_change_on_hardware_disarms(emulator, harness):
    device = emulator()
    plant = armed_at_3000_volts(harness, device)
    assert plant.set_parameters([Parameter('max_voltage', value=4000.0)])[0].successful
    harness.spin_until(lambda: voltages(device)[-1] == 0.0 and not armed(device), 15.0)


def plant_process(install_tree, device):
    return subprocess.Popen(
        [str(install_tree / 'lib' / 'hasel_ros' / 'plant'), '--ros-args', '-p',
         'backend:=serial', '-p', f'device:={device}'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def call(harness, client, request, timeout=3.0):
    """Return the service's response, or None if none came within ``timeout`` s."""
    if not client.wait_for_service(timeout_sec=timeout):
        return None
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        harness.executor.spin_once(timeout_sec=0.01)
    if not future.done():
        client.remove_pending_request(future)   # lost while discovery was incomplete
        return None
    return future.result()


def activate_remotely(harness, process):
    """Configure and activate /plant over its lifecycle services, retrying lost calls."""
    get = harness.node.create_client(GetState, '/plant/get_state')
    change = harness.node.create_client(ChangeState, '/plant/change_state')
    deadline = time.monotonic() + 30.0
    label = 'never answered'
    while time.monotonic() < deadline:
        harness.spin_for(0.1)
        if process.poll() is not None:
            pytest.fail(f'the plant exited: {process.communicate()[0]}')
        state = call(harness, get, GetState.Request())
        if state is None:
            continue
        label = state.current_state.label
        if label == 'active':
            return
        transition = (Transition.TRANSITION_CONFIGURE
                      if state.current_state.label == 'unconfigured'
                      else Transition.TRANSITION_ACTIVATE)
        call(harness, change, ChangeState.Request(transition=Transition(id=transition)))
    process.kill()
    pytest.fail(f'the plant did not become active (last state: {label}); its log:\n'
                f'{process.communicate(timeout=10)[0][-3000:]}')


@pytest.mark.parametrize('signum', [signal.SIGKILL, signal.SIGINT, signal.SIGTERM])
def test_the_device_ends_at_zero_volts_however_the_bridge_ends(emulator, harness,
                                                               install_tree, signum):
    device = emulator('--watchdog', '0.25')
    process = plant_process(install_tree, device.link)
    try:
        activate_remotely(harness, process)
        Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10),
                  6000.0)
        harness.spin_until(lambda: 6000.0 in voltages(device), 15.0)
        process.send_signal(signum)
        output, _ = process.communicate(timeout=20)
    finally:
        process.kill()
    harness.spin_until(lambda: voltages(device)[-1] == 0.0 and not armed(device), 15.0)
    watchdog = [t for t, name, _ in device.entries() if name == 'watchdog']
    if signum == signal.SIGKILL:
        assert watchdog, 'only the device watchdog can stop a killed bridge'
    else:
        assert process.returncode == 0, output
        assert not watchdog, 'the bridge itself went to 0 V before it exited'


def test_a_third_party_backend_is_found_and_used(harness, tmp_path, monkeypatch):
    from importlib import metadata
    info = tmp_path / 'hasel_example_backends-1.0.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: hasel-example-backends\n'
                                   'Version: 1.0\n')
    (info / 'entry_points.txt').write_text('[hasel_ros.backends]\n'
                                           'spring = example_backend:SpringBackend\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(__import__('pathlib').Path(__file__).parent))
    assert 'spring' in {point.name for point in metadata.entry_points(
        group='hasel_ros.backends')}
    plant = harness.add(PlantNode(context=harness.context, parameter_overrides=[
        Parameter('backend', value='spring')]))
    states = harness.record(JointState, 'joint_states')
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10), 2000.0)
    harness.spin_until(lambda: states and states[-1].effort[0] == 2000.0, 10.0)
    assert states[-1].position[0] == pytest.approx(1e-11 * 2000.0 ** 2)
    assert sys.modules['example_backend'].SpringBackend is not None


def stamps_ns(states):
    """Return the stamps of ``states`` (JointState), ns."""
    return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in states]


def received_rate(harness, states, seconds=2.0):
    """Return how many ``states`` arrive per second of real time over ``seconds``, Hz."""
    before = len(states)
    harness.spin_for(seconds)
    return (len(states) - before) / seconds


def test_inactive_it_publishes_the_device_at_its_rate_at_0_volts_also_after_a_trip(emulator,
                                                                                   harness):
    device = emulator()                 # 1 kHz; the plant at 200 Hz takes a fresh one each time
    plant = serial_plant(harness, device.link, command_timeout=0.2, sample_rate=200.0)
    states = harness.record(JointState, 'joint_states')
    assert plant.trigger_configure() == SUCCESS
    harness.spin_until(lambda: len(states) > 100, 15.0)     # configured, inactive
    # About its rate: a busy machine misses some of the sampler's deadlines.
    assert 100.0 < received_rate(harness, states) < 250.0
    assert {m.effort[0] for m in states} == {0.0} and not armed(device)
    assert set(voltages(device)) <= {0.0}
    assert plant.trigger_activate() == SUCCESS
    commander = Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10),
                          3000.0)
    harness.spin_until(lambda: states[-1].effort[0] == pytest.approx(3000.0), 10.0)
    commander.volts = None                          # silence: the watchdog trips
    harness.spin_until(lambda: not plant.active, 10.0)
    harness.spin_until(lambda: voltages(device)[-1] == 0.0 and not armed(device), 10.0)
    tripped = len(voltages(device))
    harness.spin_for(0.2)                           # the samples before the trip, in flight
    since = len(states)
    assert 100.0 < received_rate(harness, states) < 250.0
    assert {m.effort[0] for m in states[since:]} == {0.0}
    assert stamps_ns(states) == sorted(stamps_ns(states))
    assert len(voltages(device)) == tripped and not armed(device)   # nothing written since


def test_activate_after_the_device_died_is_one_error_naming_the_cause(emulator, harness,
                                                                   logged):
    device = emulator()
    plant = serial_plant(harness, device.link)
    states = harness.record(JointState, 'joint_states')
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    assert plant.trigger_configure() == SUCCESS
    harness.spin_until(lambda: len(states) > 100, 15.0)
    device.process.kill()
    device.process.wait(timeout=10)

    def reading_fails():
        """Return whether the actuator's diagnostics WARN that reading the device fails."""
        status, _ = latest_status(arrays, 'actuator')
        return status is not None and status.level == status.WARN and (
            'reading fails: serial error or disconnect' in status.message)
    harness.spin_until(reading_fails, 10.0)
    before = len(logged.texts('plant', 'ERROR'))
    assert plant.trigger_activate() != SUCCESS
    harness.spin_for(0.5)
    errors = logged.texts('plant', 'ERROR')[before:]
    assert len(errors) == 1, errors
    assert errors[0].startswith('activate failed, holding 0 V: serial error or disconnect')
    assert str(device.link) in errors[0] and 'Errno' in errors[0]
    assert not plant.active and plant.loop.backend is not None      # inactive, configured
