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
emulator: an amplifier-and-sensor device that speaks doc/protocol.md on a pseudo-terminal.

    emulator --preset fig3_viscous --log device.log --fault trip@2+0.5

The actuator is the model (hasel_ros.model.simulator), stepped in device time at
--rate samples per second, in real time.  The device applies its own limits
(--max-voltage, refused with ERR; --max-slew, the output's ramp) and its
watchdog (--watchdog: 0 V and disarmed when no V or PING came within it).
The first line of standard output ends with the pty's path; --link keeps a
symlink to the current pty, which changes after an injected disconnect.
Faults (--fault KIND@START[+DURATION][:VALUE], device time in s) make tests
deterministic.  --log writes one line per change of the output voltage, the
armed and tripped states, and per watchdog expiry: ``t=<device s> voltage=<V>``,
``t=... armed=0|1``, ``t=... tripped=0|1``, ``t=... watchdog=1``.
The current monitor reports the model's amplifier current (doc/hardware.md)
with the noise, offset and saturation of the plant's parameters current_noise,
current_offset and current_full_scale (A; 0: none) and seed, from the
parameter file or --set.  SIGINT and SIGTERM end it with status 0, at 0 V.
The model is imported by the device, so that ``--help`` answers at once.
"""

import argparse
import math
import os
import select
import signal
import sys
import time
import tty

from hasel_ros.cli import arguments
from hasel_ros.hardware import protocol
from hasel_ros.hardware.emulated_device import (
    DEFAULT_DURATION,
    DEFAULT_VALUES,
    Device,
    Fault,
    FAULT_KINDS,
)


def parse_fault(text):
    """Parse ``KIND@START[+DURATION][:VALUE]`` (s of device time) into a Fault."""
    usage = f'--fault takes KIND@START[+DURATION][:VALUE], KIND one of {", ".join(FAULT_KINDS)}'
    kind, at, rest = text.partition('@')
    if not at or kind not in FAULT_KINDS:
        raise argparse.ArgumentTypeError(f'{usage}; got {text!r}')
    times, colon, value = rest.partition(':')
    start, plus, duration = times.partition('+')
    try:
        start = float(start)
        duration = float(duration) if plus else DEFAULT_DURATION
    except ValueError:
        raise argparse.ArgumentTypeError(f'{usage}; got {text!r}')
    if not (math.isfinite(start) and start >= 0.0 and duration > 0.0):
        raise argparse.ArgumentTypeError(f'--fault {text}: START must be >= 0 and DURATION > 0')
    if not colon:
        return Fault(kind, start, duration, DEFAULT_VALUES.get(kind))
    if kind == 'dropout':
        if value not in ('invalid', 'absent'):
            raise argparse.ArgumentTypeError(f'--fault {text}: dropout takes :invalid or '
                                             ':absent')
        return Fault(kind, start, duration, value)
    if kind not in ('drop', 'latency', 'monitor'):
        raise argparse.ArgumentTypeError(f'--fault {text}: {kind} takes no VALUE')
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'--fault {text}: VALUE {value!r} is not a number')
    if not math.isfinite(number) or (kind == 'drop' and not 0.0 < number <= 1.0) or (
            kind == 'latency' and number < 0.0):
        raise argparse.ArgumentTypeError(f'--fault {text}: VALUE out of range (drop: a share '
                                         'in (0, 1]; latency: s >= 0)')
    return Fault(kind, start, duration, number)


class Terminal:
    """The device's end of a pseudo-terminal, reopened after a disconnect; --link follows it."""

    def __init__(self, link=None):
        """Open the first pty."""
        self.link = link
        self.master = self._slave = None
        self.path = None
        self.open()

    def open(self):
        """Open a new pty in raw mode; return its path."""
        self.master, self._slave = os.openpty()
        self._rest = b''          # the part of a line the buffer did not take yet
        tty.setraw(self._slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        if self.link:
            temporary = f'{self.link}.{os.getpid()}.tmp'
            os.symlink(self.path, temporary)
            os.replace(temporary, self.link)
        return self.path

    def close(self):
        """Close the pty: the host sees a disconnect."""
        if self.master is not None:
            os.close(self.master)
            os.close(self._slave)
            self.master = self._slave = None

    def read(self):
        """Return the bytes waiting from the host (b'' if none)."""
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b''

    def write(self, data):
        """
        Send ``data`` whole or not at all: a full buffer (nobody reading) drops it.

        A line that the buffer takes only in part keeps its rest for the next
        write, so the host sees whole lines and a gap in the sample counter,
        never the head of one line joined to another.
        """
        if self.master is None:
            return
        if self._rest:
            self._rest = self._rest[self._put(self._rest):]
            if self._rest:
                return
        sent = self._put(data)
        self._rest = data[sent:] if sent else b''

    def _put(self, data):
        """Write what the pty's buffer takes of ``data``; return how many bytes."""
        try:
            return os.write(self.master, data)
        except (BlockingIOError, OSError):
            return 0

    def remove_link(self):
        """Remove the --link symlink if it still points to this pty."""
        if self.link and os.path.islink(self.link) and os.readlink(self.link) == self.path:
            os.unlink(self.link)


class Emulator:
    """The real-time loop: pty input, the device's ticks, faults on the line."""

    def __init__(self, device, terminal):
        """Run ``device`` on ``terminal``."""
        self.device = device
        self.terminal = terminal
        self.stopping = False
        self._input = b''
        self._discarding = False
        self._replies = []        # (device release time, bytes), in order
        self._dropped = 0.0
        self._held = None         # a sample line that reorder sends after the next

    def _now(self, tick_real):
        """Device time between ticks: the last tick's plus the real time since, s."""
        return self.device.time + min(max(time.monotonic() - tick_real, 0.0),
                                      0.999 * self.device.period)

    def _send(self, data):
        drop = self.device.fault('drop')
        if drop is not None:
            self._dropped += drop.value
            if self._dropped >= 1.0 - 1e-9:
                self._dropped -= 1.0
                return
        if self.device.fault('garble') is not None:
            data = data[:2] + b'\xfe\x07\xff' + data[5:]
        self.terminal.write(data)

    def _receive(self, now):
        self._input += self.terminal.read()
        while True:
            line, newline, rest = self._input.partition(b'\n')
            if not newline:
                if len(self._input) >= protocol.MAX_LINE:
                    self._input, self._discarding = b'', True
                return
            self._input = rest
            if self._discarding:
                self._discarding = False
                self._reply(protocol.format_error('?', 1, 'line too long'), now)
                continue
            reply = self.device.handle(line + newline, now)
            if reply is not None:
                self._reply(reply, now)

    def _reply(self, data, now):
        latency = self.device.fault('latency', now)
        release = now + (latency.value if latency is not None else 0.0)
        if self._replies:
            release = max(release, self._replies[-1][0])
        self._replies.append((release, data))

    def _release_replies(self, now):
        while self._replies and self._replies[0][0] <= now:
            self._send(self._replies.pop(0)[1])

    def _connection(self):
        disconnected = self.device.fault('disconnect') is not None
        if disconnected and self.terminal.master is not None:
            self.terminal.close()
            self._input, self._replies = b'', []
        elif not disconnected and self.terminal.master is None:
            print(f'reconnected on {self.terminal.open()}', flush=True)

    def run(self):
        """Tick in real time until ``stopping``; end at 0 V."""
        device = self.device
        deadline = tick_real = time.monotonic()
        while not self.stopping:
            wait = deadline - time.monotonic()
            if wait > 0.0:
                readable = [self.terminal.master] if self.terminal.master is not None else []
                if select.select(readable, [], [], wait)[0]:
                    self._receive(self._now(tick_real))
                self._release_replies(self._now(tick_real))
                continue
            tick_real = time.monotonic()
            line = device.tick()
            self._connection()
            if line is not None and device.fault('reorder') is not None and self._held is None:
                self._held, line = line, None
            for data in (line, self._held if line is not None else None):
                if data is not None:
                    self._send(data)
            if line is not None:
                self._held = None
            self._release_replies(device.time)
            deadline += device.period
            if time.monotonic() - deadline > 2.0 * device.period:
                # Too late to catch up: device time runs slower than real time meanwhile.
                deadline = time.monotonic()
        device.shutdown()


def _positive(text):
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be finite and positive, got {text!r}')
    return value


def _parser():
    parser = arguments.parser('Emulate an amplifier and stroke sensor that speak the hasel_ros '
                              'line protocol (doc/protocol.md) on a pseudo-terminal.')
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    kinds = '\n'.join(f'  {kind:11s}{meaning}' for kind, meaning in FAULT_KINDS.items())
    parser.epilog = (
        'faults (--fault KIND@START[+DURATION][:VALUE], device time in s; DURATION '
        f'defaults to {DEFAULT_DURATION:g}):\n{kinds}\n'
        'e.g. --fault trip@2+0.5 --fault drop@3+0.1:0.5 --fault dropout@4+0.2:absent\n\n'
        'The current monitor: --set current_noise=A, current_offset=A, '
        'current_full_scale=A (0: none), seed=N.\n\n'
        'The first line of standard output ends with the pty path.  --log lines:\n'
        '  t=<device time, s> voltage=<V> | armed=0|1 | tripped=0|1 | watchdog=1')
    parser.add_argument('--max-voltage', type=_positive, default=10000.0, metavar='V',
                        help='largest |V| the device outputs; larger V commands get ERR '
                             '(default 10000)')
    parser.add_argument('--max-slew', type=_positive, default=1e6, metavar='V_PER_S',
                        help='the output ramps to a new voltage at this rate (default 1e6)')
    parser.add_argument('--watchdog', type=_positive, default=0.25, metavar='S',
                        help='0 V and disarmed after this long without V or PING '
                             '(device time, default 0.25)')
    parser.add_argument('--rate', type=_positive, default=200.0, metavar='HZ',
                        help='samples per second (default 200)')
    parser.add_argument('--name', default='hasel_ros emulator', help='the device name in ID')
    parser.add_argument('--protocol-version', type=int, default=protocol.VERSION,
                        metavar='N', help='the version ID reports (another one tests a '
                                          "bridge's version check)")
    parser.add_argument('--link', metavar='PATH', help='keep a symlink at PATH to the pty')
    parser.add_argument('--log', metavar='FILE', help='log output voltage and state changes')
    parser.add_argument('--fault', type=parse_fault, action='append', default=[],
                        metavar='KIND@START[+DURATION][:VALUE]', help='inject a fault')
    return parser


def current_monitor(parameters):
    """Return the CurrentMonitor of the parameters current_noise, ..., current_bandwidth, seed."""
    from hasel_ros.hardware.sensor import CurrentMonitor
    return CurrentMonitor(parameters.get('current_noise', 0.0),
                          parameters.get('current_offset', 0.0),
                          parameters.get('current_full_scale', 0.0) or math.inf,
                          parameters.get('seed', 0), parameters.get('current_bandwidth', 0.0))


def _main(argv):
    args = _parser().parse_args(argv)
    stack, parameters = arguments.load_settings(args)
    name = ' '.join(args.name.split())
    if not name or not name.isascii() or not name.isprintable():
        raise ValueError(f'--name must be printable ASCII, got {args.name!r}')
    identity = protocol.Identity(args.protocol_version, args.max_voltage, args.max_slew,
                                 args.rate, args.watchdog, name)
    if len(protocol.format_identity(identity)) > protocol.MAX_LINE:
        raise ValueError(f'--name too long: the ID reply must fit {protocol.MAX_LINE} bytes')
    log = open(args.log, 'w') if args.log else None
    terminal = Terminal(args.link)
    emulator = Emulator(Device(stack.pouch, identity, args.fault, log, stack.units_in_series,
                               current_monitor(parameters)), terminal)

    def stop(_signal, _frame):
        emulator.stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f'emulator: protocol {args.protocol_version}, {args.rate:g} Hz, device '
          f'{terminal.path}', flush=True)
    try:
        emulator.run()
    finally:
        terminal.remove_link()
        terminal.close()
        if log is not None:
            log.close()
    return 0


def main(argv=None):
    """Entry point of the emulator executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
