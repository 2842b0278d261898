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

A GuardBank guards several joints with the same limits: its JointGuards
keep their state in the bank's GuardStates, which updates every joint at
once (a sample of 50 joints passing their targets in a few list operations,
any other in one numpy pass), as separate VoltageGuards would.

Times are seconds on one monotonic clock chosen by the caller.
"""

from dataclasses import dataclass
import math

import numpy as np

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
                now > self._last_command_time + timeout) and not self._watchdog_tripped:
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


class _Column:
    """A VoltageGuard attribute that a JointGuard keeps in its bank's GuardStates list."""

    def __set_name__(self, owner, name):
        self.column = name.lstrip('_')

    def __get__(self, guard, owner=None):
        if guard is None:
            return self
        return getattr(guard.bank.state, self.column)[guard.index]

    def __set__(self, guard, value):
        getattr(guard.bank.state, self.column)[guard.index] = value


class JointGuard(VoltageGuard):
    """
    One joint's VoltageGuard in a GuardBank: its state is the bank's GuardStates at ``index``.

    It takes commands, holds and stops as a VoltageGuard does; its limits
    are the bank's (set_limits sets every joint's).
    """

    _target = _Column()
    _output = _Column()
    _probe = _Column()
    _last_command_time = _Column()
    _output_time = _Column()
    _watchdog_tripped = _Column()
    _stop = _Column()
    _stop_now = _Column()
    _shut_down = _Column()
    _holds = _Column()
    counters = _Column()

    def __init__(self, bank, index):
        """Joint ``index`` of the GuardBank ``bank``, whose GuardStates hold its state."""
        self.bank, self.index = bank, index

    limits = property(lambda self: self.bank.limits, doc="The bank's GuardLimits.")

    def set_limits(self, limits):
        """Give the bank (every joint) ``limits``."""
        self.bank.set_limits(limits)


class GuardStates:
    """
    The state of a GuardBank's guards, a list per attribute, and their update in one pass.

    The lists are what a JointGuard reads and writes (each VoltageGuard
    attribute of its joint at its index); update() takes the common sample
    (every guard passing its target) in a few list operations and any other
    in one numpy pass over every guard.
    """

    def __init__(self, count):
        """``count`` guards at 0 V with no command received."""
        self.target, self.output, self.probe = [0.0] * count, [0.0] * count, [0.0] * count
        self.last_command_time = [None] * count         # s; None: no command yet
        self.output_time = [None] * count               # s; None: no output yet
        self.watchdog_tripped, self.stop, self.stop_now, self.shut_down = (
            [False] * count for _ in range(4))
        self.holds = [set() for _ in range(count)]
        self.counters = [GuardCounters() for _ in range(count)]
        self.tripped = 0
        """Guards whose watchdog the last update() tripped."""

    def update(self, limits, now, probes=None):
        """Return every guard's output from ``now`` (s) on, V (a list), as VoltageGuard.update."""
        self.tripped = 0
        timeout, count = limits.command_timeout, len(self.target)
        if timeout is not None and (all(self.watchdog_tripped)
                                    or self.last_command_time.count(None) == count):
            # Every guard holds 0 V until a new command: tripped, or none yet.
            passing = [0.0] * count
            self.target[:] = passing
        elif (probes is None and not any(self.holds) and not any(self.watchdog_tripped)
              and not any(self.stop) and not any(self.stop_now) and not any(self.shut_down)
              and (limits.slew_rate == 0.0 or self.output == self.target)
              and (timeout is None or (None not in self.last_command_time
                                       and now <= min(self.last_command_time) + timeout))):
            # Every guard passes its target (within max_voltage: command() and
            # set_limits() clamp it): no hold, stop, probe, ramp or trip.
            passing = self.target
        else:
            return self._update_all(limits, now, probes)
        self.output[:] = passing
        self.probe[:] = [0.0] * count
        self.output_time[:] = [now] * count
        return list(passing)

    def _update_all(self, limits, now, probes):
        """update() for any state: one numpy pass over every guard."""
        count = len(self.target)
        last = np.array([math.nan if t is None else t for t in self.last_command_time])
        commanded = ~np.isnan(last)
        tripped = np.array(self.watchdog_tripped)
        timeout = limits.command_timeout
        if timeout is not None:
            with np.errstate(invalid='ignore'):
                trips = commanded & ~tripped & (now > last + timeout)
            for index in np.flatnonzero(trips):
                self.counters[index].watchdog_trips += 1
            self.tripped = int(trips.sum())
            tripped |= trips
        zero = np.array(self.shut_down) | np.array([bool(h) for h in self.holds]) | tripped
        if timeout is not None:
            zero |= ~commanded
        live = ~zero
        probe = np.zeros(count)
        if probes is not None:
            probes = np.asarray(probes, dtype=float)
            probing = live & np.isfinite(probes) & (probes != 0.0)
            probe[probing] = probes[probing]
        stop_now = np.array(self.stop_now)
        target = np.where(zero | (live & np.array(self.stop)), 0.0, self.target)
        goal = target + probe
        if limits.slew_rate > 0.0:
            # The first output has no elapsed time to slew over: it stays at 0 V.
            output = np.array(self.output)
            elapsed = np.array([0.0 if t is None else max(now - t, 0.0)
                                for t in self.output_time])
            step = limits.slew_rate * elapsed
            slewed = np.maximum(output - step, np.minimum(output + step, goal))
            goal = np.where(stop_now, goal, slewed)     # a stop: 0 V at once
        limit = limits.max_voltage
        output = np.where(live, np.maximum(-limit, np.minimum(limit, goal)), 0.0)
        self.target[:], self.output[:], self.probe[:] = (target.tolist(), output.tolist(),
                                                         probe.tolist())
        self.watchdog_tripped[:] = tripped.tolist()
        self.stop_now[:] = (stop_now & zero).tolist()
        self.output_time[:] = [now] * count
        return output.tolist()


