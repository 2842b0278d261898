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
- limits |V| to ``max_voltage`` (counted),
- limits the slew rate to ``slew_rate`` V/s when that is positive,
- brings the output to 0 V when no command has arrived for
  ``command_timeout`` s (the watchdog; counted once per trip),
- returns 0 V from ``shutdown()`` and holds it from then on.

Times are seconds on one monotonic clock chosen by the caller.
"""

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class GuardLimits:
    """The limits a VoltageGuard enforces."""

    max_voltage: float
    """Largest |V| that reaches the amplifier, V (> 0)."""

    command_timeout: float
    """Watchdog: seconds without a command before the output drops to 0 V (0 = off)."""

    slew_rate: float = 0.0
    """Largest |dV/dt| of the output, V/s (0 = unlimited)."""

    def __post_init__(self):
        """Refuse limits that would not protect anything."""
        if not (math.isfinite(self.max_voltage) and self.max_voltage > 0.0):
            raise ValueError(f'max_voltage must be finite and positive, got {self.max_voltage!r}')
        for name in ('command_timeout', 'slew_rate'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')


@dataclass
class GuardCounters:
    """What the guard has done since it was created or reset."""

    accepted: int = 0
    refused: int = 0
    clamped: int = 0
    watchdog_trips: int = 0
    last_refusal: str = ''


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
        self._shut_down = False

    @property
    def target(self):
        """The last accepted (and clamped) command, V."""
        return self._target

    @property
    def output(self):
        """The voltage most recently returned by ``update()``, V."""
        return self._output

    @property
    def watchdog_tripped(self):
        """Whether the output is held at 0 V because commands stopped arriving."""
        return self._watchdog_tripped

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
        if self._shut_down:
            self.counters.refused += 1
            self.counters.last_refusal = 'shut down: the output stays at 0 V'
            return False
        if isinstance(voltage, bool) or not isinstance(voltage, (int, float)) or not (
                math.isfinite(voltage)):
            self.counters.refused += 1
            self.counters.last_refusal = f'non-finite or non-numeric command {voltage!r}'
            return False
        limit = self.limits.max_voltage
        if abs(voltage) > limit:
            self.counters.clamped += 1
            voltage = math.copysign(limit, voltage)
        self.counters.accepted += 1
        self._target = float(voltage)
        self._last_command_time = now
        self._watchdog_tripped = False
        return True

    def update(self, now):
        """Return the voltage to apply from ``now`` (s) on, V."""
        goal = self._target
        timeout = self.limits.command_timeout
        if self._shut_down:
            goal = 0.0
        elif timeout > 0.0 and (self._last_command_time is None
                                or now - self._last_command_time > timeout):
            if not self._watchdog_tripped and self._last_command_time is not None:
                self.counters.watchdog_trips += 1
            self._watchdog_tripped = self._last_command_time is not None
            self._target = goal = 0.0
        rate = self.limits.slew_rate
        if rate > 0.0 and self._output_time is not None and not self._shut_down:
            step = rate * max(now - self._output_time, 0.0)
            goal = max(self._output - step, min(self._output + step, goal))
        self._output = goal
        self._output_time = now
        return goal

    def shutdown(self):
        """Drop to 0 V at once and refuse every later command; returns 0.0."""
        self._shut_down = True
        self._target = self._output = 0.0
        return 0.0

    def reset_counters(self):
        """Zero the counters (the target and the output stay)."""
        self.counters = GuardCounters()
