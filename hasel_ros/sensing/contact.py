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
Contact: a change of the equilibrium at the same held voltage, from the capacitance alone.

A grasped object, or a changed load, moves the actuator's equilibrium: at
the same voltage the pouch zips more or less, and its settled capacitance
changes.  ContactDetector takes each sample's voltage and capacitance; at
the end of every hold (a voltage held for at least ``settle_time``, or
every LONG_HOLD s of a longer one) it compares the mean of the last
CONFIRM_HOLDS holds' last capacitances at the same |V| with the baseline
of the earlier holds there: their median, and their spread.  A departure
beyond CONTACT_SPREADS standard errors of that mean, and MIN_CHANGE of the
baseline, is a contact; it ends when the holds are back within half that.
"""

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

CONTACT_SPREADS = 5.0
"""Standard errors beyond which the last holds' mean capacitance departs from the baseline."""

CONFIRM_HOLDS = 3
"""The mean of a level's last this many holds is judged (their spread is the mean's)."""

MIN_CHANGE = 0.01
"""Least relative change of the capacitance that is a contact."""

BASELINE_HOLDS = 50
"""Holds without contact that a level's baseline keeps."""

MIN_BASELINE = 20
"""Holds at a level before its changes are judged."""

LEVEL_SHARE = 0.01
"""Held voltages within this share of each other are one level."""

LONG_HOLD = 10.0
"""s: a longer hold is judged every this long."""


@dataclass(frozen=True)
class ContactEvent:
    """A contact began (``contact`` True) or ended, at a hold's end."""

    time: float
    """s, the hold's end."""

    voltage: float
    """V, the hold's."""

    capacitance: float
    """F, the hold's."""

    baseline: float
    """F, the level's baseline."""

    contact: bool

    @property
    def change(self):
        """Relative change of the capacitance from the baseline."""
        return self.capacitance / self.baseline - 1.0


class ContactDetector:
    """Contacts from the settled capacitance of held voltages (see the module's docstring)."""

    def __init__(self, settle_time):
        """``settle_time``: s a voltage must be held before its capacitance is settled."""
        if not (math.isfinite(settle_time) and settle_time >= 0.0):
            raise ValueError(f'settle_time must be finite and >= 0, got {settle_time!r} s')
        self.settle_time = float(settle_time)
        self.contact = False
        self.latest = None
        """The last ContactEvent (None before the first)."""
        self.holds = 0
        """Holds judged."""
        self._levels = {}               # level voltage -> deque of baseline capacitances, F
        self._recent = {}               # level voltage -> deque of the last holds', F
        self._hold = None               # [voltage, start s, last judged s, capacitance]

    def reset(self):
        """Forget every baseline and the contact."""
        self.contact, self.latest, self.holds = False, None, 0
        self._levels.clear()
        self._recent.clear()
        self._hold = None

    def update(self, time, voltage, capacitance):
        """Take one sample (s, V held from it on, F or NaN); return a ContactEvent or None."""
        hold = self._hold
        if hold is not None and abs(voltage - hold[0]) <= max(1.0, LEVEL_SHARE * abs(hold[0])):
            if math.isfinite(capacitance) and time - hold[1] >= self.settle_time:
                hold[3] = capacitance
            if time - hold[2] >= LONG_HOLD and math.isfinite(hold[3]):
                hold[2] = time
                return self._judge(time, hold[0], hold[3])
            return None
        event = None
        if hold is not None and math.isfinite(hold[3]):
            event = self._judge(time, hold[0], hold[3])
        self._hold = [voltage, time, time, math.nan]
        return event

    def baseline(self, voltage):
        """Return (median F, spread F, holds) of the level of ``voltage`` V (NaN before any)."""
        values = self._levels.get(self._level_key(voltage), ())
        if not values:
            return math.nan, math.nan, 0
        spread = float(np.std(values, ddof=1)) if len(values) > 1 else math.nan
        return float(np.median(values)), spread, len(values)

    def _level_key(self, voltage):
        """Return the level of ``voltage`` (V): a known one near |V|, else |V|."""
        magnitude = abs(voltage)
        return next((level for level in self._levels
                     if abs(magnitude - level) <= LEVEL_SHARE * level), magnitude)

    def _judge(self, time, voltage, capacitance):
        """Compare a level's last CONFIRM_HOLDS holds with its baseline; return a change."""
        if abs(voltage) < 1.0:
            return None
        self.holds += 1
        key = self._level_key(voltage)
        values = self._levels.setdefault(key, deque(maxlen=BASELINE_HOLDS))
        recent = self._recent.setdefault(key, deque(maxlen=CONFIRM_HOLDS))
        if len(recent) == CONFIRM_HOLDS and not self.contact:
            values.append(recent[0])    # judged twice without a contact: the baseline's now
        recent.append(capacitance)
        median, spread, count = self.baseline(voltage)
        if count < MIN_BASELINE:
            return None
        limit = max(CONTACT_SPREADS * spread / math.sqrt(len(recent)), MIN_CHANGE * median)
        departure = abs(float(np.mean(recent)) - median)
        contact = departure > (0.5 * limit if self.contact else limit)
        if contact == self.contact:
            return None
        self.contact = contact
        self.latest = ContactEvent(time, voltage, capacitance, median, contact)
        return self.latest
