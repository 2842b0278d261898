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

The rules are stated once, in GuardStates (the state of one or more guards
with the same limits, a list per attribute): ``accept()`` for a command
taken, ``update_guard()`` for one guard's output.  A VoltageGuard is one
guard of a GuardStates of its own; a GuardBank guards several joints, its
JointGuards the guards of one GuardStates, updated together (a sample of
every guard passing its target in a few list operations, any other by
update_guard() on each guard in turn).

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


def _watchdog_deadline(last_command_time, timeout):
    """
    Return the watchdog's deadline, s: it trips at the first update with now > it.

    ``last_command_time`` (s) is None before a command (or since a release),
    ``timeout`` (s) None for a guard without a watchdog: inf, no trip.
    """
    if last_command_time is None or timeout is None:
        return math.inf
    return last_command_time + timeout


class GuardStates:
    """
    The state of one or more voltage guards, a list per attribute, and the rules that update it.

    Guard ``index`` is element ``index`` of every list; a VoltageGuard is
    one index of a GuardStates (its own of one, or its GuardBank's).  The
    rules are stated here once: ``accept()`` takes a command (its watchdog
    deadline from ``_watchdog_deadline()``; ``accept_each()`` and
    ``accept_all()`` take several), ``update_guard()`` gives one guard's
    output (watchdog, holds, probe, stop, slew limit, max_voltage), and
    ``update()`` applies it to every guard, taking the common sample (every
    guard passing its target) in a few list operations.
    """

    def __init__(self, limits, count):
        """``count`` guards with ``limits`` (GuardLimits) at 0 V, with no command received."""
        self.limits = limits
        """The GuardLimits every guard enforces."""
        self.target, self.output, self.probe = [0.0] * count, [0.0] * count, [0.0] * count
        self.last_command_time = [None] * count         # s; None: no command yet
        self.deadline = [math.inf] * count              # s; _watchdog_deadline()
        self.output_time = [None] * count               # s; None: no output yet
        self.watchdog_tripped, self.shut_down = [False] * count, [False] * count
        self.stop_now = [False] * count     # whether the next update is a stop's first
        self.holds = [set() for _ in range(count)]
        self.counters = [GuardCounters() for _ in range(count)]
        self.tripped = 0
        """Guards whose watchdog the last update() tripped."""

    def set_limits(self, limits):
        """Enforce ``limits`` from now on; each target is clamped to the new maximum."""
        self.limits, top = limits, limits.max_voltage
        self.target[:] = [max(-top, min(top, target)) for target in self.target]
        self.deadline[:] = [_watchdog_deadline(last, limits.command_timeout)
                            for last in self.last_command_time]

    def set_command_time(self, index, now):
        """Set guard ``index``'s last command time to ``now`` (s; None: none), and its deadline."""
        self.last_command_time[index] = now
        self.deadline[index] = _watchdog_deadline(now, self.limits.command_timeout)

    def accept(self, index, voltage, now):
        """Take guard ``index``'s ``voltage`` (V, finite, within max_voltage) at ``now`` (s)."""
        self.counters[index].accepted += 1
        self.stop_now[index] = self.watchdog_tripped[index] = False
        self.target[index] = float(voltage)
        self.last_command_time[index] = now
        self.deadline[index] = _watchdog_deadline(now, self.limits.command_timeout)

    def accept_each(self, offered):
        """accept() each (index, voltage V, time s) of ``offered``."""
        timeout = self.limits.command_timeout
        for index, voltage, now in offered:
            self.counters[index].accepted += 1
            self.stop_now[index] = self.watchdog_tripped[index] = False
            self.target[index] = float(voltage)
            self.last_command_time[index] = now
            self.deadline[index] = _watchdog_deadline(now, timeout)

    def accept_all(self, voltages, now):
        """accept() one voltage per guard (V, finite, within max_voltage) at ``now`` (s)."""
        count = len(voltages)
        for counters in self.counters:
            counters.accepted += 1
        self.stop_now[:] = self.watchdog_tripped[:] = [False] * count
        self.target[:] = [float(voltage) for voltage in voltages]
        self.last_command_time[:] = [now] * count
        self.deadline[:] = [_watchdog_deadline(now, self.limits.command_timeout)] * count

    def update_guard(self, index, now, probe=0.0):
        """
        Return guard ``index``'s voltage to apply from ``now`` (s) on, V.

        ``probe`` (V, the self-sensing probe's, doc/self_sensing.md) is added
        to the target before the slew limit and max_voltage while commands
        pass, a commanded stop included (0 V at once, then the probe within
        the slew limit); it is 0 V under a hold, the watchdog, after
        shutdown and before the first command.
        """
        limits, tripped = self.limits, self.watchdog_tripped[index]
        if not tripped and now > self.deadline[index]:
            self.counters[index].watchdog_trips += 1
            self.watchdog_tripped[index] = tripped = True
        if tripped or self.holds[index] or (self.last_command_time[index] is None and (
                limits.command_timeout is not None)) or self.shut_down[index]:
            self.output_time[index] = now
            self.target[index] = self.probe[index] = self.output[index] = 0.0
            return 0.0
        elapsed_from, self.output_time[index] = self.output_time[index], now
        probe = float(probe) if probe and math.isfinite(probe) else 0.0
        self.probe[index] = probe
        goal = self.target[index] + probe
        rate = limits.slew_rate
        if self.stop_now[index]:
            self.stop_now[index] = False        # a stop: 0 V at once, whatever the slew limit
        elif rate > 0.0:
            # The first output has no elapsed time to slew over: it stays at 0 V.
            output = self.output[index]
            step = 0.0 if elapsed_from is None else rate * max(now - elapsed_from, 0.0)
            goal = max(output - step, min(output + step, goal))
        limit = limits.max_voltage
        self.output[index] = output = max(-limit, min(limit, goal))
        return output

    def update(self, now, probes=None):
        """Return each guard's update_guard() from ``now`` (s) on, V (``probes``: V each)."""
        self.tripped, limits = 0, self.limits
        timeout, count = limits.command_timeout, len(self.target)
        if timeout is not None and (all(self.watchdog_tripped)
                                    or self.last_command_time.count(None) == count):
            # update_guard() gives every guard 0 V and trips none: tripped, or no command yet.
            passing = [0.0] * count
            self.target[:] = passing
        elif (probes is None and not any(self.holds) and not any(self.watchdog_tripped)
              and not any(self.stop_now) and not any(self.shut_down)
              and (limits.slew_rate == 0.0 or self.output == self.target)
              and (timeout is None or None not in self.last_command_time)
              and not now > min(self.deadline)):
            # update_guard() passes every guard's target (within max_voltage:
            # accept() and set_limits() clamp it): no hold, stop, probe, ramp or trip.
            passing = self.target
        else:
            return self._update_each(now, [0.0] * count if probes is None else probes)
        self.output[:] = passing
        self.probe[:] = [0.0] * count
        self.output_time[:] = [now] * count
        return list(passing)

    def _update_each(self, now, probes):
        """Return update_guard() of each guard in turn, V (``probes``: V each)."""
        before = self.watchdog_tripped.count(True)
        outputs = [self.update_guard(index, now, probe)
                   for index, probe in enumerate(probes)]
        self.tripped = self.watchdog_tripped.count(True) - before
        return outputs


