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

"""
The bridge-device line protocol, version 1 (doc/protocol.md): encoders and checked parsers.

Lines are printable ASCII ending in a newline.  The host sends commands
(``ID``, ``ARM``, ``DISARM``, ``V <volts>``, ``PING``, ``SYNC <n>``); the
device answers each with one reply (``ID ...``, ``OK <word> [n]`` or
``ERR <word> <code> <message>``), in order, and streams sample lines
(``S <counter> <time> <stroke> <voltage> <current> <flags>``) at its rate.
Both sides' encoders and parsers are here; every parser raises ProtocolError
with a message that quotes the offending line.
"""

from dataclasses import dataclass
import math

VERSION = 1
"""The protocol version this module speaks."""

BAUDRATE = 115200
"""Serial line rate, baud (8 data bits, no parity, 1 stop bit; a pty ignores it)."""

MAX_LINE = 80
"""Longest line either side may send, bytes, newline included."""

COUNTER_MODULUS = 2 ** 32
"""The sample counter counts modulo this (an unsigned 32-bit integer)."""

ARMED = 1
"""Sample flag: the output is enabled."""

TRIPPED = 2
"""Sample flag: the amplifier tripped (0 V, disarmed, ARM refused until it clears)."""

SENSOR_INVALID = 4
"""Sample flag: the stroke sensor gave no valid reading (the stroke field is nan)."""

WATCHDOG = 8
"""Sample flag: the device watchdog expired since the last ARM (0 V, disarmed)."""

FLAGS = ARMED | TRIPPED | SENSOR_INVALID | WATCHDOG
"""Every flag bit version 1 defines; any other bit is an error."""

ERROR_CODES = {
    1: 'unknown command or bad syntax',
    2: 'bad argument',
    3: 'voltage above the device limit',
    4: 'not armed',
    5: 'amplifier tripped',
}
"""The error codes of ERR replies and their meaning."""

COMMANDS = ('ID', 'ARM', 'DISARM', 'V', 'PING', 'SYNC')
"""The host's command words."""


class ProtocolError(ValueError):
    """A line that breaks the protocol: garbage, a bad field, a version mismatch, a gap."""


class VersionMismatch(ProtocolError):
    """The device speaks another protocol version."""


def _quote(line):
    text = line if isinstance(line, str) else line.decode('ascii', 'backslashreplace')
    text = text.rstrip('\n').rstrip('\r')
    return repr(text[:MAX_LINE + 8]) + ('...' if len(text) > MAX_LINE + 8 else '')


def decode_line(line):
    """Return ``line`` (bytes, with or without its newline) as text; ProtocolError if not ASCII."""
    body = line.rstrip(b'\n').rstrip(b'\r')
    if len(body) + 1 > MAX_LINE:
        raise ProtocolError(f'line longer than {MAX_LINE} bytes: {_quote(line)}')
    if any(byte < 0x20 or byte > 0x7e for byte in body):
        raise ProtocolError(f'not printable ASCII: {_quote(line)}')
    return body.decode('ascii')


def _number(text, what, line, allow_nan=False):
    try:
        value = float(text)
    except ValueError:
        raise ProtocolError(f'{what} {text!r} is not a number in {_quote(line)}')
    if math.isinf(value) or (math.isnan(value) and not allow_nan):
        raise ProtocolError(f'{what} {text!r} is not finite in {_quote(line)}')
    return value


def _integer(text, what, line, low, high):
    if not text.isdigit():
        raise ProtocolError(f'{what} {text!r} is not an unsigned integer in {_quote(line)}')
    value = int(text)
    if not low <= value <= high:
        raise ProtocolError(f'{what} {value} outside [{low}, {high}] in {_quote(line)}')
    return value


# replies and samples -------------------------------------------------------


@dataclass(frozen=True)
class Identity:
    """The reply to ID: the protocol version, the device's limits and its name."""

    version: int
    max_voltage: float
    """Largest |V| the device outputs, V."""

    max_slew_rate: float
    """Largest |dV/dt| of its output, V/s."""

    sample_rate: float
    """Sample lines per second, Hz."""

    watchdog_period: float
    """s without V or PING after which the device drops to 0 V and disarms."""

    name: str
    """Device name and firmware, free text."""


