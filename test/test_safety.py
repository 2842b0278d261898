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

"""The safety layer, the sensor model and the simulated backend, without ROS."""

import math

import numpy as np
import pytest

from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import StrokeSensor
from hasel_ros.safety import (
    EMERGENCY_STOP,
    GuardBank,
    GuardCounters,
    GuardLimits,
    MAX_COMMAND_TIMEOUT,
    VOLTAGE_CEILING,
    VoltageGuard,
)


def guard(max_voltage=10000.0, command_timeout=0.5, slew_rate=0.0):
    return VoltageGuard(GuardLimits(max_voltage, command_timeout, slew_rate))


def test_non_finite_commands_never_reach_the_output():
    voltage_guard = guard()
    assert voltage_guard.command(4000.0, now=0.0)
    for bad in (math.nan, math.inf, -math.inf, None, '5000', True):
        assert not voltage_guard.command(bad, now=0.1)
    assert voltage_guard.update(0.2) == 4000.0
    assert voltage_guard.counters.refused == 6 and voltage_guard.counters.accepted == 1


@pytest.mark.parametrize('bad', [math.inf, -math.inf, math.nan])
def test_a_non_finite_command_is_refused_as_what_it_is(bad):
    bank = GuardBank(GuardLimits(max_voltage=5000.0, command_timeout=1.0), 1)
    assert bank.command([bad], 0.0) == [f'non-finite or non-numeric command {bad!r}']
    assert bank.update(0.0) == [0.0] and bank[0].counters.refused == 1


def test_large_commands_are_clamped_with_their_sign():
    voltage_guard = guard(max_voltage=8000.0)
    voltage_guard.command(-12000.0, now=0.0)
    assert voltage_guard.update(0.0) == -8000.0
    assert voltage_guard.counters.clamped == 1
    assert voltage_guard.counters.last_clamp == ('-12000 V clamped to -8000 V (max_voltage '
                                                 '8000 V)')
    voltage_guard.set_limits(GuardLimits(5000.0, 0.5))
    assert voltage_guard.update(0.1) == -5000.0


def test_watchdog_trips_once_and_recovers_on_a_new_command():
    voltage_guard = guard(command_timeout=0.5)
    assert voltage_guard.update(10.0) == 0.0 and voltage_guard.counters.watchdog_trips == 0
    voltage_guard.command(6000.0, now=10.0)
    assert voltage_guard.update(10.5) == 6000.0
    assert voltage_guard.update(10.51) == 0.0 and voltage_guard.watchdog_tripped
    assert voltage_guard.update(11.0) == 0.0
    assert voltage_guard.counters.watchdog_trips == 1
    voltage_guard.command(6000.0, now=11.0)
    assert voltage_guard.update(11.0) == 6000.0 and not voltage_guard.watchdog_tripped


def test_slew_rate_limits_the_output():
    voltage_guard = guard(command_timeout=None, slew_rate=1000.0)
    voltage_guard.command(6000.0, now=0.0)
    assert voltage_guard.update(0.0) == 0.0           # the first output does not jump
    outputs = [voltage_guard.update(0.001 * k) for k in range(1, 8001)]
    assert outputs[999] == pytest.approx(1000.0) and outputs[-1] == 6000.0
    assert max(abs(b - a) for a, b in zip(outputs, outputs[1:])) <= 1.0 + 1e-9


def test_shutdown_holds_zero_volts():
    voltage_guard = guard(command_timeout=None, slew_rate=10.0)
    voltage_guard.command(6000.0, now=0.0)
    voltage_guard.update(1000.0)
    assert voltage_guard.shutdown() == 0.0 and voltage_guard.update(1000.1) == 0.0
    assert not voltage_guard.command(100.0, now=1000.2)
    assert voltage_guard.update(1000.3) == 0.0


