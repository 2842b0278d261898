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
The safety layer between voltage commands and an actuator's amplifier.

Shared by every backend (simulation or a real high-voltage amplifier): a
command reaches the amplifier only through VoltageGuard, which

- refuses NaN and infinite commands (counted; the previous target stays),
- limits |V| to ``max_voltage``, itself never above VOLTAGE_CEILING (counted),
- limits the slew rate to ``slew_rate`` V/s when that is positive,
- brings the output to 0 V when no command has arrived for
  ``command_timeout`` s (the watchdog; counted once per trip),
- holds 0 V while any hold is latched (an emergency stop, a disabled signal,
  ...), refusing commands (counted) until every hold is released,
- returns 0 V from ``shutdown()`` and holds it from then on.

A stop is never slowed by the slew limit: the watchdog, a hold and shutdown
give 0 V at the very next update.  After a stop the target stays 0 V until a
new command arrives, and the slew limit ramps the output up from 0 V.

Times are seconds on one monotonic clock chosen by the caller.
"""

from dataclasses import dataclass
import math

VOLTAGE_CEILING = 10000.0
"""Hard ceiling on every voltage limit, V: the paper's actuators need at most 10 kV."""

MAX_COMMAND_TIMEOUT = 2.0
"""Longest watchdog period, s: a silent commander leaves the actuator at 0 V within it."""

EMERGENCY_STOP = 'emergency stop'
"""The hold that /emergency_stop latches."""


@dataclass(frozen=True)
class GuardLimits:
    """The limits a VoltageGuard enforces."""

    max_voltage: float
    """Largest |V| that reaches the amplifier, V, in (0, VOLTAGE_CEILING]."""

    command_timeout: float = None
    """Watchdog: seconds without a command before the output drops to 0 V, in
    (0, MAX_COMMAND_TIMEOUT]; None for a guard with no watchdog (a signal source)."""

    slew_rate: float = 0.0
    """Largest |dV/dt| of the output, V/s (0 = unlimited)."""

    def __post_init__(self):
        """Refuse limits that would not protect anything."""
        if not (math.isfinite(self.max_voltage) and 0.0 < self.max_voltage <= VOLTAGE_CEILING):
            raise ValueError(f'max_voltage must be in (0, {VOLTAGE_CEILING:g}] V, got '
                             f'{self.max_voltage!r}')
        timeout = self.command_timeout
        if timeout is not None and not (math.isfinite(timeout)
                                        and 0.0 < timeout <= MAX_COMMAND_TIMEOUT):
            raise ValueError(f'command_timeout must be in (0, {MAX_COMMAND_TIMEOUT:g}] s, got '
                             f'{timeout!r}')
        if not (math.isfinite(self.slew_rate) and self.slew_rate >= 0.0):
            raise ValueError(f'slew_rate must be finite and >= 0, got {self.slew_rate!r}')


def node_limits(values, rate, periods):
    """
    Return the GuardLimits of a node's parameter ``values``; ValueError if unsafe.

    ``values`` has max_voltage, voltage_limit, command_timeout and slew_rate;
    ``rate`` (Hz) is the node's own, of which the watchdog must span at least
    two ``periods`` (e.g. 'sample periods').
    """
    if values['max_voltage'] > values['voltage_limit']:
        raise ValueError(f'max_voltage {values["max_voltage"]:g} V is above voltage_limit '
                         f'{values["voltage_limit"]:g} V')
    if values['command_timeout'] < 2.0 / rate:
        raise ValueError(f'command_timeout {values["command_timeout"]:g} s is shorter than 2 '
                         f'{periods} ({2.0 / rate:g} s at {rate:g} Hz)')
    return GuardLimits(values['max_voltage'], values['command_timeout'], values['slew_rate'])


@dataclass
class GuardCounters:
    """What the guard has done since it was created or reset."""

    accepted: int = 0
    refused: int = 0
    clamped: int = 0
    watchdog_trips: int = 0
    last_refusal: str = ''
    last_clamp: str = ''
    """The last clamped command: requested V, the V accepted and the limit."""


