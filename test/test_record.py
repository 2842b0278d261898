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

"""The record executable: bags of a running stack, its stops, and analyze on them."""

import importlib.util
import json
import shutil
import signal
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
import yaml

from hasel_ros.analysis.recording import read_recording, stamp_seconds
from hasel_ros.nodes.record import RecorderNode
from hasel_ros.testing.stack import executable

NAMESPACE = 'rig'
JOINT_STATES = f'/{NAMESPACE}/joint_states'


def start_record(*arguments):
    """Start the installed record executable; its output is read at the end."""
    return subprocess.Popen([str(executable('record')), *map(str, arguments)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture
def recorders(processes):
    """Collect record processes; the processes fixture stops any a test left running."""
    return processes


def wait_until_recording(probe, topics, timeout=30.0):
    """Spin until the record node subscribes to each of ``topics``."""
    def subscribed():
        """Return whether record subscribes to every topic."""
        return all(any(info.node_name == 'record'
                       for info in probe.node.get_subscriptions_info_by_topic(topic))
                   for topic in topics)
    probe.spin_until(subscribed, timeout)


def analyze(bag):
    """Run analyze --json on ``bag``; return (status, output)."""
    result = subprocess.run(
        [str(executable('analyze')), str(bag), '--preset', 'fig3_viscous', '--topic',
         JOINT_STATES, '--json'], capture_output=True, text=True, timeout=120)
    return result.returncode, result.stdout + result.stderr


def offered_qos(bag):
    """Return {topic: offered_qos_profiles} from the bag's metadata.yaml."""
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['version'] == 9 and metadata['storage_identifier'] == 'mcap'
    return {entry['topic_metadata']['name']: entry['topic_metadata']['offered_qos_profiles']
            for entry in metadata['topics_with_message_count']}


def test_analyze_of_a_recorded_run_gives_the_observers_cycles(hasel_stack, hasel_probe,
                                                              recorders, tmp_path):
    # The stack idles at 0 V (start_delay) until the recorder and the probe
    # hear every topic, so both have every sample from before the first edge.
    stack = hasel_stack(NAMESPACE, preset='fig3_viscous', nodes=('bringup',),
                        simulated_time=True, time_scale=2.0,
                        parameters={'start_delay': 3600.0, 'cycles': 2})
    rises = hasel_probe.record(stack.topic('rise_time'), Float64)
    falls = hasel_probe.record(stack.topic('fall_time'), Float64)
    clocks = hasel_probe.record('/clock', Clock)
    stack.wait_for_topics(['joint_states', 'voltage_command', 'rise_time', 'fall_time',
                           'regime', '/clock'])
    bag = tmp_path / 'bag'
    recorders.append(start_record('--output', bag))
    wait_until_recording(hasel_probe, [stack.topic(name) for name in (
        'joint_states', 'voltage_command', 'rise_time', 'fall_time', 'regime', 'strain')])
    stack.set_parameters('command', start_delay=0.5)

    def both_cycles_measured():
        """Return whether the observer published two rise and two fall times."""
        return len(rises) >= 2 and len(falls) >= 2
    hasel_probe.spin_until(both_cycles_measured, 120.0)
    # The observer times the last fall at the sample that ends it; analyze
    # needs the samples after it too, so the recorder stops a second later.
    measured = stamp_seconds(clocks[-1].clock)

    def a_second_later():
        """Return whether /clock is a simulated second past the last fall's measurement."""
        return stamp_seconds(clocks[-1].clock) >= measured + 1.0
    hasel_probe.spin_until(a_second_later, 30.0)
    recorders[0].send_signal(signal.SIGINT)
    output, _ = recorders[0].communicate(timeout=30)
    assert recorders[0].returncode == 0, output
    assert f'{JOINT_STATES}: ' in output

    status, report = analyze(bag)
    assert status == 0, report
    cycles = json.loads(report)
    assert len(cycles) == 2 and [c['status'] for c in cycles] == ['ok', 'ok'], report
    assert [c['t_rise'] for c in cycles] == [m.data for m in rises[:2]]
    assert [c['t_fall'] for c in cycles] == [m.data for m in falls[:2]]
    samples = read_recording(bag, topic=JOINT_STATES)
    assert np.allclose(np.diff(samples.time), 1e-3)      # every sample, none lost

    qos = offered_qos(bag)
    (states,) = qos[JOINT_STATES]
    assert (states['reliability'], states['durability']) == ('reliable', 'volatile')
    (regime,) = qos[stack.topic('regime')]
    assert regime['durability'] == 'transient_local'
    assert {'/clock', '/diagnostics'} <= set(qos)


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_closes_a_complete_bag(hasel_stack, hasel_probe, recorders, tmp_path, stop):
    stack = hasel_stack(NAMESPACE, preset='fig3_viscous', nodes=('plant',),
                        simulated_time=True, time_scale=1.0)
    stack.wait_for_topics(['joint_states'])
    bag = tmp_path / 'bag'
    recorders.append(start_record(JOINT_STATES, '/clock', '--output', bag))
    wait_until_recording(hasel_probe, [JOINT_STATES, '/clock'])
    heard = hasel_probe.record(JOINT_STATES, JointState)

    def half_a_second_heard():
        """Return whether the probe heard 0.5 s of samples (1 kHz) since record subscribed."""
        return len(heard) >= 500
    hasel_probe.spin_until(half_a_second_heard, 60.0)
    recorders[0].send_signal(stop)
    output, _ = recorders[0].communicate(timeout=30)
    assert recorders[0].returncode == 0, output
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    samples = read_recording(bag, topic=JOINT_STATES)     # checks the index against the data
    # record may have matched the plant a little after the probe did.
    assert counts[JOINT_STATES] == len(samples) >= 400
    assert counts['/clock'] > 0
    assert np.allclose(np.diff(samples.time), 1e-3)


def test_sigkill_leaves_a_bag_that_analyze_reports_as_cut(hasel_stack, hasel_probe, recorders,
                                                          tmp_path):
    stack = hasel_stack(NAMESPACE, preset='fig3_viscous', nodes=('plant',),
                        simulated_time=True, time_scale=5.0)
    stack.wait_for_topics(['joint_states'])
    bag = tmp_path / 'bag'
    recorders.append(start_record(JOINT_STATES, '--output', bag))
    wait_until_recording(hasel_probe, [JOINT_STATES])
    storage = bag / 'bag.mcap'

    def a_chunk_written():
        """Return whether the recorder wrote a first 1 MiB chunk to its MCAP file."""
        return storage.is_file() and storage.stat().st_size > 2 ** 20
    hasel_probe.spin_until(a_chunk_written, 120.0)
    recorders[0].kill()
    recorders[0].communicate(timeout=30)
    assert not (bag / 'metadata.yaml').exists()
    for target in (bag, storage):
        status, report = analyze(target)
        assert status == 2, report
        assert 'ends without the MCAP summary and footer' in report, report
        assert 'truncated' in report and 'Traceback' not in report, report


def test_duration_ends_the_recording_by_itself(hasel_stack, hasel_probe, recorders, tmp_path):
    stack = hasel_stack(NAMESPACE, preset='fig3_viscous', nodes=('plant',))
    stack.wait_for_topics(['joint_states'])
    bag = tmp_path / 'bag'
    # Long enough for localhost-only discovery, which sometimes takes 1-3 s here.
    recorders.append(start_record(JOINT_STATES, '--output', bag, '--duration', '6'))
    output, _ = recorders[0].communicate(timeout=60)
    assert recorders[0].returncode == 0, output
    assert len(read_recording(bag, topic=JOINT_STATES)) > 0


@pytest.mark.parametrize('arguments, message', [
    (['bad topic', '--output', '{tmp}/bag'], "bad topic name 'bad topic'"),
    (['1abc', '--output', '{tmp}/bag'], "bad topic name '1abc'"),
    (['--output', '{tmp}'], 'exists already'),
    (['--output', '{tmp}/missing/bag'], 'is not an existing directory'),
    (['--output', '{tmp}/file/bag'], 'is not an existing directory'),
    (['--output', '{tmp}/bag', '--duration', '0'], '--duration must be a positive'),
])
def test_bad_arguments_exit_2_with_a_message(tmp_path, arguments, message):
    (tmp_path / 'file').write_text('')
    result = subprocess.run([str(executable('record')),
                             *(a.format(tmp=tmp_path) for a in arguments)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and 'Traceback' not in result.stderr, result.stderr
    assert not (tmp_path / 'bag').exists()


ROS2_BAG = shutil.which('ros2') is not None and importlib.util.find_spec('rosbag2_py') is not None


@pytest.mark.skipif(not ROS2_BAG, reason='ros2 bag (ros2cli and rosbag2) is not installed: '
                    'they are not on PyPI; this runs on a full ROS 2 Jazzy install')
def test_ros2_bag_record_gives_a_bag_analyze_reads(hasel_stack, hasel_probe, recorders,
                                                   tmp_path):
    stack = hasel_stack(NAMESPACE, preset='fig3_viscous', nodes=('bringup',),
                        simulated_time=True, time_scale=2.0,
                        parameters={'start_delay': 3600.0, 'cycles': 2})
    falls = hasel_probe.record(stack.topic('fall_time'), Float64)
    stack.wait_for_topics(['joint_states', 'voltage_command', 'fall_time'])
    bag = tmp_path / 'bag'
    process = subprocess.Popen(['ros2', 'bag', 'record', '--storage', 'mcap', '--output',
                                str(bag), JOINT_STATES, stack.topic('voltage_command'),
                                '/diagnostics'],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    recorders.append(process)
    hasel_probe.spin_until(lambda: any(
        info.node_name.startswith('rosbag2_recorder')
        for info in hasel_probe.node.get_subscriptions_info_by_topic(JOINT_STATES)), 30.0)
    stack.set_parameters('command', start_delay=0.5)
    hasel_probe.spin_until(lambda: len(falls) >= 2, 120.0)
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=30)
    assert process.returncode == 0, output
    status, report = analyze(bag)
    assert status == 0, report
    assert [c['t_fall'] for c in json.loads(report)] == [m.data for m in falls[:2]]


@pytest.mark.parametrize('name, types, recorded', [
    ('/hand/voltage_commands', ['std_msgs/msg/Float64MultiArray'], True),
    ('/hand/strains', ['std_msgs/msg/Float64MultiArray'], True),
    ('/hand/thumb/rise_time', ['std_msgs/msg/Float64'], True),
    ('/hand/voltage_commands', ['std_msgs/msg/Float64'], False),
    ('/hand/camera', ['sensor_msgs/msg/Image'], False)])
def test_the_multi_actuator_topics_are_discovered(name, types, recorded):
    wanted = RecorderNode._wanted(SimpleNamespace(_topics=None), name, types)
    assert (wanted == types[0]) if recorded else wanted is None
