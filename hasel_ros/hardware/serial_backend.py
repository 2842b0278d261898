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

SerialBackend takes the driver's steps; a LineSession speaks the protocol
over the port (commands and their replies, SYNC) and a SampleCheck checks
every sample line.
"""

import collections
import itertools
import math
import select
import termios
from time import monotonic

import serial

from hasel_ros.hardware import protocol
from hasel_ros.hardware.backend import Backend, BackendError, DeviceInfo, Reading, Readings
from hasel_ros.hardware.serial_settings import SERIAL_SETTINGS

READ_BOUND = 0.002
"""Longest that ``read()`` spends draining pending lines, s."""

SYNC_INTERVAL = 0.05
"""s between SYNCs while finding the stream: a reply may be cut off with what is flushed."""

MONITOR_SHARE = 0.05
"""Default monitor tolerance: this share of the device's maximum voltage."""


class SampleCheck:
    """
    The checks of a device's sample lines, and the latest valid samples.

    ``settings`` (the SerialBackend) gives the limits: up to its
    ``max_counter_gap`` samples lost in a row are tolerated; the monitored
    voltage may depart from the expected output (``command``, V, reached at
    the device's slew rate; 0 V unless ``armed``) by ``monitor_tolerance`` V
    (None: MONITOR_SHARE of the device's maximum) for ``monitor_time`` s of
    device time.  A fault raises BackendError.
    """

    def __init__(self, settings):
        """Check samples by the limits of ``settings``, a SerialBackend."""
        self._settings = settings
        self.armed = False
        """Whether the device was armed: it must not trip, expire or disarm itself."""
        self.command = 0.0
        """The set-voltage last sent, V."""
        self.latest = None
        """The latest valid protocol.DeviceSample, or None."""
        self.before = None
        """The valid sample before the latest, or None."""
        self.taken = []
        """The valid samples taken since the backend's last read, oldest first."""
        self.arrival = None
        """When the latest sample line came, s of the host's monotonic clock; None before."""
        self._previous = None       # the last sample, for the counter
        self._expected = 0.0        # V, the output as the device's slew reaches the command
        self._departed_since = None

    def resync(self):
        """Start afresh where the stream is found again: no counter to follow, no departure."""
        self._previous = None
        self._departed_since = None

    def restart_monitor(self):
        """Expect 0 V from now on, with no departure so far (before arming)."""
        self.command = self._expected = 0.0
        self._departed_since = None

    def take(self, sample, identity, checked=True):
        """
        Take ``sample`` (protocol.DeviceSample) of the device ``identity`` (None before ID).

        Unchecked (while the stream is being found) a valid one is only kept;
        checked, a fault raises BackendError naming it.
        """
        self.arrival = monotonic()
        previous, self._previous = self._previous, sample
        if not checked:
            if sample.sensor_valid:
                self._keep(sample)
            return
        if previous is not None:
            self._check_counter(previous, sample)
        if not sample.sensor_valid:
            raise BackendError(f'sensor dropout: sample {sample.counter} at device time '
                               f'{sample.time:.6f} s flagged invalid')
        if self.armed:
            if sample.tripped:
                raise BackendError(f'amplifier trip reported by the device at device time '
                                   f'{sample.time:.6f} s')
            if sample.watchdog_expired:
                raise BackendError(f'device watchdog expired ({identity.watchdog_period:g} s '
                                   f'without a command) at device time {sample.time:.6f} s')
            if not sample.armed:
                raise BackendError(f'device disarmed itself at device time {sample.time:.6f} s')
        if identity is not None:
            self._check_monitor(previous, sample, identity)
        self._keep(sample)

    def _keep(self, sample):
        self.before, self.latest = self.latest, sample
        self.taken.append(sample)

    def _check_counter(self, previous, sample):
        """Check that ``sample`` follows ``previous`` in counter and device time."""
        try:
            lost = protocol.counter_gap(previous.counter, sample.counter)
        except protocol.ProtocolError as error:
            raise BackendError(f'sample counter: {error}')
        if lost > self._settings.max_counter_gap:
            raise BackendError(f'sample counter gap: {lost} samples lost between '
                               f'{previous.counter} and {sample.counter} (tolerance '
                               f'{self._settings.max_counter_gap})')
        if not sample.time > previous.time:
            raise BackendError(f'sample counter: device time {sample.time:.6f} s does not '
                               f'follow {previous.time:.6f} s')

    def _check_monitor(self, previous, sample, identity):
        """Compare the monitored voltage with the command as the device's slew reaches it."""
        if not self.armed:
            self._expected = 0.0
        elif previous is not None:
            step = identity.max_slew_rate * (sample.time - previous.time)
            self._expected = max(self._expected - step, min(self._expected + step,
                                                            self.command))
        if math.isnan(sample.voltage):
            return
        tolerance = self._settings.monitor_tolerance
        if tolerance is None:
            tolerance = MONITOR_SHARE * identity.max_voltage
        if abs(sample.voltage - self._expected) <= tolerance:
            self._departed_since = None
        elif self._departed_since is None:
            self._departed_since = sample.time
        elif sample.time - self._departed_since > self._settings.monitor_time:
            raise BackendError(f'monitored voltage {sample.voltage:.1f} V departs from the '
                               f'expected {self._expected:.1f} V by more than {tolerance:g} V '
                               f'for {sample.time - self._departed_since:.3g} s (limit '
                               f'{self._settings.monitor_time:g} s)')