class VoltageGuard:
    """Turns voltage commands into the voltage an amplifier may apply."""

    def __init__(self, limits):
        """Start at 0 V with no command received."""
        self.limits = limits
        self.counters = GuardCounters()
        self._target = 0.0
        self._output = 0.0
        self._last_command_time = None
        self._output_time = None
        self._watchdog_tripped = False
        self._holds = set()
        self._shut_down = False
        self._stop = False
        self._stop_now = False          # whether the next update is a stop's first
        self._probe = 0.0

    @property
    def target(self):
        """The last accepted (and clamped) command, V."""
        return self._target

    @property
    def output(self):
        """The voltage most recently returned by ``update()``, V."""
        return self._output

    @property
    def probe(self):
        """The self-sensing probe's voltage in the last ``output``, V (0 while held)."""
        return self._probe

    @property
    def watchdog_tripped(self):
        """Whether the output is held at 0 V because commands stopped arriving."""
        return self._watchdog_tripped

    @property
    def holds(self):
        """The latched holds (reasons), sorted; empty when commands may pass."""
        return tuple(sorted(self._holds))

    @property
    def watchdog_deadline(self):
        """The time (s) after which the watchdog trips; inf if it cannot (no command, a hold)."""
        timeout = self.limits.command_timeout
        if (timeout is None or self._last_command_time is None or self._watchdog_tripped
                or self._holds or self._shut_down):
            return math.inf
        return self._last_command_time + timeout

    def set_limits(self, limits):
        """Change the limits; the present target is clamped to the new maximum."""
        self.limits = limits
        self._target = max(-limits.max_voltage, min(limits.max_voltage, self._target))

    def command(self, voltage, now):
        """
        Offer a commanded voltage (V) received at ``now`` (s).

        Returns True if accepted (possibly clamped), False if refused; a refused
        command changes nothing, not even the watchdog.
        """
        if self._shut_down or self._holds:
            reason = 'shut down' if self._shut_down else ', '.join(self.holds)
            return self.refuse(f'{reason}: the output stays at 0 V')
        if not is_finite_number(voltage):
            return self.refuse(f'non-finite or non-numeric command {voltage!r}')
        limit = self.limits.max_voltage
        if abs(voltage) > limit:
            self.counters.clamped += 1
            clamped = math.copysign(limit, voltage)
            self.counters.last_clamp = (f'{voltage:g} V clamped to {clamped:g} V (max_voltage '
                                        f'{limit:g} V)')
            voltage = clamped
        self.counters.accepted += 1
        self._stop = self._stop_now = False
        self._target = float(voltage)
        self._last_command_time = now
        self._watchdog_tripped = False
        return True

    def stop(self, now):
        """Command 0 V at ``now`` (s), reached at the next update whatever the slew limit."""
        accepted = self.command(0.0, now)
        self._stop = self._stop_now = accepted
        return accepted

    def refuse(self, reason):
        """Count a refused command and keep ``reason``; return False."""
        self.counters.refused += 1
        self.counters.last_refusal = reason
        return False

    def update(self, now, probe=0.0):
        """
        Return the voltage to apply from ``now`` (s) on, V.

        ``probe`` (V, the self-sensing probe's, doc/self_sensing.md) is added
        to the target before the slew limit and max_voltage while commands
        pass, a commanded stop included (0 V at once, then the probe within
        the slew limit); it is 0 V under a hold, the watchdog, after
        shutdown and before the first command.
        """
        self._probe = 0.0
        timeout = self.limits.command_timeout
        if timeout is not None and self._last_command_time is not None and (
                now - self._last_command_time > timeout) and not self._watchdog_tripped:
            self.counters.watchdog_trips += 1
            self._watchdog_tripped = True
        if self._shut_down or self._holds or self._watchdog_tripped or (
                timeout is not None and self._last_command_time is None):
            self._target = 0.0
            return self._emit(0.0, now)
        if probe and math.isfinite(probe):
            self._probe = float(probe)
        if self._stop:
            self._target = 0.0
        goal = self._target + self._probe
        rate = self.limits.slew_rate
        if rate > 0.0 and not self._stop_now:
            # The first output has no elapsed time to slew over: it stays at 0 V.
            elapsed = 0.0 if self._output_time is None else max(now - self._output_time, 0.0)
            step = rate * elapsed
            goal = max(self._output - step, min(self._output + step, goal))
        self._stop_now = False          # a stop: 0 V at once, whatever the slew limit
        limit = self.limits.max_voltage
        return self._emit(max(-limit, min(limit, goal)), now)

    def _emit(self, voltage, now):
        self._output = voltage
        self._output_time = now
        return voltage

    def hold(self, reason):
        """Latch a hold named ``reason``: 0 V from the next update, commands refused."""
        self._holds.add(reason)
        self._target = 0.0

    def release(self, reason):
        """Release the hold ``reason``; the output stays 0 V until a new command."""
        self._holds.discard(reason)
        self._last_command_time = None
        self._watchdog_tripped = False

    def shutdown(self):
        """Drop to 0 V at once and refuse every later command; returns 0.0."""
        self._shut_down = True
        self._target = self._output = self._probe = 0.0
        return 0.0

    def reset_counters(self):
        """Zero the counters (the target and the output stay)."""
        self.counters = GuardCounters()