@pytest.mark.parametrize('limits', [
    (0.0, 0.5, 0.0), (math.inf, 0.5, 0.0), (1000.0, -1.0, 0.0), (1000.0, 0.5, math.nan),
    (VOLTAGE_CEILING * 1.0001, 0.5, 0.0), (5e4, 0.5, 0.0),       # above the hard ceiling
    (1000.0, 0.0, 0.0), (1000.0, MAX_COMMAND_TIMEOUT * 1.01, 0.0), (1000.0, 3600.0, 0.0),
    (1000.0, math.inf, 0.0)])                                   # no watchdog "off"
def test_useless_limits_are_refused(limits):
    with pytest.raises(ValueError):
        GuardLimits(*limits)


def test_the_ceiling_and_the_longest_watchdog_are_allowed():
    limits = GuardLimits(VOLTAGE_CEILING, MAX_COMMAND_TIMEOUT)
    assert (limits.max_voltage, limits.command_timeout) == (10000.0, 2.0)


def slewed_guard_at(volts):
    """Return a guard with a slow slew limit that has reached ``volts`` at t = 100 s."""
    voltage_guard = guard(command_timeout=0.5, slew_rate=100.0)
    for k in range(1001):
        voltage_guard.command(volts, now=0.1 * k)
        voltage_guard.update(0.1 * k)
    assert voltage_guard.output == volts
    return voltage_guard


def test_every_stop_gives_zero_volts_at_once_whatever_the_slew_limit():
    watchdog = slewed_guard_at(6000.0)
    assert watchdog.update(100.0 + 0.501) == 0.0 and watchdog.watchdog_tripped
    held = slewed_guard_at(6000.0)
    held.hold(EMERGENCY_STOP)
    assert held.update(100.001) == 0.0
    shut = slewed_guard_at(-6000.0)
    shut.shutdown()
    assert shut.update(100.001) == 0.0


def test_a_hold_refuses_commands_until_released_then_ramps_up_from_zero():
    voltage_guard = slewed_guard_at(6000.0)
    voltage_guard.hold(EMERGENCY_STOP)
    voltage_guard.hold('disabled')
    assert voltage_guard.holds == ('disabled', EMERGENCY_STOP)
    refused = voltage_guard.counters.refused
    assert not voltage_guard.command(6000.0, now=100.1)
    assert voltage_guard.counters.refused == refused + 1
    assert 'emergency stop' in voltage_guard.counters.last_refusal
    assert voltage_guard.update(100.2) == 0.0
    voltage_guard.release(EMERGENCY_STOP)
    assert not voltage_guard.command(6000.0, now=100.3)          # still disabled
    voltage_guard.release('disabled')
    assert voltage_guard.update(100.4) == 0.0                     # no command since
    assert voltage_guard.counters.watchdog_trips == 0
    assert voltage_guard.command(6000.0, now=100.5)
    assert voltage_guard.update(100.6) == pytest.approx(20.0)     # 100 V/s from 0 V at 100.4 s


def test_sensor_noise_is_seeded_and_quantized():
    readings = [StrokeSensor(1e-5, 0.0, seed=1).measure(1e-3) for _ in range(2)]
    assert readings[0] == readings[1] != 1e-3
    assert StrokeSensor(1e-5, 0.0, seed=2).measure(1e-3) != readings[0]
    quantized = StrokeSensor(0.0, 1e-4).measure(1.234e-3)
    assert quantized == pytest.approx(1.2e-3, abs=1e-12)
    noisy = StrokeSensor(1e-5, 0.0, seed=3)
    samples = [noisy.measure(0.0) for _ in range(4000)]
    assert sum(samples) / len(samples) == pytest.approx(0.0, abs=1e-6)
    assert math.sqrt(sum(x * x for x in samples) / len(samples)) == pytest.approx(1e-5, rel=0.05)


def test_units_in_series_add_their_strokes(viscous):
    single, stack = SimulatedBackend(viscous), SimulatedBackend(viscous, units_in_series=3)
    for backend in (single, stack):
        backend.apply(6000.0)
    for k in range(1, 301):
        one, three = single.read(k * 1e-3), stack.read(k * 1e-3)
    assert three.stroke == pytest.approx(3 * one.stroke) and one.stroke > 0.0
    assert three.velocity == pytest.approx(3 * one.velocity)
    with pytest.raises(ValueError):
        SimulatedBackend(viscous, units_in_series=0)