class VoltageGuard:
    """
    Turns voltage commands into the voltage an amplifier may apply.

    Its state is one guard of a GuardStates (a GuardStates of its own; a
    JointGuard's is its GuardBank's), whose update_guard() gives its output.
    """

    def __init__(self, limits):
        """Start at 0 V with no command received, enforcing ``limits`` (GuardLimits)."""
        self._states, self._index = GuardStates(limits, 1), 0

    limits = property(lambda self: self._states.limits, doc='The GuardLimits enforced.')

    counters = property(lambda self: self._states.counters[self._index],
                        doc='The GuardCounters.')
    target = property(lambda self: self._states.target[self._index],
                      doc='The last accepted (and clamped) command, V.')
    output = property(lambda self: self._states.output[self._index],
                      doc='The voltage most recently returned by ``update()``, V.')
    probe = property(lambda self: self._states.probe[self._index],
                     doc="The self-sensing probe's voltage in the last ``output``, V (0 if held).")
    watchdog_tripped = property(
        lambda self: self._states.watchdog_tripped[self._index],
        doc='Whether the output is held at 0 V because commands stopped arriving.')

    @property
    def holds(self):
        """The latched holds (reasons), sorted; empty when commands may pass."""
        return tuple(sorted(self._states.holds[self._index]))

    @property
    def watchdog_deadline(self):
        """The time (s) after which the watchdog trips; inf if it cannot (no command, a hold)."""
        states, index = self._states, self._index
        if states.watchdog_tripped[index] or states.holds[index] or states.shut_down[index]:
            return math.inf
        return states.deadline[index]

    def set_limits(self, limits):
        """Change the limits (a JointGuard: every joint's); targets are clamped to the maximum."""
        self._states.set_limits(limits)

    def command(self, voltage, now):
        """
        Offer a commanded voltage (V) received at ``now`` (s).

        Returns True if accepted (possibly clamped), False if refused; a refused
        command changes nothing, not even the watchdog.
        """
        states, index = self._states, self._index
        if states.shut_down[index] or states.holds[index]:
            reason = 'shut down' if states.shut_down[index] else ', '.join(self.holds)
            return self.refuse(f'{reason}: the output stays at 0 V')
        if not is_finite_number(voltage):
            return self.refuse(f'non-finite or non-numeric command {voltage!r}')
        limit = states.limits.max_voltage
        if abs(voltage) > limit:
            counters = states.counters[index]
            counters.clamped += 1
            clamped = math.copysign(limit, voltage)
            counters.last_clamp = (f'{voltage:g} V clamped to {clamped:g} V (max_voltage '
                                   f'{limit:g} V)')
            voltage = clamped
        states.accept(index, voltage, now)
        return True

    def stop(self, now):
        """Command 0 V at ``now`` (s), reached at the next update whatever the slew limit."""
        accepted = self.command(0.0, now)
        self._states.stop_now[self._index] = accepted
        return accepted

    def refuse(self, reason):
        """Count a refused command and keep ``reason``; return False."""
        counters = self._states.counters[self._index]
        counters.refused += 1
        counters.last_refusal = reason
        return False

    def update(self, now, probe=0.0):
        """Return the voltage to apply from ``now`` (s) on, V: GuardStates.update_guard()."""
        return self._states.update_guard(self._index, now, probe)

    def hold(self, reason):
        """Latch a hold named ``reason``: 0 V from the next update, commands refused."""
        self._states.holds[self._index].add(reason)
        self._states.target[self._index] = 0.0

    def release(self, reason):
        """Release the hold ``reason``; the output stays 0 V until a new command."""
        states, index = self._states, self._index
        states.holds[index].discard(reason)
        states.set_command_time(index, None)
        states.watchdog_tripped[index] = False

    def shutdown(self):
        """Drop to 0 V at once and refuse every later command; returns 0.0."""
        states, index = self._states, self._index
        states.shut_down[index] = True
        states.target[index] = states.output[index] = states.probe[index] = 0.0
        return 0.0

    def reset_counters(self):
        """Zero the counters (the target and the output stay)."""
        self._states.counters[self._index] = GuardCounters()


