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

"""The observer node in-process: fed joint_states, it agrees with the offline analysis."""

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from hasel_ros.analysis import cycle_analysis
from hasel_ros.analysis.recording import joint_sample
from hasel_ros.control import waveforms
from hasel_ros.model.simulator import simulate
from hasel_ros.nodes.bringup import summary_of
from hasel_ros.nodes.observer import ObserverNode
from hasel_ros.testing.probe import latest_status


def make_observer(harness, **overrides):
    parameters = [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(ObserverNode(context=harness.context, parameter_overrides=parameters))


def joint_state(time, stroke, voltage, name='hasel'):
    message = JointState(name=[name], position=[stroke], velocity=[0.0], effort=[voltage])
    seconds = int(time)
    message.header.stamp.sec = seconds
    message.header.stamp.nanosec = int(round((time - seconds) * 1e9))
    return message


def square_trajectory(actuator, cycles, frequency, rate=1000.0, delay=0.5):
    times = 100.0 + np.arange(int((delay + cycles / frequency) * rate)) / rate
    voltages = waveforms.square(times - 100.0, actuator.amplitude, frequency,
                                start_delay=delay, cycles=cycles)
    return simulate(actuator, times, voltages)


class Feeder:
    """Publishes samples to the observer and waits until it has taken each batch."""

    def __init__(self, harness, observer):
        self.harness, self.observer = harness, observer
        self.publisher = harness.node.create_publisher(JointState, 'joint_states', 1000)
        harness.spin_until(lambda: self.publisher.get_subscription_count() > 0, 10.0)

    def feed(self, messages, batch=200):
        """Publish ``messages`` in batches, spinning until the observer took each."""
        for start in range(0, len(messages), batch):
            for message in messages[start:start + batch]:
                self.publisher.publish(message)

            def taken(goal=start + len(messages[start:start + batch])):
                """Return whether the observer took every sample published so far."""
                counts = self.observer.analyzer.counts
                return counts['accepted'] + counts['nan'] + counts['duplicate'] + counts[
                    'out_of_order'] >= goal
            self.harness.spin_until(taken, 10.0)


def test_online_results_equal_the_offline_analysis(harness, viscous):
    observer = make_observer(harness)
    rises = harness.record(Float64, 'rise_time')
    falls = harness.record(Float64, 'fall_time')
    strain = harness.record(Float64, 'strain')
    trajectory = square_trajectory(viscous, cycles=3, frequency=0.25)
    messages = [joint_state(t, x, v) for t, x, v in zip(
        trajectory.time, trajectory.stroke, trajectory.voltage)]
    Feeder(harness, observer).feed(messages)

    def published():
        """Return whether strain for every sample and three rise and fall times arrived."""
        return len(strain) == len(messages) and len(rises) == len(falls) == 3
    harness.spin_until(published, 10.0)
    harness.spin_for(0.1)
    # offline, the samples as a bag holds them: read back from the messages
    times, voltages, strokes = np.array([joint_sample(m, 'hasel') for m in messages]).T
    offline = cycle_analysis.analyze(viscous, times, voltages, strokes)
    assert [m.data for m in rises] == [c.t_rise for c in offline.cycles] and len(rises) == 3
    assert [m.data for m in falls] == [c.t_fall for c in offline.cycles]
    assert len(strain) == len(messages)
    assert strain[-1].data == trajectory.stroke[-1] / viscous.rest_length
    online = [c.as_dict() for c in observer.analyzer.cycles]
    assert online == [c.as_dict() for c in offline.cycles[:len(online)]] and len(online) == 2


def test_regime_is_latched_and_follows_the_response(harness, inertial):
    observer = make_observer(harness, viscosity=inertial.viscosity)
    regimes = []
    harness.node.create_subscription(
        String, 'regime', lambda m: regimes.append(m.data),
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    harness.spin_until(lambda: regimes == ['unknown'], 10.0)
    trajectory = square_trajectory(inertial, cycles=1, frequency=0.1)
    Feeder(harness, observer).feed([joint_state(t, x, v) for t, x, v in zip(
        trajectory.time, trajectory.stroke, trajectory.voltage)])
    harness.spin_until(lambda: regimes[-1] == 'inertial', 5.0)


def test_no_contraction_under_voltage_is_an_error(harness, viscous):
    observer = make_observer(harness)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    times = 10.0 + np.arange(6000) * 1e-3
    voltages = np.where((times > 10.5) & (times < 13.0), 6000.0, 0.0)
    Feeder(harness, observer).feed([joint_state(t, 0.0, v) for t, v in zip(times, voltages)])

    def reported():
        """Return whether the cycles status is ERROR."""
        status, _ = latest_status(arrays, 'cycles')
        return status is not None and status.level == status.ERROR
    harness.spin_until(reported, 5.0)
    status, _ = latest_status(arrays, 'cycles')
    assert 'no contraction' in status.message
    assert observer.analyzer.current.t_rise is None


def test_bad_samples_and_silence_are_reported(harness, viscous):
    observer = make_observer(harness, input_timeout=0.5)
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    messages = [joint_state(1.0 + k * 1e-3, 0.0, 0.0) for k in range(100)]
    messages[10] = joint_state(1.010, float('nan'), 0.0)
    messages[20] = messages[19]
    messages[30] = joint_state(0.5, 0.0, 0.0)
    Feeder(harness, observer).feed(messages)
    counts = observer.analyzer.counts
    assert (counts['nan'], counts['duplicate'], counts['out_of_order']) == (1, 1, 1)

    def silent():
        """Return whether the input status is ERROR."""
        status, _ = latest_status(arrays, 'input')
        return status is not None and status.level == status.ERROR
    harness.spin_until(silent, 5.0)
    status, values = latest_status(arrays, 'input')
    assert 'no joint_states' in status.message and values['nan'] == '1'


def test_reset_service_forgets_the_cycles(harness, viscous):
    observer = make_observer(harness)
    trajectory = square_trajectory(viscous, cycles=2, frequency=0.25)
    Feeder(harness, observer).feed([joint_state(t, x, v) for t, x, v in zip(
        trajectory.time, trajectory.stroke, trajectory.voltage)])
    assert observer.analyzer.cycles
    client = harness.node.create_client(Trigger, '/observer/reset')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    harness.spin_until(future.done, 5.0)
    assert future.result().success and observer.analyzer.cycles == []


def test_parameters_are_checked(harness):
    observer = make_observer(harness)
    for name, value in (('filter_window', -1.0), ('rest_length', float('nan')),
                        ('statistics_cycles', 1), ('amplitude', 'high')):
        [result] = observer.set_parameters([Parameter(name, value=value)])
        assert not result.successful
    assert observer.set_parameters([Parameter('filter_window', value=0.02)])[0].successful
    assert observer.analyzer.settings.filter_samples == 21
    # At most 1001 samples at the expected rate: the filter's matrix is their square.
    [result] = observer.set_parameters([Parameter('filter_window', value=1.002)])
    assert not result.successful
    assert '1e+03 samples of 0.001 s, more than the limit of 1001' in result.reason
    assert observer.set_parameters([Parameter('filter_window', value=0.2)])[0].successful
    [result] = observer.set_parameters([Parameter('expected_rate', value=1e4)])
    assert not result.successful and 'limit of 1001' in result.reason
    assert observer.analyzer.settings.filter_samples == 201


def test_the_bringup_summary_says_n_a_outside_the_model(harness):
    # phi ~ 9.5e5: far beyond prediction.PHI_MAX.
    observer = make_observer(harness, amplitude=5e4, load_mass=1e-3, film_thickness=1e-6)
    summary = summary_of(observer)
    assert summary.startswith('hasel: measured regime unknown; model: n/a (phi = 9.477e+05 ')
    assert "is outside the model's range" in summary and 't_R (ms)' in summary


def test_a_wrong_joint_name_is_reported_with_the_names_seen(harness):
    make_observer(harness, joint_name='finger1')
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    publisher = harness.node.create_publisher(JointState, 'joint_states', 10)
    harness.node.create_timer(0.01, lambda: publisher.publish(joint_state(1.0, 0.0, 0.0)))

    def reported():
        """Return whether the input status names the joint it wants and the ones it saw."""
        status, _ = latest_status(arrays, 'input')
        return status is not None and status.level == status.ERROR and (
            "joint_states without joint 'finger1' (seen: hasel)" in status.message)
    harness.spin_until(reported, 10.0)


def test_the_input_stopping_and_resuming_is_logged_once_each(harness):
    from rcl_interfaces.msg import Log
    observer = make_observer(harness, input_timeout=0.3)
    logs = harness.record(Log, '/rosout')
    arrays = harness.record(DiagnosticArray, '/diagnostics')
    feeder = Feeder(harness, observer)
    feeder.feed([joint_state(1.0 + 1e-3 * k, 0.0, 0.0) for k in range(10)])

    def stopped():
        """Return whether the input status went ERROR."""
        status, _ = latest_status(arrays, 'input')
        return status is not None and status.level == status.ERROR
    harness.spin_until(stopped, 10.0)
    harness.spin_for(2.5)                           # more diagnostics, no more logs
    feeder.feed([joint_state(2.0 + 1e-3 * k, 0.0, 0.0) for k in range(10)])

    def resumed():
        """Return whether the resumption was logged."""
        return any('resumed' in log.msg for log in logs if log.name == 'observer')
    harness.spin_until(resumed, 10.0)
    texts = [log.msg for log in logs if log.name == 'observer']
    assert sum('stopped' in text for text in texts) == 1
    assert sum('resumed' in text for text in texts) == 1


def test_the_observer_parses_a_change_once_and_keeps_its_settings_when_refused(harness,
                                                                            monkeypatch):
    from hasel_ros.model import actuator
    observer = make_observer(harness)
    settings = observer._params.settings
    assert observer.analyzer.actuator is settings[0].stack.model_pouch
    parsed = []
    from_mapping = actuator.PouchStack.from_mapping.__func__
    monkeypatch.setattr(actuator.PouchStack, 'from_mapping', classmethod(
        lambda cls, values: parsed.append(values) or from_mapping(cls, values)))
    [result] = observer.set_parameters([Parameter('filter_window', value=5.0)])
    assert not result.successful and 'filter window' in result.reason
    assert observer._params.settings is settings
    assert observer.analyzer.actuator is settings[0].stack.model_pouch
    assert observer.set_parameters([Parameter('load_mass', value=0.7)])[0].successful
    assert len(parsed) == 2, 'each change is parsed once, refused or not'
    assert observer._params.settings[0].stack.pouch.load_mass == 0.7
    assert observer.analyzer.actuator is observer._params.settings[0].stack.model_pouch
