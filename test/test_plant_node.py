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

"""The plant node in-process: safety layer, watchdog, parameters, reset, determinism."""

import functools
import math
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from hasel_ros.model.actuator import ParameterError
from hasel_ros.model.simulator import ActuatorSimulator
from hasel_ros.nodes import plant as plant_module
from hasel_ros.nodes.emergency_stop import QOS as EMERGENCY_STOP_QOS
from hasel_ros.nodes.plant import BATCH_TIMEOUT_SHARE, PlantNode
from hasel_ros.testing.probe import latest_status, status_in


def stamp_nanoseconds(state):
    return Time.from_msg(state.header.stamp).nanoseconds


def connect(harness):
    """Record joint_states and return (states, voltage_command publisher), once matched."""
    states = harness.record(JointState, 'joint_states')
    command = harness.node.create_publisher(Float64, 'voltage_command', 10)
    harness.spin_until(lambda: command.get_subscription_count() > 0 and states, 10.0)
    return states, command


class Commander:
    """Republishes ``volts`` at 50 Hz from the harness, as a command node would."""

    def __init__(self, harness, publisher, volts=None):
        self.volts = volts
        self.instead = []               # values published once each, in place of volts
        self._publisher = publisher
        harness.node.create_timer(0.02, self._tick)

    def _tick(self):
        if self.instead:
            self._publisher.publish(Float64(data=self.instead.pop(0)))
        elif self.volts is not None:
            self._publisher.publish(Float64(data=self.volts))


def emergency_stop(harness, stop):
    """Publish /emergency_stop ``stop`` (latched, as the contract says)."""
    publisher = harness.node.create_publisher(Bool, '/emergency_stop', EMERGENCY_STOP_QOS)
    publisher.publish(Bool(data=stop))
    return publisher