@dataclass(frozen=True)
class DeviceSample:
    """One sample line."""

    counter: int
    """Increments by 1 per sample, modulo COUNTER_MODULUS."""

    time: float
    """Device time, s."""

    stroke: float
    """m; nan when the sensor reading is invalid."""

    voltage: float
    """Monitored output voltage, V (nan: not monitored)."""

    current: float
    """Monitored output current, A (nan: not monitored)."""

    flags: int
    """ARMED | TRIPPED | SENSOR_INVALID | WATCHDOG."""

    @property
    def armed(self):
        """Whether the output is enabled."""
        return bool(self.flags & ARMED)

    @property
    def tripped(self):
        """Whether the amplifier reports a trip."""
        return bool(self.flags & TRIPPED)

    @property
    def sensor_valid(self):
        """Whether the stroke is a valid reading."""
        return not self.flags & SENSOR_INVALID

    @property
    def watchdog_expired(self):
        """Whether the device watchdog expired since the last ARM."""
        return bool(self.flags & WATCHDOG)


@dataclass(frozen=True)
class Ok:
    """A command's success: ``OK <word>``, or ``OK SYNC <n>``."""

    word: str
    argument: int = None
    """The number of a SYNC, else None."""


@dataclass(frozen=True)
class Error:
    """A command's refusal: ``ERR <word> <code> <message>`` (word ``?`` if unparseable)."""

    word: str
    code: int
    message: str

    def describe(self):
        """Return a readable account of the refusal."""
        meaning = ERROR_CODES.get(self.code, 'unknown code')
        return f'{self.word} refused, code {self.code} ({meaning}): {self.message}'


def parse_line(line):
    """Parse one line from the device into an Identity, DeviceSample, Ok or Error."""
    text = decode_line(line)
    fields = text.split(' ')
    kind = fields[0]
    if kind == 'S':
        return _parse_sample(fields, line)
    if kind == 'OK':
        return _parse_ok(fields, line)
    if kind == 'ERR':
        return _parse_error(text, line)
    if kind == 'ID':
        return _parse_identity(text, line)
    raise ProtocolError(f'unknown line {_quote(line)}: expected S, OK, ERR or ID')


def _parse_sample(fields, line):
    if len(fields) != 7:
        raise ProtocolError(f'a sample has 7 fields, got {len(fields)} in {_quote(line)}')
    flags = _integer(fields[6], 'flags', line, 0, FLAGS)
    sample = DeviceSample(counter=_integer(fields[1], 'counter', line, 0, COUNTER_MODULUS - 1),
                          time=_number(fields[2], 'device time', line),
                          stroke=_number(fields[3], 'stroke', line, allow_nan=True),
                          voltage=_number(fields[4], 'voltage', line, allow_nan=True),
                          current=_number(fields[5], 'current', line, allow_nan=True),
                          flags=flags)
    if sample.time < 0.0:
        raise ProtocolError(f'negative device time in {_quote(line)}')
    if math.isnan(sample.stroke) and sample.sensor_valid:
        raise ProtocolError(f'stroke nan without the sensor-invalid flag in {_quote(line)}')
    return sample


def _parse_ok(fields, line):
    if len(fields) < 2 or fields[1] not in COMMANDS or fields[1] == 'ID':
        raise ProtocolError(f'OK names no command in {_quote(line)}')
    word = fields[1]
    if word == 'SYNC':
        if len(fields) != 3:
            raise ProtocolError(f'OK SYNC takes one number in {_quote(line)}')
        return Ok(word, _integer(fields[2], 'sync number', line, 0, COUNTER_MODULUS - 1))
    if len(fields) != 2:
        raise ProtocolError(f'OK {word} takes no argument in {_quote(line)}')
    return Ok(word)


def _parse_error(text, line):
    fields = text.split(' ', 3)
    if len(fields) < 3 or (fields[1] not in COMMANDS and fields[1] != '?'):
        raise ProtocolError(f'ERR needs a command word and a code in {_quote(line)}')
    code = _integer(fields[2], 'error code', line, 1, 999)
    return Error(fields[1], code, fields[3] if len(fields) == 4 else '')


