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
The device that the emulator puts on a pseudo-terminal: an amplifier and a stroke sensor.

Device keeps the device's logic in device time (doc/protocol.md): commands
and their replies, its own limits (maximum voltage, slew rate), its
watchdog, the armed and tripped states, the injected Faults, and the
samples of the actuator, which is the model (hasel_ros.model.simulator),
imported when a Device is made.  hasel_ros.cli.emulator connects it to a
pty.  ROS-free.
"""

from dataclasses import dataclass
import functools
import math

from hasel_ros.hardware import protocol

FAULT_KINDS = {
    'drop': 'drop a share VALUE (default 1) of the lines the device sends',
    'garble': 'corrupt every line the device sends (bytes outside printable ASCII)',
    'reorder': 'send each pair of sample lines in swapped order',
    'latency': 'delay every reply by VALUE s of device time (default 1)',
    'disconnect': 'close the pty; open a new one when the fault ends',
    'trip': 'amplifier trip: 0 V, disarmed, ARM refused until the fault ends',
    'dropout': 'sensor dropout: samples flagged invalid (VALUE invalid, the default) or '
               'not sent (VALUE absent)',
    'monitor': 'the monitored voltage reads VALUE V (default 1000) above the output',
}
"""The injectable faults and what each does."""

DEFAULT_DURATION = 0.5
"""Duration of a fault whose --fault gives none, s of device time."""

DEFAULT_VALUES = {'drop': 1.0, 'latency': 1.0, 'monitor': 1000.0, 'dropout': 'invalid'}


@dataclass(frozen=True)
class Fault:
    """A fault active over [start, start + duration) of device time."""

    kind: str
    start: float
    duration: float = DEFAULT_DURATION
    value: object = None

    def active(self, now):
        """Whether the fault acts at device time ``now`` (s)."""
        return self.start <= now < self.start + self.duration


class Device:
    """The device's logic in device time: commands, limits, watchdog, faults, samples."""

    def __init__(self, actuator, identity, faults=(), log=None, units_in_series=1, monitor=None):
        """
        ``identity`` gives the limits; ``log`` is a text file for state changes, or None.

        The stroke sensor measures a stack of ``units_in_series`` pouches, each
        ``actuator`` (hasel_ros.model.actuator.PouchStack's rule), through the
        actuator's measurement chain (hasel_ros.model.sensor_chain); ``monitor``
        (hasel_ros.hardware.sensor.CurrentMonitor, default ideal) reports the
        amplifier's current.
        """
        from hasel_ros.hardware.sensor import CurrentMonitor
        from hasel_ros.model.actuator import PouchStack
        from hasel_ros.model.charging import pouch_capacitance
        from hasel_ros.model.sensor_chain import ChainTerms, SensorChain
        from hasel_ros.model.simulator import ActuatorSimulator
        self.identity = identity
        self.faults = list(faults)
        self._log = log
        # The stack's model pouch (the extensions shared out); the monitor reads the
        # amplifier's output, where the serial backend checks it against the command.
        pouch = PouchStack(actuator, units_in_series).model_pouch
        self._simulator = ActuatorSimulator(pouch)
        self._units = units_in_series
        self._chain = SensorChain(ChainTerms.of(actuator))
        self._monitor = monitor or CurrentMonitor()
        self._capacitance = functools.partial(pouch_capacitance, pouch)     # F at alpha rad
        self._charge = 0.0      # an ideal source's pouch charge at the last sample, C
        self.period = 1.0 / identity.sample_rate
        self.counter = -1
        self.time = 0.0
        self.armed = False
        self.tripped = False
        self.watchdog_expired = False
        self.setpoint = 0.0
        self.output = 0.0
        self._last_keepalive = 0.0

    def fault(self, kind, now=None):
        """Return the first fault of ``kind`` active at ``now`` (default: last tick), or None."""
        now = self.time if now is None else now
        return next((f for f in self.faults if f.kind == kind and f.active(now)), None)

    def _record(self, now, **change):
        if self._log is not None:
            name, value = next(iter(change.items()))
            self._log.write(f't={now:.6f} {name}={value}\n')
            self._log.flush()

    def _set_output(self, voltage, now):
        if voltage != self.output:
            self.output = voltage
            self._record(now, voltage=f'{voltage:.1f}')

    def _disarm(self, now):
        self.setpoint = 0.0
        self._set_output(0.0, now)
        if self.armed:
            self.armed = False
            self._record(now, armed=0)

    def handle(self, line, now):
        """Carry out one command line received at device time ``now``; return the reply (bytes)."""
        if not line.strip(b'\r\n'):
            return None
        if len(line) > protocol.MAX_LINE:
            return protocol.format_error('?', 1, 'line too long')
        try:
            command = protocol.parse_command(line)
        except protocol.ProtocolError as error:
            word = line.split(b' ', 1)[0].strip(b'\r\n').decode('ascii', 'replace')
            if word in protocol.COMMANDS:
                return protocol.format_error(word, 2, str(error))
            return protocol.format_error('?', 1, 'unknown command')
        word, argument = command.word, command.argument
        if word == 'ID':
            return protocol.format_identity(self.identity)
        if word == 'SYNC':
            return protocol.format_ok(word, int(argument))
        if word == 'PING':
            self._last_keepalive = now
        elif word == 'ARM':
            if self.tripped:
                return protocol.format_error(word, 5, 'amplifier tripped')
            self._last_keepalive = now
            self.watchdog_expired = False
            if not self.armed:
                self.armed = True
                self.setpoint = 0.0
                self._record(now, armed=1)
        elif word == 'DISARM':
            self._disarm(now)
        else:
            limit = self.identity.max_voltage
            if abs(argument) > limit:
                return protocol.format_error(word, 3, f'{argument:.1f} V above {limit:.1f} V')
            if argument != 0.0 and self.tripped:
                return protocol.format_error(word, 5, 'amplifier tripped')
            if argument != 0.0 and not self.armed:
                return protocol.format_error(word, 4, 'not armed')
            self._last_keepalive = now
            if self.armed:
                self.setpoint = argument
        return protocol.format_ok(word)

    def tick(self):
        """Advance to the next sample; return its line (bytes), or None if none is sent."""
        self.counter += 1
        held = self.output
        if self.counter > 0:
            state = self._simulator.advance(self.period, held)
        else:
            state = self._simulator.state()
        now = self.time = self.counter * self.period
        current = self._monitor.measure(self._units * self._current(state, held), now)
        tripping = self.fault('trip') is not None
        if tripping != self.tripped:
            self.tripped = tripping
            self._record(now, tripped=int(tripping))
            if tripping:
                self._disarm(now)
        if self.armed and now - self._last_keepalive > self.identity.watchdog_period:
            self.watchdog_expired = True
            self._record(now, watchdog=1)
            self._disarm(now)
        if self.armed:
            step = self.identity.max_slew_rate * self.period
            self._set_output(max(self.output - step, min(self.output + step, self.setpoint)),
                             now)
        monitor = self.fault('monitor')
        dropout = self.fault('dropout')
        stroke = self._chain.report(now, self._units * state.stroke)
        if dropout is not None and dropout.value == 'absent':
            return None
        flags = ((protocol.ARMED if self.armed else 0) | (protocol.TRIPPED if self.tripped else 0)
                 | (protocol.WATCHDOG if self.watchdog_expired else 0)
                 | (protocol.SENSOR_INVALID if dropout is not None else 0))
        return protocol.format_sample(protocol.DeviceSample(
            counter=self.counter, time=now, stroke=math.nan if dropout is not None else stroke,
            voltage=self.output + (monitor.value if monitor is not None else 0.0),
            current=current, flags=flags))

    def _current(self, state, held):
        """
        Return the amplifier's current into the model pouch at the sample ``state``, A.

        With a charging model, the model's at the end of the period just
        simulated under the ``held`` output (V); with an ideal source, the mean
        over that period: the change of the pouch's charge C(alpha) V, which
        includes the step at the period's start, plus the leakage.
        """
        current = self._simulator.electrical()[1]
        if math.isfinite(current):
            return current
        charge = self._capacitance(state.alpha) * held
        current = (charge - self._charge) / self.period
        self._charge = charge
        leakage = self._simulator.actuator.leakage_resistance
        return current + held / leakage if leakage > 0.0 else current

    def shutdown(self):
        """Leave the output at 0 V, disarmed."""
        self._disarm(self.time)
