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
The charge on a joint and its capacitance, from the amplifier's voltage and current.

ChargeEstimator takes one sample at a time: measure() the monitored current
at the sample (A), then drive() the voltage the amplifier holds from it on
(V).  It integrates the current into the charge Q, sample interval by sample
interval, as the circuit has it (doc/self_sensing.md): the amplifier's
step through the series resistance R makes the current jump by dV / R at
the step's sample, and within an interval the current decays as through an
RC, so the interval's charge is the logarithmic mean of its start and end
currents (exact for a constant C), or the trapezoid where they do not
decay.  The pouch's voltage is the amplifier's less R times the current,
and the capacitance C = Q / V_pouch, with its standard error.

What integration alone cannot do, and how the estimator handles it:

- the current monitor's offset: measured at held rests (a voltage below the
  zipping threshold held for ``settle_time``, or ``rest_time`` unless it is
  0 V) as the current's mean less the leakage's, over OFFSET_MEMORY of them;
- the charge's origin: at 0 V held for ``settle_time`` the charge is 0, and
  below the zipping threshold for ``rest_time`` the pouch rests with the
  map's rest capacitance, so Q is set to C_rest V_pouch: each such anchor
  ends the walk of the integrated noise;
- long holds: once a voltage above the zipping threshold is held for
  ``freeze_time`` and the current's mean over ``quiet_time`` is within
  WINDOW_GATE standard errors of 0, the charge is frozen: the noise of a
  10-minute hold does not walk it away.  A block of QUIET_BLOCK whose mean
  departs by more than GATE standard errors (a grasp, a changed load)
  integrates again, from that block on;
- a monitor that saturates or drops out, or NaN: the charge is unknown
  until the next rest, and no capacitance is given meanwhile, never a
  wrong one.
"""

from collections import deque
from dataclasses import dataclass
import math
from typing import NamedTuple

QUIET_BLOCK = 0.02
"""s, the block over which the current's mean is tested for quiet."""

MIN_BLOCK_SAMPLES = 8
"""Samples of a block at least."""

GATE = 5.0
"""Standard errors of a block's mean within which a frozen hold stays quiet."""

WINDOW_GATE = 3.0
"""Standard errors of the mean over quiet_time within which a hold's current is quiet."""

BASELINE_BLOCKS = 32
"""Quiet blocks over which the baseline of a frozen hold follows a slow drift."""

ZERO_VOLTAGE = 1.0
"""V: a held |V| below this is 0 V, and voltages closer than this (or 0.1 %) are one hold."""

FLOOR_ERRORS = 10.0
"""No capacitance where the pouch voltage is below this many of its standard errors."""

OFFSET_MEMORY = 60.0
"""s of samples at rest, over all rests, that the offset and the noise are averaged over."""

MIN_REST = 1.0
"""s at rest, over all rests, before the monitor's offset and noise count as measured."""