def _parse_identity(text, line):
    fields = text.split(' ', 6)
    if len(fields) < 2:
        raise ProtocolError(f'ID reply without a version in {_quote(line)}')
    version = _integer(fields[1], 'protocol version', line, 0, 999)
    if version != VERSION:
        raise VersionMismatch(f'protocol version mismatch: the device speaks version {version}, '
                              f'this bridge speaks version {VERSION} ({_quote(line)})')
    if len(fields) != 7 or not fields[6].strip():
        raise ProtocolError(f'ID reply needs version, max voltage, max slew, rate, watchdog '
                            f'and a name: {_quote(line)}')
    numbers = [_number(text, what, line) for text, what in zip(
        fields[2:6], ('max voltage', 'max slew rate', 'sample rate', 'watchdog period'))]
    if not all(value > 0.0 for value in numbers):
        raise ProtocolError(f'ID limits must be positive in {_quote(line)}')
    return Identity(version, *numbers, name=fields[6])


def counter_gap(previous, counter):
    """
    Return how many samples were lost between counters ``previous`` and ``counter``.

    ProtocolError if ``counter`` repeats ``previous`` or comes before it (a
    jump back of less than half the modulus).
    """
    ahead = (counter - previous) % COUNTER_MODULUS
    if ahead == 0:
        raise ProtocolError(f'sample counter {counter} repeated')
    if ahead > COUNTER_MODULUS // 2:
        raise ProtocolError(f'sample counter out of order: {counter} after {previous}')
    return ahead - 1


# the host's side -----------------------------------------------------------


def encode_identify():
    """Return the ID command."""
    return b'ID\n'


def encode_arm():
    """Return the ARM command."""
    return b'ARM\n'


def encode_disarm():
    """Return the DISARM command."""
    return b'DISARM\n'


def encode_voltage(voltage):
    """Return the set-voltage command for ``voltage`` V (finite; also the keep-alive)."""
    if not math.isfinite(voltage):
        raise ValueError(f'voltage must be finite, got {voltage!r}')
    return f'V {voltage:.3f}\n'.encode('ascii')


def encode_sync(number):
    """Return SYNC ``number`` (0 <= number < 2**32): its reply marks a point in the stream."""
    return f'SYNC {number % COUNTER_MODULUS}\n'.encode('ascii')


# the device's side ---------------------------------------------------------


@dataclass(frozen=True)
class Command:
    """A parsed host command: its word and its numeric argument (None if it takes none)."""

    word: str
    argument: float = None


def parse_command(line):
    """Parse a host command line; ProtocolError names what is wrong (the device answers ERR)."""
    text = decode_line(line)
    fields = text.split(' ')
    word = fields[0]
    if word not in COMMANDS:
        raise ProtocolError(f'unknown command {_quote(line)}')
    if word in ('V', 'SYNC'):
        if len(fields) != 2:
            raise ProtocolError(f'{word} takes one number: {_quote(line)}')
        if word == 'SYNC':
            return Command(word, _integer(fields[1], 'sync number', line, 0,
                                          COUNTER_MODULUS - 1))
        return Command(word, _number(fields[1], 'voltage', line))
    if len(fields) != 1:
        raise ProtocolError(f'{word} takes no argument: {_quote(line)}')
    return Command(word)


def format_identity(identity):
    """Return the ID reply line for ``identity``."""
    return (f'ID {identity.version} {identity.max_voltage:.6g} {identity.max_slew_rate:.6g} '
            f'{identity.sample_rate:.6g} {identity.watchdog_period:.6g} '
            f'{identity.name}\n').encode('ascii')


def format_sample(sample):
    """Return the sample line for ``sample``."""
    return (f'S {sample.counter % COUNTER_MODULUS} {sample.time:.6f} {sample.stroke:.9g} '
            f'{sample.voltage:.1f} {sample.current:.9g} {sample.flags}\n').encode('ascii')


def format_ok(word, argument=None):
    """Return ``OK <word>`` (``OK SYNC <n>`` with an argument)."""
    tail = '' if argument is None else f' {argument}'
    return f'OK {word}{tail}\n'.encode('ascii')


def format_error(word, code, message):
    """Return ``ERR <word> <code> <message>``, cut to MAX_LINE."""
    line = f'ERR {word} {code} {message}'[:MAX_LINE - 1]
    return (line + '\n').encode('ascii')