class LineSession:
    """
    The line protocol over a device's serial port: commands and replies, SYNC, the lines.

    ``settings`` (the SerialBackend) names the port (``device``, its
    ``baudrate``) and bounds the waits: a reply must come within its
    ``reply_timeout`` s, the stream be found again within ``resync_timeout``
    s.  open() opens the port at the start of a line; from then on every
    sample line goes to a SampleCheck.  Every fault raises BackendError
    naming its cause; a serial error also closes the port.  The SYNC numbers
    sent are remembered across reopenings.
    """

    def __init__(self, settings):
        """Speak to the port of ``settings``, a SerialBackend; not open yet."""
        self._settings = settings
        self.port = None
        """The open serial.Serial, or None."""
        self.samples = None
        """The SampleCheck that takes the sample lines."""
        self.identified = None
        """The protocol.Identity of the ID reply since opening, or None."""
        self._sync_numbers = set()
        self._sync_number = 0
        self._sequence = itertools.count()
        self._buffer = b''
        self._partial = True        # the first bytes after opening may end a line
        self._outstanding = collections.deque()    # (command word, time sent, sequence)
        self._syncing = False
        self.checking = True
        """Whether samples are checked (a disarm's confirmation takes them unchecked)."""

    def open(self, samples):
        """Open the port for a fresh stream whose samples go to ``samples``; find a line start."""
        self.close()
        self.samples = samples
        self.identified = None
        self._buffer, self._partial = b'', True
        self._outstanding.clear()
        self._syncing = False
        try:
            self.port = serial.Serial(self._settings.device, self._settings.baudrate, timeout=0,
                                      write_timeout=self._settings.reply_timeout)
            self.port.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as error:
            self.port = None
            raise BackendError(f'serial error or disconnect: cannot open {self._settings.device}: '
                               f'{error}')
        try:
            # End any half command a previous host left, then find the line starts.
            self.guarded(self.port.write, b'\n')
            self.wait(lambda: not self._partial, 'a line')
        except BackendError:
            self.close()
            raise

    def close(self):
        """Close the port if it is open."""
        if self.port is not None:
            try:
                self.port.close()
            except (serial.SerialException, OSError):
                pass
            self.port = None

    def guarded(self, action, *args):
        """Run a port operation; a serial error closes the port and raises BackendError."""
        try:
            return action(*args)
        except (serial.SerialException, OSError, termios.error) as error:
            self.close()
            if isinstance(error, termios.error):    # (errno, text), as OSError prints it
                error = OSError(*error.args)
            raise BackendError(f'serial error or disconnect on {self._settings.device}: {error}')

    def send(self, data, word):
        """Send the command ``data`` (bytes), whose reply answers ``word``."""
        self.guarded(self.port.write, data)
        self._outstanding.append((word, monotonic(), next(self._sequence)))

    def call(self, data, word):
        """Send a command and wait for its reply (samples are taken meanwhile)."""
        self.send(data, word)
        entry = self._outstanding[-1]
        self.wait(lambda: entry not in self._outstanding, f'the reply to {word}')

    def wait(self, condition, what, cause='reply timeout', timeout=None):
        """Take lines until ``condition()``; after ``timeout`` s fail with ``cause``."""
        timeout = self._settings.reply_timeout if timeout is None else timeout
        deadline = monotonic() + timeout
        while not condition():
            left = deadline - monotonic()
            if left <= 0.0:
                raise BackendError(f'{cause}: {what} from {self._settings.device} did not '
                                   f'come within {timeout:g} s')
            self.guarded(select.select, [self.port.fileno()], [], [], left)
            self.guarded(self._drain, 0.0)

    def take_pending(self, bound):
        """Take every pending line, for at most ``bound`` s; fail if a reply is overdue."""
        self.guarded(self._drain, bound)
        limit = self._settings.reply_timeout
        if self._outstanding and monotonic() - self._outstanding[0][1] > limit:
            raise BackendError(f'reply timeout: no reply to {self._outstanding[0][0]} from '
                               f'{self._settings.device} within {limit:g} s')

    def resync(self):
        """
        Find the stream again after a fault: SYNC until its reply comes back.

        What is pending is dropped first, and so are all lines before the
        reply but the samples, which are kept unchecked.
        """
        self.guarded(self.port.reset_input_buffer)
        self._buffer, self._partial = b'', True
        self._outstanding.clear()
        self._syncing = True
        deadline = monotonic() + self._settings.resync_timeout
        while self._syncing:
            self._sync_number = (self._sync_number + 1) % protocol.COUNTER_MODULUS
            self._sync_numbers.add(self._sync_number)
            self.guarded(self.port.write, protocol.encode_sync(self._sync_number))
            end = min(deadline, monotonic() + min(self._settings.reply_timeout, SYNC_INTERVAL))
            while self._syncing and (left := end - monotonic()) > 0.0:
                # One reading of the clock: a second one could give select() a
                # negative timeout, a ValueError in the middle of a disarm.
                self.guarded(select.select, [self.port.fileno()], [], [], left)
                self.guarded(self._drain, 0.0)
            if self._syncing and monotonic() >= deadline:
                raise BackendError(f'reply timeout: {self._settings.device} did not answer '
                                   f'SYNC within {self._settings.resync_timeout:g} s')

    # the lines ---------------------------------------------------------------

    def _drain(self, bound):
        """Read and handle every pending line, for at most ``bound`` s."""
        end = monotonic() + bound
        while True:
            data = self.port.read(4096)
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
            raise BackendError(f'garbage from {self._settings.device}: {what}')

    def _handle(self, line):
        try:
            message = protocol.parse_line(line)
        except protocol.VersionMismatch as error:
            raise BackendError(f'{self._settings.device}: {error}')
        except protocol.ProtocolError as error:
            self._garbage(str(error))
            return
        if isinstance(message, protocol.DeviceSample):
            self.samples.take(message, self.identified,
                              checked=self.checking and not self._syncing)
        elif isinstance(message, protocol.Ok) and message.word == 'SYNC':
            self._take_sync(message)
        elif not self._syncing:
            self._take_reply(message, line)

    def _take_sync(self, message):
        if message.argument not in self._sync_numbers:
            raise BackendError(f'garbage from {self._settings.device}: a reply to a SYNC '
                               f'{message.argument} never sent')
        if self._syncing:
            self._syncing = False
            self.samples.resync()

    def _take_reply(self, message, line):
        text = line.decode('ascii').strip()
        if not self._outstanding:
            raise BackendError(f'garbage from {self._settings.device}: unexpected reply {text!r}')
        word = self._outstanding.popleft()[0]
        if isinstance(message, protocol.Error):
            raise BackendError(f'device refused: {message.describe()}')
        if isinstance(message, protocol.Identity) != (word == 'ID') or (
                isinstance(message, protocol.Ok) and message.word != word):
            raise BackendError(f'garbage from {self._settings.device}: reply {text!r} does '
                               f'not answer {word}')
        if isinstance(message, protocol.Identity):
            self.identified = message