@dataclass(frozen=True)
class SensingCircuit:
    """The joint's circuit and the monitor's limits, as the estimator needs them (SI units)."""

    series_resistance: float
    """Ohm between the amplifier and the pouches (a current limit's regulation band: 10 V / I)."""

    leakage_resistance: float = math.inf
    """Ohm across the pouches (inf: none)."""

    current_limit: float = math.inf
    """A, the amplifier's (inf: none)."""

    rest_voltage: float = 0.0
    """V: below it the pouch cannot stay zipped (a share of the zipping threshold)."""

    rest_capacitance: float = 0.0
    """F, the joint's capacitance at rest."""

    full_scale: float = math.inf
    """A: the monitor saturates at this |I| (inf: never)."""

    floor_voltage: float = 100.0
    """V: below this |V_pouch| no capacitance is given."""

    settle_time: float = 0.0
    """s: the electrical transient of a step (several R C at the zipped capacitance)."""

    quiet_time: float = 0.1
    """s of quiet current after which a hold's charge is frozen."""

    freeze_time: float = math.nan
    """
    s a hold lasts before its current is tested for quiet (NaN: settle_time).

    The charge integrated until the freeze carries the monitor's noise,
    sigma sqrt(n) dt: the sooner the test, the smaller the hold's walk.  The
    test itself (the mean over quiet_time within WINDOW_GATE standard
    errors) holds the freeze back while the current still flows.
    """

    rest_time: float = 0.5
    """s below rest_voltage after which the pouch counts as at rest (a few fall times)."""

    @property
    def quiet_after(self):
        """Return the s a hold lasts before its current is tested for quiet."""
        return self.settle_time if math.isnan(self.freeze_time) else self.freeze_time

    def settled_voltage(self, voltage):
        """Return the pouch voltage, V, settled under ``voltage`` V (the leak divides it)."""
        if math.isinf(self.leakage_resistance):
            return voltage
        return voltage * self.leakage_resistance / (self.leakage_resistance
                                                    + self.series_resistance)

    def __post_init__(self):
        """Refuse values without meaning (ValueError)."""
        if not (math.isfinite(self.series_resistance) and self.series_resistance > 0.0):
            raise ValueError('self-sensing needs a series resistance or a current limit: the '
                             'current of an ideal source is not measurable')
        for name in ('leakage_resistance', 'current_limit', 'full_scale'):
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0 (inf: none), got {value!r}')
        for name in ('rest_voltage', 'rest_capacitance', 'floor_voltage', 'settle_time',
                     'quiet_time', 'rest_time'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if not (math.isnan(self.freeze_time) or 0.0 <= self.freeze_time < math.inf):
            raise ValueError(f'freeze_time must be NaN or finite and >= 0, got '
                             f'{self.freeze_time!r}')


class Estimate(NamedTuple):
    """What the estimator knows after one sample."""

    charge: float
    """C on the joint (NaN: unknown)."""

    pouch_voltage: float
    """V across the pouches."""

    capacitance: float
    """F (NaN: not measurable now; ``reason`` says why)."""

    capacitance_error: float
    """F, the capacitance's standard error from the charge's (NaN: unknown)."""

    reason: str = ''
    """Why there is no capacitance ('' when there is one)."""

    @property
    def valid(self):
        """Whether ``capacitance`` is a measurement."""
        return not self.reason


class _Block:
    """Sums over one block of samples: the current's residual and the charge."""

    def __init__(self):
        self.samples, self.residual, self.charge = 0, 0.0, 0.0

    def add(self, residual, charge):
        self.samples += 1
        self.residual += residual
        self.charge += charge


class ChargeEstimator:
    """One joint's charge and capacitance, sample by sample (see the module's docstring)."""

    def __init__(self, circuit, period):
        """``circuit`` (SensingCircuit); ``period``: the sample period, s."""
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'the sample period must be finite and > 0, got {period!r} s')
        self.circuit = circuit
        self.period = float(period)
        self._interval = self.period    # s, of the sample interval being measured
        self.block_samples = max(MIN_BLOCK_SAMPLES, round(QUIET_BLOCK / self.period))
        self._forget = 1.0 - self.period / OFFSET_MEMORY
        self.offset = 0.0
        """A, the current monitor's offset (measured at rest)."""
        self.noise = math.nan
        """A, the standard deviation of the monitor's current (NaN until measured at rest)."""
        self.frozen = False
        """Whether a quiet hold's charge is frozen."""
        self.counts = {'dropouts': 0, 'saturated': 0, 'rests': 0, 'unfrozen': 0}
        self._rest = [0.0, 0.0, 0.0]    # the current at rest: weight, mean, mean square
        self.reset()

    def reset(self):
        """Forget the charge (unknown until the next rest) and the samples; keep the offset."""
        self.charge = math.nan
        self.unknown_reason = 'waiting for a rest to set the charge'
        self._drive = math.nan          # V, held since the last sample
        self._drive_step = 0.0          # V, the drive's step at the last sample
        self._current = math.nan        # A, monitored at the last sample
        self._hold_voltage = math.nan
        self._hold_time = 0.0
        self._window = deque()          # (residual sum A, samples) of the blocks of quiet_time
        self._baseline = 0.0            # A: a frozen hold's residual current
        self._block = _Block()
        self._anchored = False          # whether the charge was set at rest at the last sample
        self._resting = False           # whether the pouch was at rest at the last sample
        self._below_time = 0.0          # s below rest_voltage, held or not
        self._pouch = math.nan          # V, the pouch voltage
        self._pouch_error = math.nan    # V, its standard error
        self._integrated = 0            # samples integrated since the last rest
        self.frozen = False

    @property
    def anchored(self):
        """Whether the last sample set the charge at rest (C_rest V_pouch; 0 at 0 V)."""
        return self._anchored

    @property
    def resting(self):
        """Whether the last sample found the pouch at rest: its capacitance the rest one."""
        return self._resting

    @property
    def holding(self):
        """The held voltage, V, and for how long, s (NaN, 0: none)."""
        return self._hold_voltage, self._hold_time

    def drive(self, voltage):
        """Note the voltage, V, that the amplifier holds from the sample just measured on."""
        if math.isfinite(self._drive):
            self._drive_step = voltage - self._drive
            if abs(self._drive_step) > _tolerance(self._drive):
                self.frozen = False
        self._drive = float(voltage)

    def measure(self, current, interval=None):
        """
        Take the monitored ``current`` (A) of one sample; return the Estimate at it.

        The voltage over the ``interval`` (s, default: the period) that ends at
        this sample is the one given to the last drive().
        """
        circuit = self.circuit
        self._interval = self.period if interval is None else float(interval)
        if not math.isfinite(current):
            return self._lose('dropouts', 'the current monitor gave no value')
        if abs(current) >= circuit.full_scale:
            return self._lose('saturated', f'the current monitor saturated at {current:.4g} A')
        drive, before, self._current = self._drive, self._current, current
        resistance = circuit.series_resistance
        corrected = current - self.offset
        if not math.isfinite(drive):
            if math.isnan(before):      # before the first drive(): nothing to integrate yet
                return Estimate(math.nan, math.nan, math.nan, math.nan, self.unknown_reason)
            return self._lose('dropouts', 'the voltage is unknown')
        pouch = drive - resistance * corrected
        if math.isnan(before):          # the first sample (or the first after a dropout)
            self._pouch, self._pouch_error = pouch, resistance * self.noise
            return self._estimate()
        self._hold(drive)
        leak = pouch / circuit.leakage_resistance
        start = before - self.offset + self._drive_step / resistance
        start = min(max(start, -circuit.current_limit), circuit.current_limit)
        floor = 4.0 * self.noise if math.isfinite(self.noise) else 0.0
        charge = (interval_charge(start, corrected, self._interval, floor)
                  - leak * self._interval)
        self._drive_step = 0.0
        below = abs(drive) < circuit.rest_voltage and not abs(self._pouch) >= circuit.rest_voltage
        self._below_time = self._below_time + self._interval if below else 0.0
        held = circuit.settle_time if abs(drive) < ZERO_VOLTAGE else max(circuit.settle_time,
                                                                         circuit.rest_time)
        if below and self._hold_time >= held:
            self._pouch, self._pouch_error = circuit.settled_voltage(drive), 0.0
            self._measure_offset(current)
            self._anchor()
        elif self._below_time >= circuit.rest_time:     # fallen to rest, the voltage not held
            self._pouch, self._pouch_error = pouch, resistance * self.noise
            self._anchor()
        else:
            self._anchored = False
            self._integrate(corrected - leak, charge)
            if self.frozen:             # the settled voltage, without the current's noise
                self._pouch = circuit.settled_voltage(drive) - resistance * self._baseline
                self._pouch_error = resistance * self.noise / math.sqrt(self.block_samples)
            else:
                self._pouch, self._pouch_error = pouch, resistance * self.noise
        self._resting = self._anchored and self._below_time >= circuit.rest_time
        return self._estimate()

    def _hold(self, drive):
        """Track how long the drive has been held: the sample interval just ended counts."""
        if abs(drive - self._hold_voltage) <= _tolerance(drive):
            self._hold_time += self._interval
        else:
            self._hold_voltage, self._hold_time = drive, self._interval
            self._baseline, self._block = 0.0, _Block()
            self._window.clear()
            self.frozen = False

    def _measure_offset(self, current):
        """Average the current at a held rest, less the leak's, into the monitor's offset."""
        offset = current - self._pouch / self.circuit.leakage_resistance
        rest = self._rest                       # weight, mean and mean square, over all rests
        rest[0] = rest[0] * self._forget + 1.0
        share = 1.0 / rest[0]
        rest[1] += share * (offset - rest[1])
        rest[2] += share * (offset * offset - rest[2])
        if rest[0] * self.period >= MIN_REST:
            self.offset = rest[1]
            self.noise = math.sqrt(max(rest[2] - rest[1] * rest[1], 0.0))

    def _anchor(self):
        """
        Set the charge at rest: C_rest V_pouch (0 at 0 V, whatever the shape).

        At 0 V held for settle_time the charge is gone; the pouch is at rest,
        its capacitance the rest one, once below the zipping threshold for
        rest_time.
        """
        if not self._anchored:
            self.counts['rests'] += 1
            self._anchored = True
        self.frozen = False
        self.charge = self.circuit.rest_capacitance * self._pouch
        self._integrated = 0
        calibrated = self._rest[0] * self.period
        self.unknown_reason = ('' if calibrated >= MIN_REST else
                               f'measuring the current offset at a held rest: {calibrated:.2f} '
                               f'of {MIN_REST:g} s')

    def _integrate(self, residual, charge):
        """Add the interval's charge, unless a quiet hold has frozen it; blockwise when held."""
        if math.isnan(self.charge):
            return
        charge -= self._baseline * self._interval
        held = (self._hold_time >= self.circuit.quiet_after and math.isfinite(self.noise)
                and abs(self._hold_voltage) >= self.circuit.rest_voltage)
        if not held:
            self._add(charge, 1)
            return
        block = self._block
        block.add(residual - self._baseline, charge)
        if not self.frozen:
            self._add(charge, 1)
        if block.samples < self.block_samples:
            return
        mean = block.residual / block.samples
        quiet = abs(mean) <= GATE * self.noise / math.sqrt(block.samples)
        if self.frozen:
            if quiet:
                self._baseline += mean / BASELINE_BLOCKS
            else:                       # it moved: the block's charge counts, and what follows
                self.frozen = False
                self.counts['unfrozen'] += 1
                self._add(block.charge, block.samples)
        else:
            self._freeze_if_quiet(block)
        self._block = _Block()

    def _freeze_if_quiet(self, block):
        """Freeze once the residual's mean over the last quiet_time is within WINDOW_GATE."""
        window = self._window
        window.append((block.residual, block.samples))
        samples = sum(count for _, count in window)
        while window and (samples - window[0][1]) * self.period >= self.circuit.quiet_time:
            samples -= window.popleft()[1]
        if samples * self.period < self.circuit.quiet_time:
            return
        residual = sum(total for total, _ in window)
        if abs(residual) <= WINDOW_GATE * self.noise * math.sqrt(samples):
            self.frozen = True
            window.clear()

    def _add(self, charge, samples):
        """Add ``charge`` C integrated over ``samples`` samples, and its variance."""
        self.charge += charge
        self._integrated += samples

    @property
    def charge_error(self):
        """
        C, the charge's standard error.

        The monitor's noise integrated since the last rest, and its offset's
        standard error over that time.
        """
        if math.isnan(self.charge) or math.isnan(self.noise):
            return math.nan
        samples = self._integrated
        offset_error = self.noise / math.sqrt(max(self._rest[0], 1.0))
        return self.period * math.hypot(self.noise * math.sqrt(samples), offset_error * samples)

    def _lose(self, count, reason):
        """Lose the charge: it is unknown from this sample until the next rest."""
        self.counts[count] += 1
        self.charge = math.nan
        self.unknown_reason = f'{reason}: the charge is unknown until the next rest'
        self._current = self._pouch = math.nan
        self.frozen = False
        return Estimate(math.nan, math.nan, math.nan, math.nan, self.unknown_reason)

    def _estimate(self):
        """Return the Estimate at the pouch voltage: C = Q / V_pouch if measurable."""
        pouch = self._pouch
        if math.isnan(self.charge) or self.unknown_reason:
            return Estimate(math.nan, pouch, math.nan, math.nan, self.unknown_reason)
        if self._resting:               # the anchor: at rest the capacitance is the rest one
            return Estimate(self.charge, pouch, self.circuit.rest_capacitance, 0.0)
        floor = max(self.circuit.floor_voltage, FLOOR_ERRORS * self._pouch_error)
        if not abs(pouch) >= floor:
            return Estimate(self.charge, pouch, math.nan, math.nan, f'the pouch voltage '
                            f'{pouch:.4g} V is below {floor:.4g} V')
        capacitance = self.charge / pouch
        error = math.hypot(self.charge_error, capacitance * self._pouch_error) / abs(pouch)
        if not capacitance > 0.0:
            return Estimate(self.charge, pouch, math.nan, error,
                            f'the charge {self.charge:.4g} C and the pouch voltage {pouch:.4g} V '
                            'disagree in sign')
        return Estimate(self.charge, pouch, capacitance, error)


def interval_charge(start, end, interval, floor=0.0):
    """
    Return the charge, C, of one sample ``interval`` (s) from ``start`` to ``end`` A.

    The logarithmic mean where the current decays, as through an RC, and
    ``end`` is above ``floor`` (A, the noise's); the trapezoid otherwise.
    """
    if start * end > 0.0 and abs(end) < abs(start) and abs(end) > floor:
        return interval * (start - end) / math.log(start / end)
    return 0.5 * interval * (start + end)


def _tolerance(voltage):
    """Return the V within which another voltage is ``voltage``'s hold."""
    return max(ZERO_VOLTAGE, 1e-3 * abs(voltage))
