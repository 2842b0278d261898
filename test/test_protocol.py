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

"""The line protocol's encoders and checked parsers (hasel_ros.hardware.protocol)."""

import math

import pytest

from hasel_ros.hardware import protocol
from hasel_ros.hardware.protocol import ProtocolError


def test_commands_encode_and_parse_back():
    assert protocol.encode_voltage(-6000.0) == b'V -6000.000\n'
    assert protocol.parse_command(protocol.encode_voltage(1234.5)) == protocol.Command(
        'V', 1234.5)
    assert protocol.parse_command(protocol.encode_sync(7)) == protocol.Command('SYNC', 7)
    for encoded, word in ((protocol.encode_identify(), 'ID'), (protocol.encode_arm(), 'ARM'),
                          (protocol.encode_disarm(), 'DISARM'),
                          (b'PING\n', 'PING')):
        assert encoded.endswith(b'\n')
        assert protocol.parse_command(encoded) == protocol.Command(word)
    with pytest.raises(ValueError):
        protocol.encode_voltage(math.nan)


@pytest.mark.parametrize('line, message', [
    (b'FIRE\n', 'unknown command'),
    (b'V\n', 'takes one number'),
    (b'V abc\n', 'not a number'),
    (b'V inf\n', 'not finite'),
    (b'ARM now\n', 'takes no argument'),
    (b'SYNC -1\n', 'unsigned integer'),
])
def test_bad_commands_are_named(line, message):
    with pytest.raises(ProtocolError, match=message):
        protocol.parse_command(line)


def test_identity_round_trip():
    identity = protocol.Identity(1, 10000.0, 1e6, 200.0, 0.25, 'bench amp fw 2.1')
    line = protocol.format_identity(identity)
    assert line == b'ID 1 10000 1e+06 200 0.25 bench amp fw 2.1\n'
    assert protocol.parse_line(line) == identity


def test_version_mismatch_is_refused_before_the_fields():
    with pytest.raises(protocol.VersionMismatch, match='device speaks version 2.*speaks '
                                                       'version 1'):
        protocol.parse_line(b'ID 2 something entirely different\n')


def test_sample_round_trip_and_flags():
    sample = protocol.DeviceSample(41, 0.205, 1.5e-3, 5999.5, 2.5e-4,
                                   protocol.ARMED | protocol.WATCHDOG)
    parsed = protocol.parse_line(protocol.format_sample(sample))
    assert parsed == sample
    assert parsed.armed and parsed.watchdog_expired
    assert not parsed.tripped and parsed.sensor_valid
    invalid = protocol.parse_line(b'S 3 0.015 nan 0.0 0 4\n')
    assert not invalid.sensor_valid and math.isnan(invalid.stroke)


@pytest.mark.parametrize('line, message', [
    (b'S 1 0.1 0.001 0.0 0.0\n', '7 fields'),
    (b'S 1 0.1 0.001 0.0 0.0 16\n', r'flags 16 outside \[0, 15\]'),
    (b'S -1 0.1 0.001 0.0 0.0 0\n', 'counter'),
    (b'S 4294967296 0.1 0.001 0.0 0.0 0\n', 'counter 4294967296 outside'),
    (b'S 1 -0.1 0.001 0.0 0.0 0\n', 'negative device time'),
    (b'S 1 0.1 nan 0.0 0.0 0\n', 'without the sensor-invalid flag'),
    (b'S 1 0.1 0.001 x 0.0 0\n', "voltage 'x' is not a number"),
    (b'S 1 0.1 \xff\xfe 0.0 0.0 0\n', 'not printable ASCII'),
    (b'HELLO\n', 'unknown line'),
    (b'OK FIRE\n', 'names no command'),
    (b'OK V 3\n', 'takes no argument'),
    (b'ERR V\n', 'command word and a code'),
    (b'ID 1 10000 1e6 200\n', 'needs version'),
    (b'ID 1 10000 -1 200 0.25 x\n', 'positive'),
    (b'S ' + b'1' * 90 + b'\n', 'longer than 80'),
])
def test_bad_lines_are_named(line, message):
    with pytest.raises(ProtocolError, match=message) as raised:
        protocol.parse_line(line)
    # The message quotes the line (at least its start).
    assert repr(line[:5].rstrip(b'\n').decode('ascii', 'backslashreplace'))[1:-1] in str(
        raised.value)


def test_replies():
    assert protocol.parse_line(protocol.format_ok('ARM')) == protocol.Ok('ARM')
    assert protocol.parse_line(protocol.format_ok('SYNC', 9)) == protocol.Ok('SYNC', 9)
    error = protocol.parse_line(protocol.format_error('V', 3, '12000.0 V above 10000.0 V'))
    assert error == protocol.Error('V', 3, '12000.0 V above 10000.0 V')
    assert 'voltage above the device limit' in error.describe()
    long = protocol.format_error('?', 1, 'x' * 200)
    assert len(long) == protocol.MAX_LINE and long.endswith(b'\n')


def test_counter_gaps_wrap_and_refuse_going_back():
    assert protocol.counter_gap(5, 6) == 0
    assert protocol.counter_gap(5, 9) == 3
    assert protocol.counter_gap(protocol.COUNTER_MODULUS - 1, 0) == 0
    with pytest.raises(ProtocolError, match='repeated'):
        protocol.counter_gap(5, 5)
    with pytest.raises(ProtocolError, match='out of order: 4 after 5'):
        protocol.counter_gap(5, 4)
