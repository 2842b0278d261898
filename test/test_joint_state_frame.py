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

"""The plant's serialized JointStates read back as the messages it would have built."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hasel_ros.nodes.joint_state_frame import JointStateFrame

NAME_SETS = [('hasel',), ('a',), ('ab', 'abc', 'abcd', 'abcde'),
             tuple(f'finger_{index}' for index in range(50)), ('x' * 37, 'y', 'zz' * 9)]


def built(names, stamp_ns, position, velocity, effort, frame_id=''):
    """Return the JointState as the plant built it before: a message, field by field."""
    message = JointState(name=list(names), position=position.tolist(),
                         velocity=velocity.tolist(), effort=effort.tolist())
    message.header.frame_id = frame_id
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return message


def read(serialized):
    return deserialize_message(serialized, JointState)


@pytest.mark.parametrize('names', NAME_SETS)
@pytest.mark.parametrize('frame_id', ['', 'base_link'])
def test_each_sample_reads_back_as_the_message(names, frame_id):
    frame = JointStateFrame(names, frame_id)
    random = np.random.default_rng(len(names))
    for stamp_ns in (0, 1, 999_999_999, 1_797_557_111_580_715_504, -1_500_000_000):
        position, velocity, effort = random.normal(size=(3, len(names))) * [[1e-3], [1e-2], [6e3]]
        expected = built(names, stamp_ns, position, velocity, effort, frame_id)
        assert read(frame.serialize(stamp_ns, position, velocity, effort)) == expected


@pytest.mark.parametrize('names', NAME_SETS)
def test_several_samples_read_back_as_their_messages(names):
    frame = JointStateFrame(names, 'base_link')
    random = np.random.default_rng(len(names))
    stamps = [0, 1, 999_999_999, 1_797_557_111_580_715_504, -1_500_000_000]
    position, velocity, effort = random.normal(size=(3, len(stamps), len(names)))
    messages = frame.serialize_each(stamps, position, velocity, effort)
    assert [read(message) for message in messages] == [
        built(names, stamp, *values, 'base_link')
        for stamp, *values in zip(stamps, position, velocity, effort)]
    assert frame.serialize_each([], np.empty((0, len(names))), np.empty((0, len(names))),
                                np.empty((0, len(names)))) == []


def test_a_sample_does_not_keep_values_of_the_one_before():
    frame = JointStateFrame(('a', 'b'))
    first = frame.serialize(5, np.ones(2), np.ones(2), np.ones(2))
    second = frame.serialize(5, np.zeros(2), np.zeros(2), np.zeros(2))
    assert read(first) == built(('a', 'b'), 5, *np.ones((3, 2)))
    assert read(second) == built(('a', 'b'), 5, *np.zeros((3, 2)))


def test_wrong_number_of_values_is_refused():
    frame = JointStateFrame(('a', 'b'))
    with pytest.raises(ValueError):
        frame.serialize(0, np.zeros(3), np.zeros(2), np.zeros(2))