def make_plant(harness, **overrides):
    parameters = [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(PlantNode(context=harness.context, parameter_overrides=parameters))


def wait_for_effort(harness, states, volts, timeout=5.0):
    def effort_reached():
        """Return whether the plant applies the expected voltage."""
        return states and states[-1].effort[0] == volts
    harness.spin_until(effort_reached, timeout)


def wait_for_diagnostics(harness, diagnostics, check, timeout=5.0):
    def arrived():
        """Return whether a diagnostics message satisfies the check."""
        return any(check(*status_in(array, 'safety')) for array in diagnostics)
    harness.spin_until(arrived, timeout)


def test_a_new_joint_name_names_the_next_samples(harness):
    plant = make_plant(harness)
    states, _ = connect(harness)
    assert states[-1].name == ['hasel']
    assert plant.set_parameters([Parameter('joint_name', value='finger_2')])[0].successful
    before = len(states)
    harness.spin_until(lambda: len(states) > before + 50, 5.0)
    # samples published before the change may still be on their way
    assert {tuple(state.name) for state in states[before + 20:]} == {('finger_2',)}


def test_timing_reports_how_the_sampler_is_scheduled(harness):
    make_plant(harness)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')

    def timing():
        """Return the latest timing key-values ({} before the first)."""
        return latest_status(diagnostics, 'timing')[1]
    harness.spin_until(timing, 5.0)
    # the sampling thread's policy (doc/realtime.md); pytest runs time-shared
    assert timing()['mode'] == 'real time' and timing()['scheduling'].startswith('SCHED_OTHER')


def test_refuses_non_finite_commands_and_clamps_large_ones(harness):
    make_plant(harness, max_voltage=8000.0)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    states, command = connect(harness)
    commander = Commander(harness, command, 5000.0)
    wait_for_effort(harness, states, 5000.0)
    applied = len(states)
    # The plant takes only the latest command at each sample (KEEP_LAST 1): each
    # bad value goes out alone, 20 ms before and after the good ones.
    commander.instead = [math.nan, 5000.0, math.inf, 5000.0, -math.inf]
    wait_for_diagnostics(harness, diagnostics, lambda status, values: (
        values.get('refused commands') == '3' and status.level == status.WARN))
    refused = len(states)
    harness.spin_until(lambda: len(states) > refused + 10, 5.0)
    assert {state.effort[0] for state in states[applied - 1:]} == {5000.0}
    commander.volts = -9000.0
    wait_for_effort(harness, states, -8000.0)
    assert max(abs(state.effort[0]) for state in states) == 8000.0
    wait_for_diagnostics(harness, diagnostics, lambda status, values: (
        values.get('refused commands') == '3' and int(values.get('clamped commands', 0)) > 0))


def test_watchdog_brings_the_voltage_to_zero(harness):
    make_plant(harness, command_timeout=0.3)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    states, command = connect(harness)
    command.publish(Float64(data=6000.0))
    wait_for_effort(harness, states, 6000.0)
    wait_for_effort(harness, states, 0.0, timeout=2.0)
    efforts = [state.effort[0] for state in states]
    switched_on = efforts.index(6000.0)
    switched_off = efforts.index(0.0, switched_on)
    # The plant takes a command at the time of its latest sample and applies it
    # from the next one; the watchdog trips at the first sample command_timeout
    # or more later.  Sample times, not wall time: a stalled machine delays
    # samples but cannot move the trip.  Integer ns: a float of epoch seconds
    # resolves only 0.2 us.
    commanded_at = stamp_nanoseconds(states[switched_on - 1])
    timeout_ns, tolerance_ns = 300_000_000, 1000
    assert stamp_nanoseconds(states[switched_off - 1]) - commanded_at < timeout_ns + tolerance_ns
    assert stamp_nanoseconds(states[switched_off]) - commanded_at > timeout_ns - tolerance_ns
    wait_for_diagnostics(harness, diagnostics, lambda status, values: (
        values.get('watchdog trips') == '1' and status.level == status.WARN))


def test_rejected_parameters_keep_the_old_value(harness):
    plant = make_plant(harness)
    for name, value in (('load_mass', -1.0), ('load_mass', math.nan), ('load_mass', 'heavy'),
                        ('viscosity', 0.0), ('units_in_series', 0), ('sample_rate', 500.0),
                        ('series_resistance', -1.0), ('stiffness', math.inf),
                        ('current_limit', math.nan), ('leakage_resistance', -1e9)):
        [result] = plant.set_parameters([Parameter(name, value=value)])
        assert not result.successful
        assert name in result.reason or 'read-only' in result.reason
    assert plant.get_parameter('load_mass').value == 0.6
    assert plant.get_parameter('viscosity').value == 0.96
    assert plant.get_parameter('sample_rate').value == 1000.0
    assert plant.get_parameter('series_resistance').value == 0.0
    # a leak that, through the current limit, holds the pouch below its threshold
    assert plant.set_parameters([Parameter('current_limit', value=1e-6)])[0].successful
    [result] = plant.set_parameters([Parameter('leakage_resistance', value=1e8)])
    assert not result.successful and 'cannot move' in result.reason
    assert plant.get_parameter('leakage_resistance').value == 0.0
    [result] = plant.set_parameters([Parameter('max_voltage', value=6000)])
    assert result.successful
    assert plant.get_parameter('max_voltage').type_ == Parameter.Type.DOUBLE
    assert plant.get_parameter('max_voltage').value == 6000.0


def test_geometry_change_resets_load_change_does_not(harness, viscous):
    plant = make_plant(harness)
    states, command = connect(harness)
    Commander(harness, command, 6000.0)
    harness.spin_until(lambda: states and states[-1].position[0] > 5e-4, 5.0)
    # Samples published before a change may still be on their way: judge
    # 0.2 s of samples after it.
    before = len(states)
    assert plant.set_parameters([Parameter('load_mass', value=0.7)])[0].successful
    harness.spin_until(lambda: len(states) > before + 200, 5.0)
    assert min(state.position[0] for state in states[before:]) > 5e-4
    before = len(states)
    assert plant.set_parameters([Parameter('width', value=0.1)])[0].successful
    narrower = viscous.with_values(width=0.1, load_mass=0.7)

    @functools.lru_cache
    def rise_from_rest(interval_ns):
        """Return the stroke of ``narrower`` after ``interval_ns`` at 6 kV from rest, m."""
        return ActuatorSimulator(narrower).advance(interval_ns * 1e-9, 6000.0).stroke

    def restarted_from_rest():
        """Return whether a sample after the change rose from rest over its own interval."""
        # The reset comes at the model's time of the last sample before it, and
        # the next sample is taken one period later, or later still when the
        # sampler missed deadlines: the model advances over the gap.
        return any(math.isclose(state.position[0], rise_from_rest(
            stamp_nanoseconds(state) - stamp_nanoseconds(previous)), rel_tol=1e-3)
            for previous, state in zip(states[before - 1:], states[before:]))
    harness.spin_until(restarted_from_rest, 5.0)


def test_reset_service_puts_the_actuator_at_rest(harness):
    make_plant(harness)
    client = harness.node.create_client(Trigger, '/plant/reset')
    states, command = connect(harness)
    assert client.wait_for_service(timeout_sec=5.0)
    Commander(harness, command, 6000.0)
    harness.spin_until(lambda: states[-1].position[0] > 1e-3, 5.0)
    future = client.call_async(Trigger.Request())
    harness.spin_until(future.done, 5.0)
    assert future.result().success
    after = len(states)
    harness.spin_until(lambda: len(states) > after + 1, 5.0)
    assert states[after].position[0] < 1e-4


BATCH = int(2.0 * BATCH_TIMEOUT_SHARE * 1000)
"""Samples per batch of collect_simulated_run: command_timeout 2 s at 1 kHz, no time budget."""


def collect_simulated_run(harness, seed):
    """Drive a simulated-time plant by hand: same inputs, same batches."""
    plant = PlantNode(context=harness.context, parameter_overrides=[
        Parameter('simulated_time', value=True), Parameter('noise_stddev', value=2e-5),
        Parameter('seed', value=seed), Parameter('command_timeout', value=2.0),
        Parameter('autostart', value=False)])
    plant.trigger_configure()
    plant.trigger_activate()
    states, clock = [], []
    # Record without transport: the plant publishes serialized JointStates.
    plant._samples.joint_states.publish = lambda serialized: states.append(
        deserialize_message(serialized, JointState))
    plant._clock_publisher.publish = clock.append
    for batch in range(6):
        if batch >= 2:
            plant.loop.offer(serialize_message(Float64(data=6000.0)))
        plant._on_simulated_tick()
    plant.destroy_node()
    return states, clock


def test_simulated_time_is_deterministic_for_a_seed(harness, monkeypatch):
    # Batches bounded by the watchdog's share alone, not by real time.
    monkeypatch.setattr(plant_module, 'BATCH_BUDGET', 3600.0)
    first, clock = collect_simulated_run(harness, seed=3)
    second, _ = collect_simulated_run(harness, seed=3)
    other, _ = collect_simulated_run(harness, seed=4)
    assert len(first) == len(second) == 6 * BATCH
    assert [s.position for s in first] == [s.position for s in second]
    assert [s.header.stamp for s in first] == [s.header.stamp for s in second]
    assert [s.position for s in first] != [s.position for s in other]
    assert first[-1].position[0] > 1e-3 and first[2 * BATCH - 1].effort[0] == 0.0
    assert first[2 * BATCH].effort[0] == 6000.0
    # /clock after each batch: the time of the sample after it, which a command
    # computed on that clock applies from.
    assert [c.clock.sec * 10 ** 9 + c.clock.nanosec for c in clock] == [
        batch * BATCH * 10 ** 6 for batch in range(1, 7)]


def test_limits_cannot_be_raised_at_runtime(harness):
    plant = make_plant(harness, voltage_limit=7000.0, max_voltage=7000.0)
    for name, value in (('max_voltage', 50000.0), ('max_voltage', 7000.5),
                        ('max_voltage', 0.0), ('voltage_limit', 9000.0),
                        ('command_timeout', 0.0), ('command_timeout', 1.0)):
        [result] = plant.set_parameters([Parameter(name, value=value)])
        assert not result.successful, (name, value)
    assert plant.get_parameter('max_voltage').value == 7000.0
    assert plant.get_parameter('voltage_limit').value == 7000.0
    assert plant.get_parameter('command_timeout').value == 0.5
    states, command = connect(harness)
    commander = Commander(harness, command, 1e12)
    wait_for_effort(harness, states, 7000.0)
    assert plant.set_parameters([Parameter('max_voltage', value=3000.0)])[0].successful
    wait_for_effort(harness, states, 3000.0)
    commander.volts = -1e12
    wait_for_effort(harness, states, -3000.0)
    assert max(abs(state.effort[0]) for state in states) == 7000.0


@pytest.mark.parametrize('overrides', [
    {'voltage_limit': 20000.0}, {'max_voltage': 12000.0},
    {'voltage_limit': 5000.0, 'max_voltage': 6000.0},
    {'command_timeout': 0.0}, {'command_timeout': 3600.0},
    {'command_timeout': 0.0015},                      # under 2 sample periods at 1 kHz
])
def test_unsafe_limits_refuse_to_start(harness, overrides):
    with pytest.raises((ParameterError, InvalidParameterValueException)):
        make_plant(harness, **overrides)


def test_watchdog_gives_zero_volts_at_once_with_a_slew_limit(harness):
    make_plant(harness, command_timeout=0.2, slew_rate=1e6)
    states, command = connect(harness)
    commander = Commander(harness, command, 6000.0)
    wait_for_effort(harness, states, 6000.0)
    commander.volts = None
    wait_for_effort(harness, states, 0.0, timeout=3.0)
    efforts = [state.effort[0] for state in states]
    last_on = len(efforts) - 1 - efforts[::-1].index(6000.0)
    assert efforts[last_on + 1] == 0.0


def test_emergency_stop_holds_zero_volts_until_released(harness):
    make_plant(harness, slew_rate=1e6)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    states, command = connect(harness)
    Commander(harness, command, 6000.0)
    wait_for_effort(harness, states, 6000.0)
    latch = emergency_stop(harness, True)
    wait_for_effort(harness, states, 0.0)
    efforts = [state.effort[0] for state in states]
    stop = efforts.index(0.0, efforts.index(6000.0))
    assert efforts[stop - 1] == 6000.0                    # straight to 0 V, not slewed
    stopped = len(states)
    wait_for_diagnostics(harness, diagnostics, lambda status, values: (
        status.level == status.ERROR and values.get('emergency stop') == 'True'
        and int(values.get('refused commands', 0)) > 0))
    assert {state.effort[0] for state in states[stopped:]} == {0.0}
    latch.publish(Bool(data=False))
    wait_for_effort(harness, states, 6000.0)


def test_a_late_plant_gets_the_latched_emergency_stop(harness):
    emergency_stop(harness, True)
    make_plant(harness)
    states, command = connect(harness)
    Commander(harness, command, 6000.0)
    harness.spin_until(lambda: len(states) > 500, 10.0)
    assert {state.effort[0] for state in states} == {0.0}


def test_a_second_plant_for_the_same_joint_refuses_to_start(harness):
    first = make_plant(harness)
    states = harness.record(JointState, 'joint_states')
    harness.spin_until(lambda: len(states) > 10, 10.0)
    with pytest.raises(ParameterError, match="joint 'hasel' is already claimed on "
                                             '/joint_states by another plant on this machine'):
        PlantNode(context=harness.context, parameter_overrides=[])
    make_plant(harness, joint_name='other')          # another joint on the same topic is fine
    harness.executor.remove_node(first)
    first.destroy_node()
    make_plant(harness)                              # the joint's lock went with the first


def test_another_node_publishing_the_joint_refuses_a_plant(harness):
    """A node without the lock (not a plant) is heard while the plant settles."""
    intruder = harness.node.create_publisher(JointState, 'joint_states', 10)
    stop = threading.Event()

    def publish():
        while not stop.wait(0.01):
            intruder.publish(JointState(name=['hasel']))
    thread = threading.Thread(target=publish)
    thread.start()
    try:
        with pytest.raises(ParameterError, match="joint 'hasel' is already published on "
                                                 r'/joint_states \(publishers: .*/harness'):
            PlantNode(context=harness.context, parameter_overrides=[])
    finally:
        stop.set()
        thread.join()
    harness.node.destroy_publisher(intruder)
    make_plant(harness)                              # the refused plant left no lock


def test_another_publisher_of_the_joint_later_is_an_error(harness):
    make_plant(harness)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    states, _ = connect(harness)
    intruder = harness.node.create_publisher(JointState, 'joint_states', 10)
    harness.node.create_timer(0.01, lambda: intruder.publish(JointState(
        name=['hasel'], position=[0.0], velocity=[0.0], effort=[0.0])))
    wait_for_diagnostics(harness, diagnostics, lambda status, values: (
        status.level == status.ERROR and 'another node publishes' in status.message
        and '/harness' in status.message), timeout=10.0)


def test_a_real_actuator_refuses_simulated_time_of_either_kind(harness):
    for name in ('use_sim_time', 'simulated_time'):
        with pytest.raises(ParameterError, match=f'{name} needs the simulated backend'):
            make_plant(harness, backend='serial', **{name: True})


def test_simulated_time_refuses_to_be_a_second_clock(harness):
    harness.node.create_publisher(Clock, '/clock', 10)
    with pytest.raises(ParameterError, match=r'second /clock \(published by /harness\).*'
                                             'use_sim_time: true without simulated_time'):
        make_plant(harness, simulated_time=True)
    make_plant(harness, use_sim_time=True)      # it follows that clock instead


def test_on_an_outside_clock_the_plant_waits_for_it_then_samples_at_its_times(harness):
    make_plant(harness, use_sim_time=True)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    states = harness.record(JointState, 'joint_states')

    def waiting():
        """Return whether timing is a WARN that the plant waits for /clock."""
        status, values = latest_status(diagnostics, 'timing')
        return (status is not None and status.level == DiagnosticStatus.WARN
                and 'waiting for /clock' in status.message
                and values['mode'] == 'outside /clock')
    harness.spin_until(waiting, 5.0)
    assert not states
    clock = harness.node.create_publisher(Clock, '/clock', 10)
    times = iter(range(5_000_000_000, 5_100_000_000, 2_000_000))   # 5 s on, 2 ms steps
    harness.node.create_timer(0.01, lambda: clock.publish(Clock(clock=Time(
        nanoseconds=next(times, 5_100_000_000)).to_msg())))
    harness.spin_until(lambda: states and stamp_nanoseconds(states[-1]) == 5_100_000_000, 10.0)
    stamps = [stamp_nanoseconds(state) for state in states]
    assert stamps == list(range(stamps[0], 5_100_000_001, 1_000_000))
    assert stamps[0] >= 5_000_000_000


def test_autostart_activates_once_spun_not_in_the_constructor(harness):
    plant = make_plant(harness)
    assert not plant.active
    states, _ = connect(harness)
    assert plant.active and states


def test_without_autostart_it_waits_unconfigured_and_publishes_once_configured(harness):
    plant = make_plant(harness, autostart=False)
    states = harness.record(JointState, 'joint_states')
    command = harness.node.create_publisher(Float64, 'voltage_command', 10)
    Commander(harness, command, 6000.0)
    harness.spin_for(0.5)
    assert not plant.active and states == []
    assert plant.trigger_configure() == TransitionCallbackReturn.SUCCESS
    harness.spin_until(lambda: len(states) > 100, 5.0)     # inactive: read at 0 V
    assert not plant.active and {m.effort[0] for m in states} == {0.0}
    assert plant.trigger_activate() == TransitionCallbackReturn.SUCCESS
    wait_for_effort(harness, states, 6000.0)
    harness.spin_until(lambda: states[-1].position[0] > 1e-5, 10.0)
    assert plant.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    since = len(states)
    harness.spin_until(lambda: len(states) > since + 100 and states[-1].effort[0] == 0.0, 5.0)
    assert not plant.active and states[-1].position[0] < max(m.position[0] for m in states)
    stamps = [stamp.sec * 10**9 + stamp.nanosec for stamp in (m.header.stamp for m in states)]
    assert stamps == sorted(stamps)


def test_the_log_says_the_limit_the_clamp_the_value_and_what_is_wrong(harness, logged):
    make_plant(harness)
    commander = Commander(harness, harness.node.create_publisher(Float64, 'voltage_command', 10),
                          1e300)
    clamp = 'clamped voltage command: 1e+300 V clamped to 10000 V (max_voltage 10000 V)'
    harness.spin_until(lambda: clamp in logged.texts('plant', 'WARN'), 10.0)
    configured = [text for text in logged.texts('plant', 'INFO') if text.startswith('configured')]
    assert len(configured) == 1 and configured[0].endswith(
        'up to 10000 V (max_voltage; the device has no limit of its own); inactive: read at '
        '0 V, disarmed')
    harness.spin_for(2.5)                           # 50 clamped commands a second
    assert 2 <= logged.texts('plant', 'WARN').count(clamp) <= 5             # at most 1 Hz
    commander.volts = math.inf
    refused = 'refused voltage command: non-finite or non-numeric command inf'
    harness.spin_until(lambda: refused in logged.texts('plant', 'WARN'), 10.0)
    commander.volts = None
    goals = harness.node.create_publisher(JointState, 'joint_commands', 10)
    goals.publish(JointState(name=['hasel', 'other'], effort=[1000.0]))
    wrong = ('refused goal: 2 names but 1 effort (control_mode voltage takes one effort per '
             'name)')
    harness.spin_until(lambda: wrong in logged.texts('plant', 'WARN'), 10.0)


def test_the_plant_takes_its_own_joint_states_back_only_while_it_probes(harness):
    """The joint claim subscribes while it settles and probes, not for every sample after."""
    plant = make_plant(harness)
    states, _ = connect(harness)
    harness.spin_until(lambda: len(states) > 100, 10.0)
    assert not plant.claim.listening
    subscribers = {info.node_name for info in
                   harness.node.get_subscriptions_info_by_topic('/joint_states')}
    assert 'plant' not in subscribers
    intruder = harness.node.create_publisher(JointState, 'joint_states', 10)
    harness.spin_until(lambda: plant.claim.listening, 5.0)    # a new publisher: probed
    harness.spin_until(lambda: not plant.claim.listening, 5.0)
    harness.node.destroy_publisher(intruder)