def test_backend_reset_restarts_from_rest_on_the_same_clock(viscous):
    backend = SimulatedBackend(viscous)
    backend.apply(6000.0)
    moved = backend.read(0.5).stroke
    backend.reset()
    assert backend.read(0.5).stroke == 0.0
    backend.apply(6000.0)
    assert backend.read(1.0).stroke == pytest.approx(moved, rel=1e-9)


def test_a_commanded_stop_is_not_slewed_and_the_next_command_ramps_from_zero():
    voltage_guard = slewed_guard_at(6000.0)
    assert voltage_guard.stop(now=100.0)
    assert voltage_guard.update(100.001) == 0.0 and voltage_guard.counters.watchdog_trips == 0
    assert voltage_guard.command(6000.0, now=100.002)
    assert voltage_guard.update(100.011) == pytest.approx(1.0)      # 100 V/s from 0 V


def test_a_guard_bank_holds_and_refuses_a_set_together():
    bank = GuardBank(GuardLimits(max_voltage=5000.0, command_timeout=1.0), 3)
    assert bank.command([100.0, 200.0, 9000.0], 0.0) == []
    assert bank.update(0.0) == [100.0, 200.0, 5000.0]
    assert bank.command([1.0, math.inf, 3.0], 0.1) == [     # all or none, saying which
        'non-finite or non-numeric command inf in [1.0, inf, 3.0]'] * 3
    assert bank.update(0.1) == [100.0, 200.0, 5000.0]
    with pytest.raises(ValueError, match='2 values for 3 joints'):
        bank.command([1.0, 2.0], 0.2)
    bank[1].hold('finished')                            # one joint's own hold
    bank.hold(EMERGENCY_STOP)
    assert bank.holds == (EMERGENCY_STOP, 'finished')
    assert bank.update(0.3) == [0.0, 0.0, 0.0]
    bank.release(EMERGENCY_STOP)
    assert bank.holds == ('finished',)
    assert bank.command([1.0, 2.0, 3.0], 0.4) == [bank[1].counters.last_refusal]
    assert bank.update(0.4) == [1.0, 0.0, 3.0]
    bank.shutdown()
    assert bank.update(0.5) == [0.0, 0.0, 0.0]