class GuardBank:
    """
    One VoltageGuard per joint with the same limits, held, released and shut down together.

    A bank of ``count`` guards keeps their state in one GuardStates and
    updates them together (its guards are JointGuards); a bank of existing
    VoltageGuards (``of``) updates each in turn.
    """

    def __init__(self, limits, count):
        """``count`` guards with ``limits`` (GuardLimits), each at 0 V."""
        self._limits = limits
        self.state = GuardStates(count)
        """The guards' state (None for a bank of existing VoltageGuards)."""
        self.guards = [JointGuard(self, index) for index in range(count)]

    @classmethod
    def of(cls, guards):
        """Return the bank of existing VoltageGuards (a node's joints keep their own)."""
        bank = cls.__new__(cls)
        bank.guards = list(guards)
        bank.state, bank._tripped = None, 0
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
        return self.guards[0].limits if self.state is None else self._limits

    @property
    def holds(self):
        """The holds latched on any guard, sorted."""
        return tuple(sorted({hold for guard in self.guards for hold in guard.holds}))

    def set_limits(self, limits):
        """Give every guard ``limits``; each target is clamped to the new maximum."""
        if self.state is None:
            for guard in self.guards:
                guard.set_limits(limits)
            return
        self._limits = limits
        top = limits.max_voltage
        self.state.target[:] = [max(-top, min(top, target)) for target in self.state.target]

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
        if not self._accepts_all(voltages):
            return [guard.counters.last_refusal for guard, voltage in zip(self.guards, voltages)
                    if not guard.command(voltage, now)]
        state, count = self.state, len(voltages)
        for counters in state.counters:           # each accepted as VoltageGuard.command
            counters.accepted += 1
        state.stop[:] = state.stop_now[:] = state.watchdog_tripped[:] = [False] * count
        state.target[:] = [float(voltage) for voltage in voltages]
        state.last_command_time[:] = [now] * count
        return []

    def command_each(self, voltages, times):
        """
        Offer joint i voltages[i] (V; None: nothing) received at times[i] (s); return refusals.

        Each is taken as its VoltageGuard's command() takes it.
        """
        offered = [(index, voltage, now) for index, (voltage, now)
                   in enumerate(zip(voltages, times)) if voltage is not None]
        if not self._accepts_all([voltage for _, voltage, _ in offered]):
            return [self.guards[index].counters.last_refusal for index, voltage, now in offered
                    if not self.guards[index].command(voltage, now)]
        state = self.state
        for index, voltage, now in offered:     # accepted as VoltageGuard.command
            state.counters[index].accepted += 1
            state.stop[index] = state.stop_now[index] = state.watchdog_tripped[index] = False
            state.target[index] = float(voltage)
            state.last_command_time[index] = now
        return []

    def _accepts_all(self, voltages):
        """Whether every guard of its own state takes ``voltages`` (V) as they are, unclamped."""
        state, top = self.state, self.limits.max_voltage
        return state is not None and not any(state.holds) and not any(state.shut_down) and all(
            is_finite_number(voltage) and -top <= voltage <= top for voltage in voltages)

    def command_some(self, voltages, now):
        """Offer {joint index: voltage V} at ``now`` (s); return the refusals' reasons."""
        return [self.guards[index].counters.last_refusal for index, voltage in voltages.items()
                if not self.guards[index].command(voltage, now)]

    def update(self, now, probes=None):
        """Return each guard's voltage to apply from ``now`` (s) on, V (``probes``: V each)."""
        if self.state is not None:
            return self.state.update(self._limits, now, probes)
        tripped = [guard.watchdog_tripped for guard in self.guards]
        outputs = [guard.update(now, probe) for guard, probe
                   in zip(self.guards, [0.0] * len(self.guards) if probes is None else probes)]
        self._tripped = sum(guard.watchdog_tripped and not before
                            for guard, before in zip(self.guards, tripped))
        return outputs

    @property
    def tripped(self):
        """Guards whose watchdog the last update() tripped."""
        return self.state.tripped if self.state is not None else self._tripped

    @property
    def outputs(self):
        """Each guard's last output, V."""
        if self.state is None:
            return [guard.output for guard in self.guards]
        return list(self.state.output)

    @property
    def probes(self):
        """Each guard's probe voltage in its last output, V."""
        if self.state is None:
            return [guard.probe for guard in self.guards]
        return list(self.state.probe)

    @property
    def held(self):
        """Whether each guard holds 0 V for a latched hold."""
        if self.state is None:
            return [bool(guard.holds) for guard in self.guards]
        return [bool(holds) for holds in self.state.holds]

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
