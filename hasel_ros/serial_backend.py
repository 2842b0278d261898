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
SerialBackend: a high-voltage amplifier and stroke sensor behind the line protocol.

The device (a DAQ or microcontroller in front of the amplifier's 0-10 V
input and monitor outputs, and a laser displacement sensor) speaks
doc/protocol.md over a serial port; ``emulator`` is one on a pty.  Every line
is checked, and every fault raises BackendError naming its cause:

- ``serial error or disconnect``: the port failed or went away;
- ``reply timeout``: a command had no reply within ``reply_timeout`` s;
- ``garbage``: a line that is not protocol (or is longer than allowed);
- ``protocol version mismatch``, ``device refused`` (an ERR reply);
- ``sample counter``: out of order, or more than ``max_counter_gap`` samples lost;
- ``sensor dropout``: a sample flagged invalid, or none for ``sample_timeout`` s;
- ``amplifier trip``, ``device watchdog expired``, ``device disarmed itself``;
- ``monitored voltage``: it departs from the expected output (the command,
  reached at the device's slew rate) by more than ``monitor_tolerance`` V for
  longer than ``monitor_time`` s of device time.

After a fault, ``deactivate()`` sends 0 V and disarm at once, then finds its
place in the stream again (SYNC) and checks a fresh DISARM; ``activate()``
re-arms, reopening the port first if it was lost.  Timeouts are seconds of
the host's monotonic clock, the monitor's and the samples' of device time.
"""

import collections
import itertools
import math
import select
from time import monotonic

import serial

from hasel_ros import protocol
from hasel_ros.backend import Backend, BackendError, DeviceInfo, Reading

READ_BOUND = 0.002
"""Longest that ``read()`` spends draining pending lines, s."""

SYNC_INTERVAL = 0.05
"""s between SYNCs while finding the stream: a reply may be cut off with what is flushed."""

MONITOR_SHARE = 0.05
"""Default monitor tolerance: this share of the device's maximum voltage."""


class SerialBackend(Backend):
    """An actuator on a device that speaks the hasel_ros line protocol over a serial port."""

    def __init__(self, device, baudrate=protocol.BAUDRATE, reply_timeout=0.25,
                 sample_timeout=0.25, max_counter_gap=2, monitor_tolerance=None,
                 monitor_time=0.1, resync_timeout=2.0):
        """
        ``device`` is the port's path (a pty or symlink works too).

        ``reply_timeout`` and ``sample_timeout`` (s) bound the wait for a reply
        and between samples; up to ``max_counter_gap`` samples lost in a row are
        tolerated; the monitored voltage may depart from the expected output by
        ``monitor_tolerance`` V (default MONITOR_SHARE of the device's maximum)
        for ``monitor_time`` s; ``resync_timeout`` (s) bounds the search for the
        stream after a fault.
        """
        self.device = device
        self.baudrate = baudrate
        self.reply_timeout = reply_timeout
        self.sample_timeout = sample_timeout
        self.max_counter_gap = max_counter_gap
        self.monitor_tolerance = monitor_tolerance
        self.monitor_time = monitor_time
        self.resync_timeout = resync_timeout
        self.identity = None
        """The device's protocol.Identity, once configured."""
        self._port = None
        self._sync_numbers = set()
        self._sync_number = 0
        self._sequence = itertools.count()
        self._reset_stream()

    def _reset_stream(self):
        self._buffer = b''
        self._partial = True        # the first bytes after opening may end a line
        self._outstanding = collections.deque()    # (command word, time sent, sequence)
        self._syncing = False
        self._identified = None     # the Identity of the ID reply
        self._previous = None       # the last sample, for the counter
        self._latest = None         # the last valid sample and the one before
        self._before = None
        self._sample_arrival = None
        self._armed = False
        self._command = 0.0
        self._expected = 0.0
        self._departed_since = None
        self._faulted = False

    @property
    def sample(self):
        """The latest valid sample (protocol.Sample: counter, device time, flags), or None."""
        return self._latest

    # the driver's steps ----------------------------------------------------

    def configure(self):
        """Open the port, identify the device (checking the version), disarm; return DeviceInfo."""
        identity = self._connect()
        self.identity = identity
        return DeviceInfo(name=f'{identity.name} (protocol {identity.version}, '
                               f'{identity.sample_rate:g} Hz, on {self.device})',
                          max_voltage=identity.max_voltage,
                          max_slew_rate=identity.max_slew_rate,
                          watchdog_period=identity.watchdog_period)

    def activate(self):
        """Arm the device (reopening a lost port, else resyncing); the output is 0 V."""
        if self.identity is None:
            raise BackendError('activate() before configure()')
        if self._port is None:
            identity = self._connect()
            if identity != self.identity:
                self._close()
                raise BackendError(f'{self.device}: another device answers now '
                                   f'({identity.name!r}, not {self.identity.name!r})')
        else:
            # Whatever came while the bridge was not reading (after a fault, or
            # while configured but inactive) is stale and may have overflowed.
            self._guarded(self._port.reset_input_buffer)
            self._buffer, self._partial = b'', True
            self._resync()
        self._command = self._expected = 0.0
        self._departed_since = None
        self._call(protocol.encode_arm(), 'ARM')
        self._armed = True

    def read(self, time):
        """
        Take every pending line and return the latest sample as a Reading.

        ``time`` (the plant's, s) is not used: the samples carry device time.
        """
        self._usable()
        self._guarded(self._drain, READ_BOUND)
        now = monotonic()
        if self._outstanding and now - self._outstanding[0][1] > self.reply_timeout:
            self._fail(f'reply timeout: no reply to {self._outstanding[0][0]} from '
                       f'{self.device} within {self.reply_timeout:g} s')
        if now - self._sample_arrival > self.sample_timeout:
            self._fail(f'sensor dropout: no sample from {self.device} for '
                       f'{now - self._sample_arrival:.3g} s (limit {self.sample_timeout:g} s)')
        latest, before = self._latest, self._before
        velocity = 0.0 if before is None else (
            (latest.stroke - before.stroke) / (latest.time - before.time))
        return Reading(stroke=latest.stroke, velocity=velocity, voltage=latest.voltage,
                       current=latest.current, time=latest.time)

    def apply(self, voltage):
        """Send ``voltage`` (V) as the set-voltage, which also feeds the device watchdog."""
        self._usable()
        limit = self.identity.max_voltage
        if not (math.isfinite(voltage) and abs(voltage) <= limit):
            raise BackendError(f'voltage {voltage!r} V refused: the device limit is {limit:g} V')
        self._send(protocol.encode_voltage(voltage), 'V')
        self._command = float(voltage)

    def deactivate(self):
        """Send 0 V and disarm, then check that the device disarmed."""
        if self._port is None:
            raise BackendError(f'{self.device} is not open: the device watchdog '
                               f'({self.identity.watchdog_period:g} s) brings it to 0 V')
        self._send(protocol.encode_voltage(0.0), 'V')
        self._send(protocol.encode_disarm(), 'DISARM')
        self._armed = False
        self._command = 0.0
        # What came before (maybe an overflow while nobody read) is not trusted:
        # find the stream again, then check a fresh DISARM.
        self._guarded(self._port.reset_input_buffer)
        self._buffer, self._partial = b'', True
        self._resync()
        self._call(protocol.encode_disarm(), 'DISARM')

    def cleanup(self):
        """Send 0 V and disarm if the port is open, then close it."""
        try:
            if self._port is not None:
                self.deactivate()
        finally:
            self._close()

    def reset(self):
        """Hold 0 V: a real actuator cannot be put back at rest."""
        self.apply(0.0)

    # the port ----------------------------------------------------------------

    def _connect(self):
        self._close()
        self._reset_stream()
        try:
            self._port = serial.Serial(self.device, self.baudrate, timeout=0,
                                       write_timeout=self.reply_timeout)
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as error:
            self._port = None
            raise BackendError(f'serial error or disconnect: cannot open {self.device}: {error}')
        try:
            # End any half command a previous host left, then find the line starts.
            self._guarded(self._port.write, b'\n')
            self._wait(lambda: not self._partial, 'a line')
            self._call(protocol.encode_identify(), 'ID')
            identity = self._identified
            self._call(protocol.encode_disarm(), 'DISARM')
            self._wait(lambda: self._latest is not None, 'a valid sample',
                       cause='sensor dropout', timeout=self.sample_timeout)
        except BackendError:
            self._close()
            raise
        return identity

    def _close(self):
        if self._port is not None:
            try:
                self._port.close()
            except (serial.SerialException, OSError):
                pass
            self._port = None

    def _usable(self):
        if self._port is None:
            raise BackendError(f'{self.device} is not open (configure() or activate() first)')

    def _fail(self, message):
        self._faulted = True
        raise BackendError(message)

    def _guarded(self, action, *args):
        """Run a port operation; a serial error closes the port and raises BackendError."""
        try:
            return action(*args)
        except (serial.SerialException, OSError) as error:
            self._close()
            self._faulted = True
            raise BackendError(f'serial error or disconnect on {self.device}: {error}')

    def _send(self, data, word):
        self._guarded(self._port.write, data)
        self._outstanding.append((word, monotonic(), next(self._sequence)))

    def _call(self, data, word):
        """Send a command and wait for its reply (samples are taken meanwhile)."""
        self._send(data, word)
        entry = self._outstanding[-1]
        self._wait(lambda: entry not in self._outstanding, f'the reply to {word}')

    def _wait(self, condition, what, cause='reply timeout', timeout=None):
        """Take lines until ``condition()``; after ``timeout`` s fail with ``cause``."""
        timeout = self.reply_timeout if timeout is None else timeout
        deadline = monotonic() + timeout
        while not condition():
            left = deadline - monotonic()
            if left <= 0.0:
                self._fail(f'{cause}: {what} from {self.device} did not come within '
                           f'{timeout:g} s')
            self._guarded(select.select, [self._port.fileno()], [], [], left)
            self._guarded(self._drain, 0.0)

    def _resync(self):
        """After a fault: SYNC until its reply comes back; all lines before it are dropped."""
        self._outstanding.clear()
        self._syncing = True
        deadline = monotonic() + self.resync_timeout
        while self._syncing:
            self._sync_number = (self._sync_number + 1) % protocol.COUNTER_MODULUS
            self._sync_numbers.add(self._sync_number)
            self._guarded(self._port.write, protocol.encode_sync(self._sync_number))
            end = min(deadline, monotonic() + min(self.reply_timeout, SYNC_INTERVAL))
            while self._syncing and (left := end - monotonic()) > 0.0:
                # One reading of the clock: a second one could give select() a
                # negative timeout, a ValueError in the middle of a disarm.
                self._guarded(select.select, [self._port.fileno()], [], [], left)
                self._guarded(self._drain, 0.0)
            if self._syncing and monotonic() >= deadline:
                self._fail(f'reply timeout: {self.device} did not answer SYNC within '
                           f'{self.resync_timeout:g} s')
        self._faulted = False

    # the lines ---------------------------------------------------------------

    def _drain(self, bound):
        """Read and handle every pending line, for at most ``bound`` s."""
        end = monotonic() + bound
        while True:
            data = self._port.read(4096)
            if data:
                self._buffer += data
            while True:
                line, newline, rest = self._buffer.partition(b'\n')
                if not newline:
                    break
                self._buffer = rest
                if self._partial:
                    self._partial = False
                    continue
                self._handle(line + newline)
            if len(self._buffer) >= protocol.MAX_LINE and not self._partial:
                self._buffer = b''
                self._garbage(f'a line longer than {protocol.MAX_LINE} bytes')
            if not data or monotonic() >= end:
                return

    def _garbage(self, what):
        if not self._syncing:
            self._fail(f'garbage from {self.device}: {what}')

    def _handle(self, line):
        try:
            message = protocol.parse_line(line)
        except protocol.VersionMismatch as error:
            self._fail(f'{self.device}: {error}')
        except protocol.ProtocolError as error:
            self._garbage(str(error))
            return
        if isinstance(message, protocol.Sample):
            self._take_sample(message)
        elif isinstance(message, protocol.Ok) and message.word == 'SYNC':
            self._take_sync(message)
        elif not self._syncing:
            self._take_reply(message, line)

    def _take_sync(self, message):
        if message.argument not in self._sync_numbers:
            self._fail(f'garbage from {self.device}: a reply to a SYNC {message.argument} '
                       'never sent')
        if self._syncing:
            self._syncing = False
            self._previous = None
            self._departed_since = None

    def _take_reply(self, message, line):
        text = line.decode('ascii').strip()
        if not self._outstanding:
            self._fail(f'garbage from {self.device}: unexpected reply {text!r}')
        word = self._outstanding.popleft()[0]
        if isinstance(message, protocol.Error):
            self._fail(f'device refused: {message.describe()}')
        if isinstance(message, protocol.Identity) != (word == 'ID') or (
                isinstance(message, protocol.Ok) and message.word != word):
            self._fail(f'garbage from {self.device}: reply {text!r} does not answer {word}')
        if isinstance(message, protocol.Identity):
            self._identified = message

    def _take_sample(self, sample):
        self._sample_arrival = monotonic()
        previous, self._previous = self._previous, sample
        if self._syncing:
            if sample.sensor_valid:
                self._before, self._latest = self._latest, sample
            return
        if previous is not None:
            try:
                lost = protocol.counter_gap(previous.counter, sample.counter)
            except protocol.ProtocolError as error:
                self._fail(f'sample counter: {error}')
            if lost > self.max_counter_gap:
                self._fail(f'sample counter gap: {lost} samples lost between {previous.counter} '
                           f'and {sample.counter} (tolerance {self.max_counter_gap})')
            if not sample.time > previous.time:
                self._fail(f'sample counter: device time {sample.time:.6f} s does not follow '
                           f'{previous.time:.6f} s')
        if not sample.sensor_valid:
            self._fail(f'sensor dropout: sample {sample.counter} at device time '
                       f'{sample.time:.6f} s flagged invalid')
        if self._armed:
            if sample.tripped:
                self._fail(f'amplifier trip reported by the device at device time '
                           f'{sample.time:.6f} s')
            if sample.watchdog_expired:
                self._fail(f'device watchdog expired ({self.identity.watchdog_period:g} s '
                           f'without a command) at device time {sample.time:.6f} s')
            if not sample.armed:
                self._fail(f'device disarmed itself at device time {sample.time:.6f} s')
        self._check_monitor(previous, sample)
        self._before, self._latest = self._latest, sample

    def _check_monitor(self, previous, sample):
        """Compare the monitored voltage with the command as the device's slew reaches it."""
        identity = self._identified
        if identity is None:
            return
        if not self._armed:
            self._expected = 0.0
        elif previous is not None:
            step = identity.max_slew_rate * (sample.time - previous.time)
            self._expected = max(self._expected - step, min(self._expected + step,
                                                             self._command))
        if math.isnan(sample.voltage):
            return
        tolerance = (self.monitor_tolerance if self.monitor_tolerance is not None
                     else MONITOR_SHARE * identity.max_voltage)
        if abs(sample.voltage - self._expected) <= tolerance:
            self._departed_since = None
        elif self._departed_since is None:
            self._departed_since = sample.time
        elif sample.time - self._departed_since > self.monitor_time:
            self._fail(f'monitored voltage {sample.voltage:.1f} V departs from the expected '
                       f'{self._expected:.1f} V by more than {tolerance:g} V for '
                       f'{sample.time - self._departed_since:.3g} s (limit '
                       f'{self.monitor_time:g} s)')


def create(parameters):
    """Return a SerialBackend on ``parameters['device']`` (the entry point ``serial``)."""
    device = parameters.get('device', '')
    if not device:
        raise ValueError('the serial backend needs the device parameter: the serial port '
                         '(e.g. /dev/ttyACM0)')
    return SerialBackend(device)