class ReferenceGuard:
    """The guard's rules (hasel_ros.safety's docstring) written plainly, for one guard."""

    def __init__(self, limits):
        self.limits, self.counters = limits, GuardCounters()
        self.target = self.output = self.probe = 0.0
        self.commanded_at = self.output_at = None
        self.watchdog_tripped = self.shut = self.stopped = self.stop_first = False
        self.latched = set()

    holds = property(lambda self: tuple(sorted(self.latched)))

    @property
    def watchdog_deadline(self):
        """The time (s) after which the watchdog trips; inf if it cannot."""
        timeout = self.limits.command_timeout
        if (timeout is None or self.commanded_at is None or self.watchdog_tripped
                or self.latched or self.shut):
            return math.inf
        return self.commanded_at + timeout

    def set_limits(self, limits):
        """Change the limits and clamp the target to the new maximum."""
        self.limits = limits
        self.target = min(max(self.target, -limits.max_voltage), limits.max_voltage)

    def refuse(self, reason):
        """Count a refusal for ``reason``; return False."""
        self.counters.refused += 1
        self.counters.last_refusal = reason
        return False

    def command(self, voltage, now):
        """Refuse under a hold or shutdown and a non-finite value, else clamp and take it."""
        if self.shut or self.latched:
            reason = 'shut down' if self.shut else ', '.join(self.holds)
            return self.refuse(f'{reason}: the output stays at 0 V')
        if isinstance(voltage, bool) or not isinstance(voltage, (int, float)) or not (
                math.isfinite(voltage)):
            return self.refuse(f'non-finite or non-numeric command {voltage!r}')
        top = self.limits.max_voltage
        if abs(voltage) > top:
            clamped = top if voltage > 0 else -top
            self.counters.clamped += 1
            self.counters.last_clamp = (f'{voltage:g} V clamped to {clamped:g} V '
                                        f'(max_voltage {top:g} V)')
            voltage = clamped
        self.counters.accepted += 1
        self.target, self.commanded_at = float(voltage), now
        self.stopped = self.stop_first = self.watchdog_tripped = False
        return True

    def stop(self, now):
        """Command 0 V, reached at the next update whatever the slew limit."""
        self.stopped = self.stop_first = self.command(0.0, now)
        return self.stopped

    def hold(self, reason):
        """Latch ``reason``: 0 V, commands refused."""
        self.latched.add(reason)
        self.target = 0.0

    def release(self, reason):
        """Release ``reason``; 0 V until a new command."""
        self.latched.discard(reason)
        self.commanded_at, self.watchdog_tripped = None, False

    def shutdown(self):
        """0 V for good."""
        self.shut, self.target, self.output, self.probe = True, 0.0, 0.0, 0.0

    def update(self, now, probe=0.0):
        """Watchdog, 0 V states, stop, probe, slew limit, max_voltage: the output from now on."""
        timeout = self.limits.command_timeout
        if (timeout is not None and self.commanded_at is not None
                and not self.watchdog_tripped and now > self.commanded_at + timeout):
            self.counters.watchdog_trips += 1
            self.watchdog_tripped = True
        previous_at, self.output_at, self.probe = self.output_at, now, 0.0
        if (self.shut or self.latched or self.watchdog_tripped
                or (timeout is not None and self.commanded_at is None)):
            self.target = self.output = 0.0
            return 0.0
        if self.stopped:
            self.target = 0.0
        if probe != 0.0 and math.isfinite(probe):
            self.probe = probe
        goal = self.target + self.probe
        if self.stop_first:
            self.stop_first = False
        elif self.limits.slew_rate > 0.0:
            elapsed = 0.0 if previous_at is None else max(now - previous_at, 0.0)
            step = self.limits.slew_rate * elapsed
            goal = min(max(goal, self.output - step), self.output + step)
        self.output = min(max(goal, -self.limits.max_voltage), self.limits.max_voltage)
        return self.output


def test_a_stop_skips_the_slew_limit_for_one_update_only_in_a_bank_as_in_a_guard():
    """A stop's 0 V ends its exemption from the slew limit, even when every guard passed."""
    limits = GuardLimits(max_voltage=5000.0, command_timeout=1.0)
    bank, separate = GuardBank(limits, 2), [VoltageGuard(limits) for _ in range(2)]
    for guards in (bank, separate):
        assert GuardBank.of(guards).command([3000.0, 3000.0], 0.0) == []
        assert [g.update(0.0) for g in guards] == [3000.0, 3000.0]
        assert guards[0].stop(0.001)
    assert bank.update(0.001) == [g.update(0.001) for g in separate] == [0.0, 3000.0]
    ramped = GuardLimits(max_voltage=5000.0, command_timeout=1.0, slew_rate=1000.0)
    bank.set_limits(ramped)
    for g in separate:
        g.set_limits(ramped)
    outputs = [g.update(0.002, probe) for g, probe in zip(separate, [100.0, 0.0])]
    assert bank.update(0.002, [100.0, 0.0]) == outputs == [pytest.approx(1.0), 3000.0]


