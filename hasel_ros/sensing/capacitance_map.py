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
The capacitance of a joint as a function of its strain, and strain from capacitance.

CapacitanceMap tabulates the model's C(alpha) of one pouch
(hasel_ros.model.integrator.pouch_capacitance: the zipped films and the liquid's
wedge, doc/model.md) over the shell angle from rest to fully zipped; a
stack's pouches are in parallel electrically, so the joint's capacitance is
units_in_series times the pouch's.  C grows monotonically with the strain,
so the map inverts by interpolation.  A calibration relates what the
monitors measure to the model: C_measured = gain C_model + offset (F),
fitted by ``identify`` or at rest (doc/self_sensing.md).
"""

from dataclasses import dataclass
import math

import numpy as np

from hasel_ros.model import geometry, integrator
from hasel_ros.model.charging import capacitance_parameters

TABLE_SIZE = 4097
"""Nodes of the table, uniform in alpha from rest to fully zipped."""


@dataclass(frozen=True)
class Calibration:
    """C_measured = gain C_model + offset: the map from the model's capacitance to the rig's."""

    gain: float = 1.0
    """Dimensionless, > 0."""

    offset: float = 0.0
    """F (stray capacitance of the cable and the amplifier's output, say)."""

    def __post_init__(self):
        """Refuse a gain that is not finite and positive, or an offset that is not finite."""
        if not (math.isfinite(self.gain) and self.gain > 0.0):
            raise ValueError(f'capacitance gain must be finite and > 0, got {self.gain!r}')
        if not math.isfinite(self.offset):
            raise ValueError(f'capacitance offset must be finite, got {self.offset!r} F')


class CapacitanceMap:
    """C(strain) of a joint of ``units_in_series`` pouches, and its inverse, calibrated."""

    def __init__(self, pouch, units_in_series=1, calibration=Calibration()):
        """
        ``pouch`` (hasel_ros.model.actuator.Actuator): one pouch's geometry and film.

        The capacitance depends on the geometry and the films alone, not on the
        load or the amplifier.
        """
        params = capacitance_parameters(pouch)
        alpha = np.linspace(geometry.ALPHA_UNZIPPED, geometry.ALPHA_ZIPPED, TABLE_SIZE)
        pouch_capacitance = np.array([integrator.pouch_capacitance(a, params) for a in alpha])
        model = units_in_series * pouch_capacitance
        if not np.all(np.diff(model) > 0.0):
            raise ValueError('the model capacitance is not monotonic in the strain')
        self.calibration = calibration
        self.strains = np.asarray(geometry.strain(alpha), dtype=float)
        self.strains[0] = 0.0
        self.capacitances = calibration.gain * model + calibration.offset
        """The table: the joint's calibrated capacitance at each of ``strains``, F."""
        self._slopes = np.diff(self.capacitances) / np.diff(self.strains)

    @property
    def rest(self):
        """The capacitance at rest (unzipped), F."""
        return float(self.capacitances[0])

    @property
    def zipped(self):
        """The capacitance fully zipped, F."""
        return float(self.capacitances[-1])

    def capacitance(self, strain):
        """Return the joint's capacitance, F, at ``strain`` (0 to MAX_STRAIN; arrays too)."""
        return np.interp(strain, self.strains, self.capacitances)

    def strain(self, capacitance):
        """
        Return the strain at ``capacitance`` (F; arrays too), clipped to [0, MAX_STRAIN].

        A capacitance below the rest value gives 0 (noise on a pouch at rest)
        and one above the zipped value MAX_STRAIN; ``contains`` says which
        lie within.
        """
        return np.interp(capacitance, self.capacitances, self.strains)

    def slope(self, strain):
        """Return dC/d strain, F, of the table's interval that holds ``strain`` (arrays too)."""
        index = np.clip(np.searchsorted(self.strains, strain) - 1, 0, self._slopes.size - 1)
        return self._slopes[index]

    def contains(self, capacitance, margin=0.0):
        """Whether ``capacitance`` (F) lies within the map's range widened by ``margin`` x it."""
        span = self.zipped - self.rest
        return ((capacitance >= self.rest - margin * span)
                & (capacitance <= self.zipped + margin * span))
