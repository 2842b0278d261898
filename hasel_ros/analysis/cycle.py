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
One measured cycle: its record (Cycle), its status and flags, and the Event that carries it.

hasel_ros.analysis.cycle_analysis measures cycles, hasel_ros.analysis.report summarises them; both
and the input stage (hasel_ros.analysis.sample_input) share these names.
"""

from collections import namedtuple
from dataclasses import asdict, dataclass, fields

# Cycle status: the outcome of the whole cycle.
STATUS_OK = 'ok'
"""Settled, contracted and released; t_R and t_F present unless a flag says why."""
STATUS_NOT_SETTLED = 'not_settled'
"""The strain still drifted when the voltage turned off: no e_eq, t_R or t_F claimed."""
STATUS_NO_CONTRACTION = 'no_contraction'
"""Voltage applied and the model predicts contraction, but none was measured."""
STATUS_BELOW_ZIPPING = 'below_zipping_threshold'
"""The applied voltage is below the zipping threshold: no contraction expected."""
STATUS_NO_FALL = 'no_fall'
"""The strain did not fall to 0.1 e_eq before the next voltage-on."""
STATUS_TOO_LONG = 'too_long'
"""The on-phase held more samples than AnalysisSettings.max_phase_samples."""
STATUS_INCOMPLETE = 'incomplete'
"""The samples ended before the cycle did (finish() was called)."""

# Cycle flags: conditions met on the way.
FLAG_RINGING = 'ringing'
"""Still ringing at voltage-off; e_eq is the mean over whole periods."""
FLAG_TOO_FEW_SAMPLES = 'too_few_samples'
"""The on-phase had too few samples to judge whether it settled."""
FLAG_RISE_NOT_FROM_REST = 'rise_not_from_rest'
"""The strain at voltage-on was above 0.1 e_eq (t_R not claimed if above 0.9 e_eq)."""
FLAG_FALL_NOT_FROM_EQUILIBRIUM = 'fall_not_from_equilibrium'
"""The strain at voltage-off was below 0.9 e_eq (t_F not claimed if below 0.1 e_eq)."""
FLAG_GAP = 'gap'
"""The samples had a gap (longer than the maximum interval) during the cycle."""
FLAG_GAP_AT_TRANSITION = 'gap_at_transition'
"""An edge or a crossing fell in a gap: that transition time is not claimed."""
FLAG_LOST = 'lost_samples'
"""Samples were missing between two that came (an interval of 1.5 to the gap's typical
ones, less the samples dropped): lost on the way, or never taken."""
FLAG_NAN = 'nan_samples'
"""Samples with a non-finite time, voltage or stroke were dropped."""
FLAG_DUPLICATE = 'duplicate_stamps'
"""Samples with the same stamp as the one before were dropped."""
FLAG_OUT_OF_ORDER = 'out_of_order_stamps'
"""Samples stamped before the one before were dropped."""
FLAG_TIME_JUMP = 'time_jump'
"""The clock jumped back before this cycle (a restarted simulation?); the cycle then in
progress was closed as at the end of the samples."""
FLAG_E_EQ_DRIFT = 'e_eq_drift'
"""e_eq / e_eq_model drifted over the statistics window (e.g. charge build-up)."""


@dataclass(frozen=True)
class Cycle:
    """
    One measured cycle; SI units, None where not measurable.

    The keys of as_dict() are the ``analyze --json`` contract (README.md).
    """

    index: int
    """Cycle number since the last reset, from 1."""

    t_on: float
    """Voltage-on instant, s (stamp of the first sample with the voltage on)."""

    t_off: float = None
    """Voltage-off instant, s."""

    t_end: float = None
    """Next voltage-on instant, or the last sample, s."""

    voltage: float = None
    """Median applied voltage of the on-phase, V, with the polarity's sign."""

    phi: float = None
    """Dimensionless voltage phi of that voltage (eq. 1)."""

    e_eq_model: float = None
    """The model's equilibrium strain at that voltage."""

    e_eq: float = None
    """Measured equilibrium strain (settled strain before voltage-off)."""

    t_rise: float = None
    """Rise time t_R, s."""

    t_fall: float = None
    """Fall time t_F, s."""

    peak_strain: float = None
    """Largest strain of the on-phase."""

    overshoot: float = None
    """(peak_strain - e_eq) / e_eq (2.25 = 225 %)."""

    regime: str = None
    """'inertial' (overshoot and ringing), 'viscous' (monotone) or 'unknown'."""

    ring_frequency: float = None
    """Frequency of the oscillation about e_eq, Hz (ringing responses)."""

    settling_time: float = None
    """From voltage-on until the strain stays within settling_band of e_eq, s."""

    eta_mu: float = None
    """Effective viscosity term eta * mu from this viscous cycle's t_R and t_F, Pa s."""

    status: str = STATUS_INCOMPLETE
    """One of the STATUS_* values."""

    flags: tuple = ()
    """FLAG_* values, sorted."""

    def as_dict(self):
        """Return the cycle as a JSON-ready dict (flags as a list)."""
        result = asdict(self)
        result['flags'] = list(self.flags)
        return result


CYCLE_KEYS = tuple(field.name for field in fields(Cycle))
"""Keys of Cycle.as_dict(), in order."""

Event = namedtuple('Event', 'kind cycle')
Event.__doc__ = """\
What a sample completed: kind 'rise' (at voltage-off: e_eq, t_rise, regime),
'fall' (the strain reached 0.1 e_eq: t_fall) or 'cycle' (the next voltage-on,
or finish(): the final record); cycle is a snapshot of the Cycle."""