def test_a_new_command_timeout_applies_to_the_last_command_taken():
    """The watchdog's deadline follows set_limits: a guard's and each joint's of a bank."""
    voltage_guard, bank = VoltageGuard(GuardLimits(5000.0, 2.0)), GuardBank(GuardLimits(
        5000.0, 2.0), 2)
    assert voltage_guard.command(1000.0, 10.0) and bank.command([1000.0, 2000.0], 10.0) == []
    assert voltage_guard.watchdog_deadline == bank.watchdog_deadline == 12.0
    for guards in (voltage_guard, bank):
        guards.set_limits(GuardLimits(5000.0, 0.5))
    assert voltage_guard.watchdog_deadline == bank[1].watchdog_deadline == 10.5
    assert voltage_guard.update(10.5) == 1000.0 and bank.update(10.5) == [1000.0, 2000.0]
    assert voltage_guard.update(10.6) == 0.0 and bank.update(10.6) == [0.0, 0.0]
    assert bank.tripped == 2 and voltage_guard.counters.watchdog_trips == 1
    assert voltage_guard.command(1.0, 11.0) and voltage_guard.watchdog_deadline == 11.5
    voltage_guard.shutdown()
    assert voltage_guard.watchdog_deadline == math.inf
    bank.set_limits(GuardLimits(5000.0, None))          # no watchdog
    assert bank.command([1.0, 2.0], 11.0) == [] and bank.watchdog_deadline == math.inf
    assert bank.update(100.0) == [1.0, 2.0]


@pytest.mark.parametrize('offer', ['command', 'set', 'each'])
def test_a_command_after_a_stop_ramps_under_the_slew_limit(offer):
    """A command taken after a stop ends its exemption from the slew limit, however offered."""
    bank = GuardBank(GuardLimits(max_voltage=5000.0, command_timeout=1.0, slew_rate=1000.0), 2)
    assert bank.command([0.0, 0.0], 0.0) == [] and bank.update(0.0) == [0.0, 0.0]
    assert bank[0].stop(0.001)
    if offer == 'command':
        assert bank[0].command(3000.0, 0.001)
    elif offer == 'set':
        assert bank.command([3000.0, 0.0], 0.001) == []
    else:
        assert bank.command_each([3000.0, None], [0.001, 0.001]) == []
    assert bank.update(0.002) == [pytest.approx(2.0), 0.0]      # 1000 V/s from 0 V at 0 s


def guard_states(guards):
    """Return what each guard shows: output, target, probe, trip, holds and counters."""
    return [(g.output, g.target, g.probe, g.watchdog_tripped, g.holds, g.watchdog_deadline,
             g.counters) for g in guards]


def offer_at_random(random, now, bank, separate, reference):
    """Offer one random command, stop, hold, release or limits to all three forms (or none)."""
    count, limits = len(bank), bank.limits
    action, joint = random.integers(16), int(random.integers(count))  # > 10: none
    voltages = (random.uniform(-5500.0, 5500.0, count).round(1)).tolist()
    if action < 4:
        refusals = [g.counters.last_refusal for g, v in zip(reference, voltages)
                    if not g.command(v, now)]
        assert bank.command(voltages, now) == refusals
        assert [g.counters.last_refusal for g, v in zip(separate, voltages)
                if not g.command(v, now)] == refusals
    elif action == 4:
        accepted = reference[joint].command(voltages[0], now)
        assert bank[joint].command(voltages[0], now) == accepted
        assert separate[joint].command(voltages[0], now) == accepted
    elif action == 5:
        stopped = reference[joint].stop(now)
        assert bank[joint].stop(now) == separate[joint].stop(now) == stopped
    elif action == 10:          # the plant's controller: some joints, each its own time
        offered = [v if random.integers(3) else None for v in voltages]
        times = [now - float(random.choice([0.0, 0.002])) for _ in range(count)]
        refusals = [g.counters.last_refusal for g, v, t in zip(reference, offered, times)
                    if v is not None and not g.command(v, t)]
        assert bank.command_each(offered, times) == refusals
        assert [g.counters.last_refusal for g, v, t in zip(separate, offered, times)
                if v is not None and not g.command(v, t)] == refusals
    elif action in (6, 7):
        reason, every = ('a', 'b')[action - 6], bool(random.integers(2))
        for guards in (bank, separate, reference):
            for g in (guards if every else [guards[joint]]):
                g.hold(reason)
    elif action == 8:
        reason = ('a', 'b')[int(random.integers(2))]
        for g in [bank] + separate + reference:
            g.release(reason)
    elif action == 9:
        timeout = random.choice([limits.command_timeout, limits.command_timeout, 0.2, None])
        limits = GuardLimits(float(random.choice([2000.0, 5000.0])), timeout,
                             float(random.choice([limits.slew_rate, 0.0, 2e5])))
        bank.set_limits(limits)
        for g in separate + reference:
            g.set_limits(limits)