def is_finite_number(value):
    """Whether ``value`` is a finite int or float (not a bool)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


class GuardBank:
    """One VoltageGuard per joint with the same limits, held, released and shut down together."""

    def __init__(self, limits, count):
        """``count`` guards with ``limits`` (GuardLimits), each at 0 V."""
        self.guards = [VoltageGuard(limits) for _ in range(count)]

    @classmethod
    def of(cls, guards):
        """Return the bank of existing VoltageGuards (a node's joints keep their own)."""
        bank = cls.__new__(cls)
        bank.guards = list(guards)
        return bank

    def __len__(self):
        """Return the number of joints."""
        return len(self.guards)

    def __getitem__(self, index):
        """Return joint ``index``'s VoltageGuard."""
        return self.guards[index]

    def __iter__(self):
        """Iterate over the guards, in the joints' order."""
        return iter(self.guards)

    @property
    def limits(self):
        """The limits every guard enforces."""
        return self.guards[0].limits

    @property
    def holds(self):
        """The holds latched on any guard, sorted."""
        return tuple(sorted({hold for guard in self.guards for hold in guard.holds}))

    def set_limits(self, limits):
        """Give every guard ``limits``."""
        for guard in self.guards:
            guard.set_limits(limits)

    def hold(self, reason):
        """Latch the hold ``reason`` on every guard."""
        for guard in self.guards:
            guard.hold(reason)

    def release(self, reason):
        """Release the hold ``reason`` on every guard."""
        for guard in self.guards:
            guard.release(reason)

    def command(self, voltages, now):
        """
        Offer one commanded voltage per joint (V) at ``now`` (s); return the refusals' reasons.

        All or none: a set with one non-finite value is refused by every
        guard.  ValueError for a set of the wrong length.
        """
        voltages = list(voltages)
        if len(voltages) != len(self.guards):
            raise ValueError(f'{len(voltages)} values for {len(self.guards)} joints')
        bad = [voltage for voltage in voltages if not is_finite_number(voltage)]
        if bad:
            reason = (f'non-finite or non-numeric command {bad[0]!r}' if len(voltages) == 1
                      else f'non-finite or non-numeric command {bad[0]!r} in {voltages!r}')
            return [reason for guard in self.guards if not guard.refuse(reason)]
        return [guard.counters.last_refusal for guard, voltage in zip(self.guards, voltages)
                if not guard.command(voltage, now)]

    def command_some(self, voltages, now):
        """Offer {joint index: voltage V} at ``now`` (s); return the refusals' reasons."""
        return [self.guards[index].counters.last_refusal for index, voltage in voltages.items()
                if not self.guards[index].command(voltage, now)]

    def update(self, now, probes=None):
        """Return each guard's voltage to apply from ``now`` (s) on, V (``probes``: V each)."""
        if probes is None:
            return [guard.update(now) for guard in self.guards]
        return [guard.update(now, probe) for guard, probe in zip(self.guards, probes)]

    @property
    def probes(self):
        """Each guard's probe voltage in its last output, V."""
        return [guard.probe for guard in self.guards]

    @property
    def watchdog_deadline(self):
        """The time (s) after which the first guard's watchdog trips; inf if none can."""
        return min(guard.watchdog_deadline for guard in self.guards)

    @property
    def watchdog_trips(self):
        """Watchdog trips of all the guards."""
        return sum(guard.counters.watchdog_trips for guard in self.guards)

    def shutdown(self):
        """0 V at once on every guard, for good."""
        for guard in self.guards:
            guard.shutdown()
