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
One cycle being measured: its on-phase, then its fall (the CycleAnalyzer's parts).

A CycleInProgress measures one cycle from its voltage-on edge: its OnPhase
(the samples until the voltage turns off, then e_eq, t_R, the overshoot, the
ringing and the regime), then its fall with a FallWatch (t_F), and gives
the Cycle (hasel_ros.analysis.cycle) that hasel_ros.analysis.cycle_analysis keeps.
"""

from array import array
from dataclasses import replace
import math

import numpy as np

from hasel_ros.analysis.cycle import (
    Cycle,
    Event,
    FLAG_FALL_NOT_FROM_EQUILIBRIUM,
    FLAG_GAP,
    FLAG_GAP_AT_TRANSITION,
    FLAG_RINGING,
    FLAG_RISE_NOT_FROM_REST,
    FLAG_TOO_FEW_SAMPLES,
    STATUS_BELOW_ZIPPING,
    STATUS_INCOMPLETE,
    STATUS_NO_CONTRACTION,
    STATUS_NO_FALL,
    STATUS_NOT_SETTLED,
    STATUS_OK,
    STATUS_TOO_LONG,
)
from hasel_ros.analysis.cycle_measures import (  # noqa: F401
    AnalysisSettings,
    classify,
    settled_level,
    settling_time,
    viscous_eta_mu,
    with_flags,
)
from hasel_ros.model import geometry
from hasel_ros.model.transitions import FALL_FRACTION, first_crossing, RISE_FRACTION


class OnPhase:
    """
    The samples of one on-phase, and their measurement by the paper's definitions.

    Holds at most ``max_samples`` samples: beyond that it lets them go and
    ``overflow`` says that the phase is too long to measure.
    """

    def __init__(self, max_samples):
        """Start an on-phase that keeps up to ``max_samples`` samples."""
        self._max_samples = max_samples
        self._times = array('d')
        self._strains = array('d')
        self._magnitudes = array('d')
        self._voltage_sum = 0.0
        self._gaps = []             # indices of the samples that follow a gap
        self.overflow = False
        """Whether the phase outgrew max_samples (its samples are gone)."""

    @property
    def last_strain(self):
        """Strain of the latest sample kept; None if none is (an overflow)."""
        return self._strains[-1] if self._strains else None

    def append(self, sample):
        """Keep ``sample``, a StrainSample with the voltage on (of an edge: the voltage only)."""
        if self.overflow:
            return
        if math.isnan(sample.strain):
            self._magnitudes.append(abs(sample.voltage))
            self._voltage_sum += sample.voltage
            return
        if len(self._times) >= self._max_samples:
            self.overflow = True
            self._times, self._strains, self._magnitudes = array('d'), array('d'), array('d')
            return
        if sample.gap:
            self._gaps.append(len(self._times))
        self._times.append(sample.time)
        self._strains.append(sample.strain)
        self._magnitudes.append(abs(sample.voltage))
        self._voltage_sum += sample.voltage

    def measure(self, actuator, settings, t_on, end, gap_at_on):
        """
        Return (fields, flags) of the Cycle whose voltage was on from ``t_on`` to ``end`` (s).

        ``fields`` are the Cycle's values that the phase gives (voltage,
        phi, e_eq, t_rise, regime, ..., status), ``flags`` a set of FLAG_*;
        ``gap_at_on`` says that a gap hides the voltage-on instant (no t_R).
        """
        times = np.frombuffer(self._times, dtype=float).copy()
        strain = np.frombuffer(self._strains, dtype=float).copy()
        magnitude = float(np.median(np.frombuffer(self._magnitudes, dtype=float)))
        phi = actuator.phi(actuator.settled_voltage(magnitude))
        e_model = float(actuator.equilibrium_strain(magnitude))
        result = {'voltage': math.copysign(magnitude, self._voltage_sum), 'phi': phi,
                  'e_eq_model': e_model,
                  'peak_strain': float(strain.max()) if strain.size else None}
        level = settled_level(times, strain, end, settings) if strain.size else None
        flags = set()
        if level is None:
            flags.add(FLAG_TOO_FEW_SAMPLES)
            status = STATUS_NOT_SETTLED
        elif level.value < max(settings.min_strain, settings.contraction_fraction * e_model):
            status = (STATUS_BELOW_ZIPPING if phi <= geometry.PHI_ZIPPING_THRESHOLD
                      else STATUS_NO_CONTRACTION)
        else:
            tolerance = settings.settle_tolerance
            if level.ringing:
                flags.add(FLAG_RINGING)
                tolerance = settings.ringing_settle_tolerance
            status = STATUS_OK if abs(level.change) <= tolerance else STATUS_NOT_SETTLED
        if status == STATUS_OK:
            e_eq = level.value
            regime, frequency = classify(times, strain, e_eq, settings)
            result.update(e_eq=e_eq, overshoot=max(0.0, (result['peak_strain'] - e_eq) / e_eq),
                          regime=regime, ring_frequency=level.frequency or frequency,
                          settling_time=settling_time(times, strain, t_on, e_eq,
                                                       settings.settling_band),
                          t_rise=self._rise_time(times, strain, t_on, e_eq, gap_at_on, flags))
        result['status'] = status
        return result, flags

    def _rise_time(self, times, strain, t_on, e_eq, gap_at_on, flags):
        """Return t_R, s, from ``t_on``, or None if it cannot be measured; add to ``flags``."""
        level = RISE_FRACTION * e_eq
        if strain[0] > FALL_FRACTION * e_eq:
            flags.add(FLAG_RISE_NOT_FROM_REST)
        if strain[0] >= level or gap_at_on:
            return None
        crossing = first_crossing(times, strain, t_on, level, True)
        if crossing is None:
            return None
        if int(np.searchsorted(times, crossing, side='left')) in self._gaps:
            flags.add(FLAG_GAP_AT_TRANSITION)
            return None
        return crossing - t_on


class FallWatch:
    """
    The off-phase's watch for t_F: its samples until the strain first falls to a level.

    It begins with the first sample with the voltage off, at t_off, and keeps
    at most ``max_samples`` samples: the fall of a longer off-phase is not
    measured.
    """

    def __init__(self, sample, level, max_samples):
        """Watch from ``sample`` (the first with the voltage off) for the strain ``level``."""
        self._t_off = sample.time
        self._level = level
        self._max_samples = max_samples
        seen = not math.isnan(sample.strain)        # NaN: an edge without a strain
        self._times = array('d', [sample.time] if seen else [])
        self._strains = array('d', [sample.strain] if seen else [])
        self.fell = False
        """Whether the strain fell to the level (else the off-phase outgrew max_samples)."""
        self.t_fall = None
        """t_F, s from t_off, interpolated; None unless it fell, or if it fell across a gap."""

    def push(self, sample):
        """Take the next sample with the voltage off; return whether the watch is over."""
        if len(self._times) >= self._max_samples:
            return True
        self._times.append(sample.time)
        self._strains.append(sample.strain)
        if sample.strain > self._level:
            return False
        self.fell = True
        if not sample.gap and len(self._times) > 1:     # else no sample before the crossing
            times = np.frombuffer(self._times, dtype=float).copy()
            strain = np.frombuffer(self._strains, dtype=float).copy()
            crossing = first_crossing(times, strain, self._t_off, self._level, False)
            self.t_fall = crossing - self._t_off
        return True


class CycleInProgress:
    """
    One cycle as it is measured: its Cycle record so far, its on-phase, then its fall.

    It begins with ``sample``, the first with the voltage on; end_on_phase()
    measures the on-phase at the first sample with the voltage off,
    watch_fall() follows the off-phase for t_F and complete() returns the
    finished Cycle.
    """

    def __init__(self, index, sample, actuator, settings):
        """Begin cycle number ``index`` of ``actuator`` with ``sample`` (AnalysisSettings)."""
        self._actuator = actuator
        self._settings = settings
        self.cycle = Cycle(index=index, t_on=sample.time)
        """The Cycle record as far as it is measured."""
        self._on_phase = OnPhase(settings.max_phase_samples)    # None once measured
        self._fall_watch = None       # the FallWatch, while the fall is watched for
        self._fall_decided = False    # t_F measured, or known not to be measurable
        if sample.gap:
            self.flag(FLAG_GAP, FLAG_GAP_AT_TRANSITION)
        self._on_phase.append(sample)

    def flag(self, *flags):
        """Add the FLAG_* ``flags`` to the cycle."""
        self.cycle = with_flags(self.cycle, *flags)

    def append(self, sample):
        """Take a sample of the on-phase."""
        self._on_phase.append(sample)

    def end_on_phase(self, sample, end):
        """
        Measure the on-phase, which ended at ``end`` (s); return the Events.

        ``sample`` is the first one with the voltage off, or None at the end
        of the samples.
        """
        changes = {'t_off': None if sample is None else end}
        on_phase, self._on_phase = self._on_phase, None
        if on_phase.overflow:
            changes['status'] = STATUS_TOO_LONG
        else:
            fields, flags = on_phase.measure(self._actuator, self._settings, self.cycle.t_on,
                                             end, FLAG_GAP_AT_TRANSITION in self.cycle.flags)
            changes.update(fields)
            self.flag(*flags)
        self.cycle = replace(self.cycle, **changes)
        if sample is None:
            return []
        event = Event('rise', self.cycle)
        self._fall_watch = self._watch_for_fall(sample, on_phase.last_strain)
        self._fall_decided = self._fall_watch is None
        return [event]

    def _watch_for_fall(self, sample, last_strain):
        """
        Return the FallWatch of the off-phase that ``sample`` begins; None if t_F is unmeasurable.

        ``last_strain`` is that of the on-phase's last sample (None if unknown).
        """
        e_eq = self.cycle.e_eq
        if e_eq is None:
            return None
        if sample.gap:
            self.flag(FLAG_GAP_AT_TRANSITION)
            return None
        if last_strain is not None and last_strain < RISE_FRACTION * e_eq:
            self.flag(FLAG_FALL_NOT_FROM_EQUILIBRIUM)
        if sample.strain <= FALL_FRACTION * e_eq:
            self.flag(FLAG_FALL_NOT_FROM_EQUILIBRIUM)
            return None
        return FallWatch(sample, FALL_FRACTION * e_eq, self._settings.max_phase_samples)

    def watch_fall(self, sample):
        """Take a sample of the off-phase; return the 'fall' Event once t_F is measured."""
        watch = self._fall_watch
        if watch is None or not watch.push(sample):
            return []
        self._fall_watch = None
        if not watch.fell:
            return []
        self._fall_decided = True
        if watch.t_fall is None:
            self.flag(FLAG_GAP_AT_TRANSITION)
            return []
        self.cycle = replace(self.cycle, t_fall=watch.t_fall)
        return [Event('fall', self.cycle)]

    def complete(self, t_end, status_if_not_released):
        """
        Return the Cycle, ended at ``t_end`` (s).

        ``status_if_not_released`` is its status if it settled but its fall
        is neither measured nor known to be unmeasurable.
        """
        cycle = self.cycle
        status = cycle.status
        if status == STATUS_OK and not self._fall_decided:
            status = status_if_not_released
        if cycle.t_off is None:
            status = STATUS_INCOMPLETE if status in (STATUS_OK, STATUS_NO_FALL) else status
        return replace(cycle, t_end=t_end, status=status,
                       eta_mu=viscous_eta_mu(self._actuator, cycle))