class SerialBackend(Backend):
    """An actuator on a device that speaks the hasel_ros line protocol over a serial port."""

    parameters = SERIAL_SETTINGS
    """The tunables, the plant's ``serial.<name>`` (doc/hardware.md)."""

    @classmethod
    def from_settings(cls, plant, parameters):
        """Return a SerialBackend on the plant's ``device`` with the ``parameters`` given (all)."""
        if not plant.device:
            raise ValueError('the serial backend needs the device parameter: the serial port '
                             '(e.g. /dev/ttyACM0)')
        return cls(plant.device, **dict(parameters,
                                        monitor_tolerance=parameters['monitor_tolerance'] or None))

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
        self._session = LineSession(self)
        self._samples = SampleCheck(self)
        self._unread = ()

    @property
    def sample(self):
        """The latest valid protocol.DeviceSample (counter, device time, flags), or None."""
        return self._samples.latest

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
        """
        Arm the device (reopening a lost port, else resyncing); the output is 0 V.

        It returns once a sample that the device sent armed has come, so the
        first read is of the armed device, not of a sample from before the
        pause; none within ``sample_timeout`` s is a sensor dropout.
        """
        if self.identity is None:
            raise BackendError('activate() before configure()')
        if self._session.port is None:
            identity = self._connect()
            if identity != self.identity:
                self._session.close()
                raise BackendError(f'{self.device}: another device answers now '
                                   f'({identity.name!r}, not {self.identity.name!r})')
        else:
            # Whatever came while the bridge was not reading (after a fault, or
            # while configured but inactive) is stale and may have overflowed.
            self._session.resync()
        self._samples.restart_monitor()
        self._session.call(protocol.encode_arm(), 'ARM')
        self._samples.armed = True
        self._samples.taken.clear()         # from before arming: no read passed over them
        self._session.wait(lambda: self._samples.taken, 'a sample after ARM',
                           cause='sensor dropout', timeout=self.sample_timeout)

    def read(self, time):
        """
        Take every pending line and return the latest sample as a Reading.

        ``time`` (the plant's, s) is not used: the samples carry device time.
        """
        self._usable()
        self._session.take_pending(READ_BOUND)
        silence = monotonic() - self._samples.arrival
        if silence > self.sample_timeout:
            raise BackendError(f'sensor dropout: no sample from {self.device} for '
                               f'{silence:.3g} s (limit {self.sample_timeout:g} s)')
        latest, before = self._samples.latest, self._samples.before
        velocity = 0.0 if before is None else (
            (latest.stroke - before.stroke) / (latest.time - before.time))
        taken, self._samples.taken = self._samples.taken, []
        self._unread = tuple(Readings.gather([_reading(sample)]) for sample in taken[:-1])
        return _reading(latest)._replace(velocity=velocity)

    def unread(self):
        """Return the Readings of the samples before the latest that came for the last read."""
        return self._unread

    def apply(self, voltage):
        """Send ``voltage`` (V) as the set-voltage, which also feeds the device watchdog."""
        self._usable()
        limit = self.identity.max_voltage
        if not (math.isfinite(voltage) and abs(voltage) <= limit):
            raise BackendError(f'voltage {voltage!r} V refused: the device limit is {limit:g} V')
        self._session.send(protocol.encode_voltage(voltage), 'V')
        self._samples.command = float(voltage)

    def deactivate(self):
        """Send 0 V and disarm, then check that the device disarmed."""
        if self._session.port is None:
            raise BackendError(f'{self.device} is not open: the device watchdog '
                               f'({self.identity.watchdog_period:g} s) brings it to 0 V')
        self._session.send(protocol.encode_voltage(0.0), 'V')
        self._session.send(protocol.encode_disarm(), 'DISARM')
        self._samples.armed = False
        self._samples.command = 0.0
        # What came before (maybe an overflow while nobody read) is not trusted:
        # find the stream again, then check a fresh DISARM.  A fault still in
        # the samples (a dropout, a trip) does not stop the disarm: its samples
        # are taken unchecked until the device confirms it.
        self._session.checking = False
        try:
            self._session.resync()
            self._session.call(protocol.encode_disarm(), 'DISARM')
        finally:
            self._session.checking = True

    def cleanup(self):
        """Send 0 V and disarm if the port is open, then close it."""
        try:
            if self._session.port is not None:
                self.deactivate()
        finally:
            self._session.close()

    # the port ----------------------------------------------------------------

    def _connect(self):
        """Open the port, identify the device and disarm it; return its protocol.Identity."""
        self._samples = SampleCheck(self)
        self._session.open(self._samples)
        try:
            self._session.call(protocol.encode_identify(), 'ID')
            identity = self._session.identified
            self._session.call(protocol.encode_disarm(), 'DISARM')
            self._session.wait(lambda: self._samples.latest is not None, 'a valid sample',
                               cause='sensor dropout', timeout=self.sample_timeout)
        except BackendError:
            self._session.close()
            raise
        return identity

    def _usable(self):
        if self._session.port is None:
            raise BackendError(f'{self.device} is not open (configure() or activate() first)')


def _reading(sample):
    """Return the Reading of a protocol.DeviceSample (velocity NaN: not differenced here)."""
    return Reading(stroke=sample.stroke, velocity=math.nan, voltage=sample.voltage,
                   current=sample.current, time=sample.time)