def is_finite_number(value):
    """Whether ``value`` is a finite int or float (not a bool)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


class JointGuard(VoltageGuard):
    """
    One joint's VoltageGuard in a GuardBank: guard ``index`` of the bank's GuardStates.

    It takes commands, holds and stops as a VoltageGuard does; its limits
    are the bank's (set_limits sets every joint's).
    """

    def __init__(self, bank, index):
        """Joint ``index`` of the GuardBank ``bank``, whose GuardStates hold its state."""
        self.bank, self._states, self._index = bank, bank.state, index


class GuardBank:
    """
    One VoltageGuard per joint with the same limits, held, released and shut down together.

    A bank of ``count`` guards keeps their state in one GuardStates and
    updates them together (its guards are JointGuards); a bank of existing
    VoltageGuards (``of``) updates each in turn.
    """

    def __init__(self, limits, count):
        """``count`` guards with ``limits`` (GuardLimits), each at 0 V."""
        self.state = GuardStates(limits, count)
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
        return self.guards[0].limits if self.state is None else self.state.limits

    @property
    def holds(self):
        """The holds latched on any guard, sorted."""
        return tuple(sorted({hold for guard in self.guards for hold in guard.holds}))

    def set_limits(self, limits):
        """Give every guard ``limits``; each target is clamped to the new maximum."""
        if self.state is None:
            for guard in self.guards:
                guard.set_limits(limits)
        else:
            self.state.set_limits(limits)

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
        self.state.accept_all(voltages, now)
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
        self.state.accept_each(offered)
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
            return self.state.update(now, probes)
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
