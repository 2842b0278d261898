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

"""The command node in-process: limits, finite signals, enable, parameters, stale feedback."""


from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import SetBool

from hasel_ros.config.node_settings import COMMAND, PLANT
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control import waveforms
from hasel_ros.model import geometry
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.nodes.command import CommandNode
from hasel_ros.nodes.emergency_stop import QOS as EMERGENCY_STOP_QOS
from hasel_ros.nodes.plant import PlantNode
from hasel_ros.testing.probe import latest_status

INERTIAL = load_parameters(preset_path('fig3_inertial'))
INERTIAL_PLANT = {name: value for name, value in INERTIAL.items() if name in PLANT}
INERTIAL_COMMAND = {name: value for name, value in INERTIAL.items() if name in COMMAND}
INERTIAL_REST_LENGTH = PouchStack.from_mapping(INERTIAL).rest_length


def make_command(harness, **overrides):
    parameters = [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(CommandNode(context=harness.context, parameter_overrides=parameters))


class Recorder:
    """The values published on voltage_command (V), in order."""

    def __init__(self, harness):
        self.values = []
        harness.node.create_subscription(Float64, 'voltage_command', self._take, 100)

    def _take(self, message):
        self.values.append(message.data)


def advance_clock(harness, node, times):
    """Publish each of ``times`` (s) on /clock and wait until ``node`` has taken it."""
    publisher = harness.node.create_publisher(Clock, '/clock', 10)
    for seconds in times:
        stamp = Time(nanoseconds=round(seconds * 1e9))
        publisher.publish(Clock(clock=stamp.to_msg()))
        harness.spin_until(lambda: node.get_clock().now().nanoseconds == stamp.nanoseconds, 5.0)


def test_square_wave_republishes_at_rate_on_the_node_clock(harness):
    rate, start = 20.0, 37.0
    command = make_command(harness, use_sim_time=True, publish_rate=rate, frequency=1.6,
                           amplitude=5000.0)
    recorder = Recorder(harness)
    advance_clock(harness, command, start + 0.005 * np.arange(201))
    ticks = round(1.0 * rate) + 1
    harness.spin_until(lambda: len(recorder.values) >= ticks, 5.0)
    harness.spin_for(0.2)
    signal = waveforms.Signal(waveform='square', amplitude=5000.0, frequency=1.6)
    expected = [signal.value(k / rate) for k in range(ticks)]
    assert recorder.values == expected
    assert {0.0, 5000.0, -5000.0} == set(expected)


def test_finite_signal_ends_at_zero_volts_and_says_so(harness):
    rate, start = 20.0, 37.0
    command = make_command(harness, use_sim_time=True, publish_rate=rate, frequency=1.6,
                           cycles=2, amplitude=3000.0)
    recorder = Recorder(harness)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    advance_clock(harness, command, start + 0.005 * np.arange(301))
    ticks = round(1.5 * rate) + 1
    harness.spin_until(lambda: len(recorder.values) >= ticks, 5.0)
    harness.spin_for(0.2)
    assert command.finished
    signal = waveforms.Signal(waveform='square', amplitude=3000.0, frequency=1.6, cycles=2)
    expected = [signal.value(k / rate) for k in range(ticks)]
    assert recorder.values == expected
    assert set(expected[:25]) == {3000.0, 0.0, -3000.0} and set(expected[25:]) == {0.0}

    def reported():
        """Return whether the diagnostics say the signal finished."""
        status, values = latest_status(arrays, 'signal')
        return status is not None and values.get('finished') == 'True'
    harness.spin_until(reported, 5.0)
    assert 'finished' in latest_status(arrays, 'signal')[0].message


def test_never_above_max_voltage(harness):
    make_command(harness, waveform='sine', amplitude=6000.0, offset=3000.0,
                 frequency=5.0, max_voltage=7000.0)
    recorder = Recorder(harness)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    harness.spin_until(lambda: len(recorder.values) > 120, 10.0)
    assert max(abs(v) for v in recorder.values) == 7000.0

    def clamped():
        """Return whether the diagnostics report clamped values."""
        status, values = latest_status(arrays, 'signal')
        return status is not None and int(values.get('clamped values', 0)) > 0
    harness.spin_until(clamped, 5.0)
    assert latest_status(arrays, 'signal')[0].level == latest_status(arrays, 'signal')[0].WARN


def test_disable_means_zero_volts(harness):
    make_command(harness, waveform='constant', amplitude=2000.0)
    recorder = Recorder(harness)
    client = harness.node.create_client(SetBool, '/command/enable')
    harness.spin_until(lambda: recorder.values and recorder.values[-1] == 2000.0, 10.0)
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(SetBool.Request(data=False))
    harness.spin_until(future.done, 5.0)
    count = len(recorder.values)
    harness.spin_until(lambda: len(recorder.values) > count + 20, 5.0)
    assert set(recorder.values[count:]) == {0.0}
    future = client.call_async(SetBool.Request(data=True))
    harness.spin_until(future.done, 5.0)
    harness.spin_until(lambda: recorder.values[-1] == 2000.0, 5.0)


@pytest.mark.parametrize('name, value', [
    ('waveform', 'sawtooth'), ('frequency', -1.0), ('frequency', 0.0), ('duty_cycle', 1.5),
    ('amplitude', 20000.0),
    ('mode', 'servo'), ('strain_setpoint', 0.5)])
def test_bad_parameters_keep_the_previous_signal(harness, name, value):
    command = make_command(harness)
    before = {p.name: p.value for p in command.get_parameters(['waveform', 'frequency'])}
    [result] = command.set_parameters([Parameter(name, value=value)])
    assert not result.successful and result.reason
    after = {p.name: p.value for p in command.get_parameters(['waveform', 'frequency'])}
    assert after == before


def test_unreadable_sequence_file_is_refused_but_a_good_one_plays(harness, tmp_path):
    command = make_command(harness, waveform='sequence', sequence_points=[0.0, 1000.0, 0.5, 0.0],
                           frequency=1.0, amplitude=2000.0)
    bad = tmp_path / 'bad.csv'
    bad.write_text('time,voltage\n0.0,abc\n')
    for path in (bad, tmp_path / 'absent.csv'):
        result = command.set_parameters_atomically([
            Parameter('sequence_points', Parameter.Type.DOUBLE_ARRAY, []),
            Parameter('sequence_file', value=str(path))])
        assert not result.successful and path.name in result.reason
    recorder = Recorder(harness)
    harness.spin_until(lambda: len(recorder.values) > 110, 10.0)
    assert set(recorder.values) == {0.0, 1000.0}


def make_strain_plant(harness, **overrides):
    """Return an inertial Fig. 3 plant, control_mode strain, on simulated time at real pace."""
    values = {**INERTIAL_PLANT, 'control_mode': 'strain', 'simulated_time': True,
              'time_scale': 1.0, **overrides}
    return harness.add(PlantNode(context=harness.context, parameter_overrides=[
        Parameter(name, value=value) for name, value in values.items()]))


def plant_strains(states):
    """Return the strain of each recorded joint_states sample of the one joint."""
    return np.array([state.position[0] / INERTIAL_REST_LENGTH for state in states])


def test_closed_loop_steps_the_plants_controller(harness):
    # The setpoint reaches the command node as its parameter, which the plant
    # does not have: only the command node's joint_commands can move the plant.
    plant = make_strain_plant(harness)
    states = harness.record(JointState, 'joint_states')
    goals = harness.record(JointState, 'joint_commands')
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    voltages = Recorder(harness)
    command = make_command(harness, **INERTIAL_COMMAND, mode='closed_loop',
                           strain_setpoint=0.03)
    harness.spin_until(lambda: len(states) > 1000, 20.0)
    assert plant_strains(states[-200:]) == pytest.approx(0.03, rel=0.02)
    assert goals[-1].name == ['hasel']
    assert goals[-1].position[0] == pytest.approx(0.03 * INERTIAL_REST_LENGTH)
    assert plant.loop.control.goals[0].setpoint == pytest.approx(0.03)
    assert command.set_parameters([Parameter('strain_setpoint', value=0.02)])[0].successful
    sent = len(states)
    harness.spin_until(lambda: len(states) > sent + 800, 20.0)
    assert plant_strains(states[-200:]) == pytest.approx(0.02, rel=0.02)

    def told():
        """Return whether the command's diagnostics name the plant's controller, OK."""
        status, values = latest_status(arrays, 'signal')
        return (status is not None and status.level == status.OK
                and values.get("plant's control_mode") == 'strain')
    harness.spin_until(told, 5.0)
    assert not voltages.values                  # the plant's controller makes the voltage


def test_closed_loop_says_once_when_the_plant_has_no_controller(harness, logged):
    plant = make_strain_plant(harness, control_mode='voltage')
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    make_command(harness, **INERTIAL_COMMAND, mode='closed_loop', strain_setpoint=0.03)

    def level_of(level, mode):
        def reported():
            """Return whether the command's diagnostics report the plant's control_mode."""
            status, values = latest_status(arrays, 'signal')
            return (status is not None and status.level == level
                    and values.get("plant's control_mode") == mode)
        return reported
    harness.spin_until(level_of(DiagnosticStatus.ERROR, 'voltage'), 10.0)
    assert 'control_mode voltage' in latest_status(arrays, 'signal')[0].message
    harness.spin_for(2.5)                       # more looks at the plant: no more lines
    errors = [text for text in logged.texts('command', 'ERROR') if 'control_mode' in text]
    assert len(errors) == 1 and '/plant runs control_mode voltage' in errors[0]
    assert plant.set_parameters([Parameter('control_mode', value='strain')])[0].successful
    harness.spin_until(level_of(DiagnosticStatus.OK, 'strain'), 10.0)
    assert any('strain controller of /plant' in text for text in logged.texts('command', 'INFO'))


def test_closed_loop_without_a_plant_warns(harness):
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    make_command(harness, mode='closed_loop', strain_setpoint=0.03)

    def warned():
        """Return whether the command's diagnostics warn that no plant listens."""
        status, _ = latest_status(arrays, 'signal')
        return (status is not None and status.level == status.WARN
                and 'no plant subscribes to joint_commands' in status.message)
    harness.spin_until(warned, 10.0)


def test_closed_loop_sends_zero_while_disabled(harness):
    goals = harness.record(JointState, 'joint_commands')
    command = make_command(harness, mode='closed_loop', strain_setpoint=0.03)
    harness.spin_until(lambda: len(goals) > 5, 10.0)
    assert goals[-1].position[0] > 0.0
    client = harness.node.create_client(SetBool, 'command/enable')
    assert call(harness, client, False).success
    assert goals[-1].position[0] == 0.0             # at once, not at the next tick
    sent = len(goals)
    harness.spin_until(lambda: len(goals) > sent + 5, 10.0)
    assert {goal.position[0] for goal in goals[sent:]} == {0.0}
    refused = Float64(data=0.9 * geometry.MAX_STRAIN)   # beyond the equilibrium at 10 kV
    harness.node.create_publisher(Float64, 'strain_setpoint', 10).publish(refused)
    harness.spin_for(0.2)
    assert command._joints[0].setpoint == 0.03
    result = command.set_parameters([Parameter('strain_setpoint', value=refused.data)])[0]
    assert not result.successful and 'beyond' in result.reason
    assert command.get_parameter('strain_setpoint').value == 0.03


def call(harness, client, data):
    """Call ~/enable with ``data`` and return the response."""
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(SetBool.Request(data=data))
    harness.spin_until(future.done, 5.0)
    return future.result()


def latch_emergency_stop(harness, stop, publisher=None):
    """Publish /emergency_stop ``stop`` (latched); return the publisher."""
    publisher = publisher or harness.node.create_publisher(Bool, '/emergency_stop',
                                                           EMERGENCY_STOP_QOS)
    publisher.publish(Bool(data=stop))
    return publisher


@pytest.mark.parametrize('stop', ['disable', 'emergency stop', 'shutdown'])
def test_every_stop_publishes_zero_volts_at_once_with_a_slew_limit(harness, stop):
    recorder = Recorder(harness)
    command = make_command(harness, waveform='constant', amplitude=6000.0, slew_rate=60000.0)
    harness.spin_until(lambda: recorder.values and recorder.values[-1] == 6000.0, 10.0)
    assert 0.0 < sorted(set(recorder.values))[1] < 6000.0   # it did ramp up
    if stop == 'disable':
        call(harness, harness.node.create_client(SetBool, '/command/enable'), False)
    elif stop == 'emergency stop':
        latch_emergency_stop(harness, True)
    else:
        command.stop()
    harness.spin_until(lambda: recorder.values[-1] == 0.0, 5.0)
    stopped = recorder.values.index(0.0, recorder.values.index(6000.0))
    assert recorder.values[stopped - 1] == 6000.0        # 6000 V -> 0 V, no ramp down
    if stop != 'shutdown':
        harness.spin_until(lambda: len(recorder.values) > stopped + 20, 5.0)
        assert set(recorder.values[stopped:]) == {0.0}


def test_emergency_stop_disables_until_enabled_after_release(harness):
    make_command(harness, waveform='constant', amplitude=2000.0)
    recorder = Recorder(harness)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    client = harness.node.create_client(SetBool, '/command/enable')
    harness.spin_until(lambda: recorder.values and recorder.values[-1] == 2000.0, 10.0)
    latch = latch_emergency_stop(harness, True)
    harness.spin_until(lambda: recorder.values[-1] == 0.0, 5.0)
    refused = call(harness, client, True)
    assert not refused.success and 'emergency stop' in refused.message

    def reported():
        """Return whether the diagnostics show the latched emergency stop as ERROR."""
        status, values = latest_status(arrays, 'signal')
        return (status is not None and status.level == status.ERROR
                and values.get('emergency stop') == 'True'
                and values.get('refused enable requests') == '1')
    harness.spin_until(reported, 5.0)
    latch_emergency_stop(harness, False, latch)
    count = len(recorder.values)
    harness.spin_until(lambda: len(recorder.values) > count + 30, 5.0)
    assert set(recorder.values[count:]) == {0.0}          # released, but still disabled
    assert call(harness, client, True).success
    harness.spin_until(lambda: recorder.values[-1] == 2000.0, 5.0)


def test_a_late_command_node_gets_the_latched_emergency_stop(harness):
    latch_emergency_stop(harness, True)
    recorder = Recorder(harness)
    make_command(harness, waveform='constant', amplitude=2000.0)
    harness.spin_until(lambda: len(recorder.values) > 50, 10.0)
    assert set(recorder.values) == {0.0}


def test_limits_cannot_be_raised_at_runtime(harness):
    command = make_command(harness, voltage_limit=7000.0, max_voltage=7000.0,
                           amplitude=5000.0)
    for name, value in (('max_voltage', 50000.0), ('max_voltage', 7000.5),
                        ('voltage_limit', 9000.0), ('command_timeout', 0.0),
                        ('command_timeout', 1.0)):
        [result] = command.set_parameters([Parameter(name, value=value)])
        assert not result.successful, (name, value)
    values = {p.name: p.value for p in command.get_parameters(
        ['max_voltage', 'voltage_limit', 'command_timeout'])}
    assert values == {'max_voltage': 7000.0, 'voltage_limit': 7000.0, 'command_timeout': 0.5}
    assert command.set_parameters([Parameter('max_voltage', value=6000.0)])[0].successful


@pytest.mark.parametrize('overrides', [
    {'voltage_limit': 20000.0}, {'max_voltage': 12000.0},
    {'voltage_limit': 5000.0, 'max_voltage': 6000.0, 'amplitude': 4000.0},
    {'command_timeout': 0.0}, {'command_timeout': 3600.0},
    {'command_timeout': 0.015},                     # under 2 publish periods at 100 Hz
])
def test_unsafe_limits_refuse_to_start(harness, overrides):
    with pytest.raises((ParameterError, InvalidParameterValueException)):
        make_command(harness, **overrides)


def test_waiting_for_the_clock_is_a_warning(harness):
    make_command(harness, use_sim_time=True)
    recorder = Recorder(harness)
    arrays = harness.record(DiagnosticArray, '/diagnostics')

    def warned():
        """Return whether the diagnostics say the node waits for /clock."""
        status, _ = latest_status(arrays, 'signal')
        return status is not None and status.level == status.WARN and (
            'waiting for /clock' in status.message)
    harness.spin_until(warned, 10.0)
    assert recorder.values == []


def test_a_parameter_change_builds_the_joints_once(harness, monkeypatch):
    command = make_command(harness, joints=['a', 'b'])
    built = []
    original = PouchStack.from_mapping
    monkeypatch.setattr(PouchStack, 'from_mapping',
                        classmethod(lambda cls, values: built.append(values['joint_name'])
                                    or original(values)))
    assert command.set_parameters([Parameter('a.amplitude', value=5000.0)])[0].successful
    assert built == ['a', 'b']                  # validated once, and that build taken
    assert command._joints[0].values['amplitude'] == 5000.0