@pytest.mark.parametrize('slew_rate', [0.0, 2e5])
@pytest.mark.parametrize('command_timeout', [0.05, None])
def test_guards_and_a_guard_bank_follow_the_plain_rules(slew_rate, command_timeout):
    """A bank and separate VoltageGuards give what ReferenceGuards give, step by step."""
    limits = GuardLimits(max_voltage=5000.0, command_timeout=command_timeout,
                         slew_rate=slew_rate)
    count, random = 4, np.random.default_rng(7)
    bank, separate = GuardBank(limits, count), [VoltageGuard(limits) for _ in range(count)]
    reference = [ReferenceGuard(limits) for _ in range(count)]
    now = 0.0
    for _ in range(3000):
        now += float(random.choice([1e-3, 1e-3, 1e-3, 0.03, 0.1]))
        for _ in range(int(random.integers(1, 3))):     # one or two offers per sample
            offer_at_random(random, now, bank, separate, reference)
        probes = (random.choice([0.0, 500.0, math.nan], count).tolist()
                  if random.integers(12) == 0 else None)
        trips = sum(g.counters.watchdog_trips for g in reference)
        expected = [g.update(now, p) for g, p in zip(reference, probes or [0.0] * count)]
        assert [g.update(now, p) for g, p in zip(separate, probes or [0.0] * count)] == expected
        assert bank.update(now, probes) == expected
        assert bank.tripped == sum(g.counters.watchdog_trips for g in reference) - trips
        assert guard_states(bank) == guard_states(separate) == guard_states(reference)
        assert bank.holds == GuardBank.of(separate).holds
    for g in [bank] + separate + reference:
        g.shutdown()
    assert guard_states(bank) == guard_states(separate) == guard_states(reference)
    assert bank.update(now + 1.0) == [0.0] * count and not bank[0].command(1.0, now + 1.0)


@pytest.mark.parametrize('probe', [None, 100.0])
def test_the_watchdog_trips_at_the_first_update_after_its_deadline(probe):
    """A guard and a bank (every guard passing, or probed) trip at now > last command + timeout."""
    limits = GuardLimits(max_voltage=5000.0, command_timeout=0.05)
    for k in range(300):        # now - last > timeout disagrees for 161 of these
        last = k * 1e-3 + 0.1 * (k % 7)
        voltage_guard, bank = VoltageGuard(limits), GuardBank(limits, 2)
        assert voltage_guard.command(1000.0, last) and bank.command([1000.0, 1000.0], last) == []
        deadline = voltage_guard.watchdog_deadline
        assert deadline == bank.watchdog_deadline == last + 0.05
        probes, passing = (None, 1000.0) if probe is None else ([probe] * 2, 1000.0 + probe)
        assert voltage_guard.update(deadline, probe or 0.0) == passing
        assert bank.update(deadline, probes) == [passing] * 2 and bank.tripped == 0
        after = math.nextafter(deadline, math.inf)
        assert voltage_guard.update(after) == 0.0 and voltage_guard.watchdog_tripped
        assert bank.update(after, probes) == [0.0, 0.0] and bank.tripped == 2


def test_a_bank_of_separate_guards_counts_the_trips_of_its_update():
    limits = GuardLimits(max_voltage=5000.0, command_timeout=0.5)
    bank = GuardBank.of([VoltageGuard(limits) for _ in range(3)])
    assert bank.command([1.0, 2.0, 3.0], 0.0) == []
    assert bank[2].command(3.0, 0.4)
    assert bank.update(0.6, [0.0, 0.0, 10.0]) == [0.0, 0.0, 13.0] and bank.tripped == 2
    assert bank.update(0.7) == [0.0, 0.0, 3.0] and bank.tripped == 0
