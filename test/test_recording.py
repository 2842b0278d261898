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

"""Reading recordings: CSV files and rosbag2 bags (MCAP, sqlite3, bare files)."""

from array import array
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores

from hasel_ros.analysis import recording
from hasel_ros.analysis.recording import RecordingError

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JointState = TYPESTORE.types['sensor_msgs/msg/JointState']
Header = TYPESTORE.types['std_msgs/msg/Header']
Time = TYPESTORE.types['builtin_interfaces/msg/Time']
Float64 = TYPESTORE.types['std_msgs/msg/Float64']
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
SUFFIXES = {'mcap': '.mcap', 'sqlite3': '.db3'}
START = 1_765_000_000   # s, a wall-clock stamp


def samples(count=500):
    """Return (seconds, nanoseconds, voltage V, stroke m) arrays of a made-up recording."""
    k = np.arange(count)
    nanoseconds = (k * 1_000_000 + 123) % 1_000_000_000
    seconds = START + (k * 1_000_000 + 123) // 1_000_000_000
    voltage = np.where((k // 100) % 2 == 1, 6000.0, 0.0) * (-1.0) ** (k // 200)
    stroke = 1e-3 * np.sin(0.01 * k) ** 2
    return seconds, nanoseconds, voltage, stroke


def joint_state(sec, nanosec, names, positions, efforts):
    return JointState(header=Header(stamp=Time(sec=int(sec), nanosec=int(nanosec)),
                                    frame_id=''),
                      name=list(names), position=np.array(positions, dtype=float),
                      velocity=np.zeros(len(positions)), effort=np.array(efforts, dtype=float))


def write_bag(path, storage, topic='/joint_states', joints=('hasel',), count=500,
              other_topics=()):
    """Write a bag whose ``topic`` carries the samples() for the first of ``joints``."""
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        connection = writer.add_connection(topic, JointState.__msgtype__, typestore=TYPESTORE)
        others = [writer.add_connection(name, Float64.__msgtype__, typestore=TYPESTORE)
                  for name in other_topics]
        for sec, nanosec, voltage, stroke in zip(*samples(count)):
            positions = [stroke] + [0.5] * (len(joints) - 1)
            efforts = [voltage] + [1.0] * (len(joints) - 1)
            message = joint_state(sec, nanosec, joints, positions, efforts)
            stamp = int(sec) * 1_000_000_000 + int(nanosec)
            writer.write(connection, stamp,
                         TYPESTORE.serialize_cdr(message, JointState.__msgtype__))
            for other in others:
                writer.write(other, stamp, TYPESTORE.serialize_cdr(Float64(data=1.0),
                                                                   Float64.__msgtype__))
    return path


def storage_file(path, storage):
    """Return the storage file in bag directory ``path`` (rosbags names it after it)."""
    (found,) = path.glob('*' + SUFFIXES[storage])
    return found


def assert_is_the_samples(result, count=500):
    seconds, nanoseconds, voltage, stroke = samples(count)
    assert len(result) == count
    np.testing.assert_allclose(result.time, seconds + nanoseconds * 1e-9, rtol=0, atol=1e-6)
    assert np.all(np.diff(result.time) > 0.0)
    np.testing.assert_array_equal(result.voltage, voltage)
    np.testing.assert_array_equal(result.stroke, stroke)


# --- CSV --------------------------------------------------------------------

def test_csv_with_extra_columns_in_any_order(tmp_path):
    path = tmp_path / 'run.csv'
    path.write_text('strain,stroke,time,voltage\n0.1,0.004,0.0,0\n0.2,0.005,0.001,6000\n'
                    '\n0.3,0.006,0.002,-6000\n')
    result = recording.read_recording(path)
    np.testing.assert_array_equal(result.time, [0.0, 0.001, 0.002])
    np.testing.assert_array_equal(result.voltage, [0.0, 6000.0, -6000.0])
    np.testing.assert_array_equal(result.stroke, [0.004, 0.005, 0.006])
    assert result.source == str(path)


def test_csv_with_a_current_column_and_without(tmp_path):
    path = tmp_path / 'run.csv'
    path.write_text('time,voltage,stroke,current\n0,0,0,1e-7\n0.001,6000,0.001,nan\n'
                    '0.002,6000,0.002,-2.5e-5\n')
    result = recording.read_recording(path)
    np.testing.assert_array_equal(result.current, [1e-7, np.nan, -2.5e-5])
    np.testing.assert_array_equal(result.stroke, [0.0, 0.001, 0.002])
    path.write_text('time,voltage,stroke\n0,0,0\n0.001,6000,0.001\n')
    assert recording.read_recording(path).current is None
    path.write_text('time,voltage,stroke,current\n0,0,0,1e-7\n0.001,6000,0.001,x\n')
    with pytest.raises(RecordingError, match='line 3: not a number'):
        recording.read_recording(path)


def test_csv_keeps_nan_and_the_recorded_order(tmp_path):
    path = tmp_path / 'run.csv'
    path.write_text('time,voltage,stroke\n0.002,0,nan\n0.001,0,0.001\n0.003,0,0\n0.004,0,0\n')
    result = recording.read_csv(path)
    np.testing.assert_array_equal(result.time, [0.002, 0.001, 0.003, 0.004])
    assert math.isnan(result.stroke[0])


def test_csv_with_a_byte_order_mark(tmp_path):
    # As spreadsheet programs save "CSV UTF-8".
    path = tmp_path / 'excel.csv'
    path.write_bytes('time,voltage,stroke\r\n0,0,0\r\n0.001,6000,0.001\r\n'.encode('utf-8-sig'))
    result = recording.read_recording(path)
    np.testing.assert_array_equal(result.time, [0.0, 0.001])
    np.testing.assert_array_equal(result.voltage, [0.0, 6000.0])


@pytest.mark.parametrize('times, counts', [
    ([0.003, 0.002, 0.001, 0.0], '3 intervals between samples 0 advance, 3 go back'),
    ([0.5, 0.5, 0.5], '2 intervals between samples 0 advance, 0 go back'),
    ([0.0, 0.002, 0.001, 0.0, float('nan')], '3 intervals between samples 1 advance, 2 go'),
])
def test_csv_whose_times_do_not_increase_is_refused(tmp_path, times, counts):
    path = tmp_path / 'reversed.csv'
    path.write_text('time,voltage,stroke\n' + ''.join(f'{t},6000,0\n' for t in times))
    with pytest.raises(RecordingError, match=f'times are not increasing: of {counts}'):
        recording.read_recording(path)


@pytest.mark.parametrize('text, message', [
    ('', 'empty'),
    ('time,voltage,strain\n0,0,0\n', 'no column(s) stroke'),
    ('time,stroke\n0,0\n', 'no column(s) voltage'),
    ('time,voltage,stroke\n', 'no samples'),
    ('time,voltage,stroke\n0,0,0\n0.001,0\n', 'line 3: 2 fields'),
    ('time,voltage,stroke\n0,0,0\n0.001,6 kV,0\n', 'line 3: not a number'),
])
def test_bad_csv_is_a_clear_error(tmp_path, text, message):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(RecordingError, match=message.replace('(', r'\(').replace(')', r'\)')):
        recording.read_recording(path)


def test_missing_or_binary_csv(tmp_path):
    with pytest.raises(RecordingError, match='cannot read'):
        recording.read_recording(tmp_path / 'none.csv')
    binary = tmp_path / 'binary.csv'
    binary.write_bytes(b'\xff\xfe\x00\x81' * 20)
    with pytest.raises(RecordingError):
        recording.read_recording(binary)


# --- bags ---------------------------------------------------------------------

@pytest.mark.parametrize('storage', list(STORAGES))
def test_bag_directory_round_trip(tmp_path, storage):
    path = write_bag(tmp_path / 'bag', storage, other_topics=('/voltage_command',))
    result = recording.read_recording(path)
    assert_is_the_samples(result)
    assert '/joint_states' in result.source and 'hasel' in result.source


@pytest.mark.parametrize('storage', list(STORAGES))
def test_bare_storage_file(tmp_path, storage):
    path = write_bag(tmp_path / 'bag', storage)
    bare = tmp_path / ('recording' + SUFFIXES[storage])
    os.rename(storage_file(path, storage), bare)
    assert_is_the_samples(recording.read_recording(bare, topic='/joint_states'))


@pytest.mark.parametrize('storage', list(STORAGES))
@pytest.mark.parametrize('fraction', [0.3, 0.9, 0.999])
def test_a_truncated_bag_is_an_error(tmp_path, storage, fraction):
    path = write_bag(tmp_path / 'bag', storage)
    bare = storage_file(path, storage)
    os.truncate(bare, int(bare.stat().st_size * fraction))
    with pytest.raises(RecordingError, match='truncated or corrupt'):
        recording.read_recording(path)
    with pytest.raises(RecordingError, match='truncated or corrupt'):
        recording.read_recording(bare)


@pytest.mark.parametrize('storage', list(STORAGES))
def test_corrupt_bytes_are_an_error(tmp_path, storage):
    path = write_bag(tmp_path / 'bag', storage)
    bare = storage_file(path, storage)
    with bare.open('r+b') as stream:
        stream.seek(bare.stat().st_size // 2)
        stream.write(b'\xff' * 4096)
    with pytest.raises(RecordingError, match='truncated or corrupt'):
        recording.read_recording(path)


def test_fewer_messages_than_the_index_lists_is_an_error(tmp_path):
    path = write_bag(tmp_path / 'bag', 'sqlite3')
    metadata = path / 'metadata.yaml'
    metadata.write_text(metadata.read_text().replace('message_count: 500',
                                                     'message_count: 800'))
    with pytest.raises(RecordingError, match='read 500 of the 800 messages'):
        recording.read_recording(path)


def test_a_directory_without_metadata_is_an_error(tmp_path):
    path = write_bag(tmp_path / 'bag', 'mcap')
    (path / 'metadata.yaml').unlink()
    with pytest.raises(RecordingError, match='no metadata.yaml'):
        recording.read_recording(path)
    with pytest.raises(RecordingError, match='does not exist'):
        recording.read_bag(tmp_path / 'nothing')


def test_topic_choice(tmp_path):
    path = write_bag(tmp_path / 'bag', 'mcap', topic='/gripper/finger1/joint_states',
                     other_topics=('/other/voltage',))
    assert_is_the_samples(recording.read_recording(path))     # the one namespaced match
    assert_is_the_samples(recording.read_recording(path, topic='/gripper/finger1/joint_states'))
    with pytest.raises(RecordingError, match=r"no topic 'states'.*/gripper/finger1/joint"):
        recording.read_recording(path, topic='states')
    with pytest.raises(RecordingError, match='carries std_msgs/msg/Float64'):
        recording.read_recording(path, topic='/other/voltage')


def test_two_namespaced_topics_are_ambiguous(tmp_path):
    path = tmp_path / 'bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for name in ('/a/joint_states', '/b/joint_states'):
            connection = writer.add_connection(name, JointState.__msgtype__,
                                               typestore=TYPESTORE)
            message = joint_state(START, 0, ['hasel'], [0.0], [0.0])
            writer.write(connection, START * 10 ** 9,
                         TYPESTORE.serialize_cdr(message, JointState.__msgtype__))
    with pytest.raises(RecordingError, match='ambiguous.*/a/joint_states, /b/joint_states'):
        recording.read_recording(path)
    assert len(recording.read_recording(path, topic='/b/joint_states')) == 1


def write_electrical_bag(path, electrical_type=JointState):
    """Write /gripper/finger1/joint_states, its electrical_states and a root one; return path."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        states = writer.add_connection('/gripper/finger1/joint_states', JointState.__msgtype__,
                                       typestore=TYPESTORE)
        electrical = writer.add_connection('/gripper/finger1/electrical_states',
                                           electrical_type.__msgtype__, typestore=TYPESTORE)
        other = writer.add_connection('/electrical_states', JointState.__msgtype__,
                                      typestore=TYPESTORE)
        for k, (sec, nanosec, voltage, stroke) in enumerate(zip(*samples(100))):
            stamp = int(sec) * 1_000_000_000 + int(nanosec)
            message = joint_state(sec, nanosec, ['hasel'], [stroke], [voltage])
            writer.write(states, stamp, TYPESTORE.serialize_cdr(message, JointState.__msgtype__))
            if k % 3 == 2:
                continue                        # a sample without its current
            current = joint_state(sec, nanosec + 1 if k == 4 else nanosec, ['finger2', 'hasel'],
                                  [0.0, 0.0], [0.0, 0.0])
            current.velocity[:] = [1.0, 1e-6 * k]
            if electrical_type is not JointState:
                current = electrical_type(data=1.0)
            writer.write(electrical, stamp,
                         TYPESTORE.serialize_cdr(current, electrical_type.__msgtype__))
            writer.write(other, stamp, TYPESTORE.serialize_cdr(
                joint_state(sec, nanosec, ['hasel'], [0.0], [0.0]), JointState.__msgtype__))
    return path


def test_the_current_is_read_from_electrical_states_beside_the_samples(tmp_path):
    result = recording.read_recording(write_electrical_bag(tmp_path / 'bag'))
    assert_is_the_samples(result, 100)
    k = np.arange(100)
    expected = np.where((k % 3 == 2) | (k == 4), np.nan, 1e-6 * k)  # k = 4: another stamp
    np.testing.assert_array_equal(result.current, expected)
    assert write_bag(tmp_path / 'plain', 'mcap') and recording.read_recording(
        tmp_path / 'plain').current is None
    with pytest.raises(RecordingError, match='electrical_states carries std_msgs/msg/Float64'):
        recording.read_recording(write_electrical_bag(tmp_path / 'wrong', Float64))


def test_joint_choice(tmp_path):
    path = write_bag(tmp_path / 'bag', 'sqlite3', joints=('hasel', 'finger2'))
    with pytest.raises(RecordingError, match='hasel, finger2.*joint name'):
        recording.read_recording(path)
    assert_is_the_samples(recording.read_recording(path, joint_name='hasel'))
    other = recording.read_recording(path, joint_name='finger2')
    assert np.all(other.stroke == 0.5) and np.all(other.voltage == 1.0)
    with pytest.raises(RecordingError, match="no message on /joint_states has joint 'thumb'"):
        recording.read_recording(path, joint_name='thumb')


def test_an_empty_topic_and_zero_stamps_are_errors(tmp_path):
    path = tmp_path / 'empty'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/joint_states', JointState.__msgtype__, typestore=TYPESTORE)
    with pytest.raises(RecordingError, match='no message on /joint_states'):
        recording.read_recording(path)
    path = tmp_path / 'unstamped'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', JointState.__msgtype__,
                                           typestore=TYPESTORE)
        for k in range(3):
            message = joint_state(0, 0, ['hasel'], [0.0], [6000.0])
            writer.write(connection, k + 1,
                         TYPESTORE.serialize_cdr(message, JointState.__msgtype__))
    with pytest.raises(RecordingError, match='header.stamp is zero'):
        recording.read_recording(path)


def test_joint_sample_takes_the_contract_fields():
    message = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=12,
                                                                           nanosec=500_000_000)),
                              name=['other', 'hasel'], position=[0.1, 0.002],
                              velocity=[], effort=[1.0])
    time, voltage, stroke = recording.joint_sample(message, 'hasel')
    assert (time, stroke) == (12.5, 0.002) and math.isnan(voltage)   # effort too short
    assert recording.joint_sample(message, 'thumb') is None


def test_joint_entry_and_index_read_each_joint_of_a_message():
    stamp = SimpleNamespace(sec=3, nanosec=0)
    message = SimpleNamespace(header=SimpleNamespace(stamp=stamp), name=['a', 'b'],
                              position=[0.1, 0.2], velocity=[1.0], effort=[5.0, 6.0])
    index = recording.JointIndex(['b', 'c', 'a'])
    assert index.indices(message) == [1, None, 0]
    assert recording.joint_entry(message, 1, missing=None) == (3.0, 0.2, None, 6.0)
    assert recording.joint_entry(message, 0) == (3.0, 0.1, 1.0, 5.0)
    assert recording.joint_arrays(message, missing=None) == (3.0, [0.1, 0.2], [1.0, None],
                                                             [5.0, 6.0])
    message.position = array('d', [0.1, 0.2, 0.3])  # longer than the names: cut to them
    assert recording.joint_arrays(message)[1] == [0.1, 0.2]
    message.position = [0.1, 0.2]
    message.name = ['c', 'b']                       # other names: looked up again
    assert index.indices(message) == [1, 0, None]
