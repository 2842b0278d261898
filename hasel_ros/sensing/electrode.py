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
A sensing electrode pair: a strip of each pouch's electrodes, driven by the probe alone.

The F-HASEL design (Vogt et al., ETH Zurich, arXiv 2404.04071) splits each
pouch's electrodes: a strip of ``share`` of their width (across the zipping
direction, over their whole length) is a capacitor of its own, wired to a
sensing output that carries only the probe; the rest is the drive pair.
The zipping front runs across the whole width, so the strip zips as the
pouch does and its capacitance is ``share`` times the pouch's, C(alpha)
from the model's geometry (doc/self_sensing.md).  The electrostatic force
and the leak's conductance are per unit of electrode width (the drive
pair's leak is R_l / (1 - share)), the series resistance the amplifier's,
so the drive pair is the model's full-width pouch with every voltage scaled
by sqrt(1 - share), R by (1 - share) and R_l as it is (drive_model()); its
current is sqrt(1 - share) times that model's.  SensingPair steps the strip's own
circuit, behind a resistance of its own (by default the joint's series
resistance over the share, which keeps the drive pair's R C), at the
model's strain: the current its monitor reports.
"""

from dataclasses import dataclass
import math

from hasel_ros.sensing.capacitance_map import Calibration, CapacitanceMap

MIN_SHARE, MAX_SHARE = 0.01, 0.5
"""The sensing strip's share of the electrodes' width, at least and at most."""


@dataclass(frozen=True)
class SensingElectrode:
    """A sensing strip of ``share`` of each pouch's electrode width (MIN_SHARE to MAX_SHARE)."""

    share: float

    resistance: float = 0.0
    """
    Ohm between the sensing output and the strip (0: the joint's series resistance / share).

    The monitor samples the current at the end of each sample interval, so
    the strip's R C must not be short against the interval: the default keeps
    it the drive pair's R C, and the quadrature's optimum frequency with it.
    """

    def __post_init__(self):
        """ValueError for a share outside [MIN_SHARE, MAX_SHARE] or a resistance below 0."""
        if not (math.isfinite(self.share) and MIN_SHARE <= self.share <= MAX_SHARE):
            raise ValueError(f'sensing_electrode_share must be within [{MIN_SHARE:g}, '
                             f'{MAX_SHARE:g}], got {self.share!r}')
        if not (math.isfinite(self.resistance) and self.resistance >= 0.0):
            raise ValueError('sensing_electrode_resistance must be finite and >= 0 Ohm, got '
                             f'{self.resistance!r}')

    def resistance_of(self, pouch):
        """Return the strip's series resistance, Ohm, on ``pouch`` (an Actuator)."""
        resistance = self.resistance or pouch.source_resistance / self.share
        if not resistance > 0.0:
            raise ValueError('a sensing electrode pair needs sensing_electrode_resistance, '
                             'series_resistance or current_limit > 0: its current is '
                             'measured through it')
        return resistance

    @property
    def drive_scale(self):
        """The drive pair's voltage and current on the full-width model: sqrt(1 - share)."""
        return math.sqrt(1.0 - self.share)

    def calibration(self, calibration=Calibration()):
        """Return the strip's Calibration: the pouch's ``calibration`` with share x its gain."""
        return Calibration(self.share * calibration.gain, calibration.offset)

    def drive_model(self, actuator):
        """
        Return the full-width Actuator whose motion is that of ``actuator``'s drive pair.

        The drive pair of width (1 - share) w under V, behind R, with its
        leak R_l / (1 - share), moves as the whole width w under
        sqrt(1 - share) V behind (1 - share) R with the leak R_l, with a
        current limit over sqrt(1 - share) (the model's current is the drive
        pair's over sqrt(1 - share)).
        """
        return actuator.with_values(
            series_resistance=actuator.series_resistance * (1.0 - self.share),
            current_limit=actuator.current_limit / self.drive_scale)

    def model_voltage(self, drive, strip):
        """
        Return the voltage, V, on the full-width model for ``drive`` and the ``strip``'s (V).

        The force goes as the width times the voltage squared, so the drive
        pair's and the strip's add as (1 - share) V^2 + share v^2, v the
        voltage across the strip: the probe's own small force on the pouch,
        its mean square through the drive's circuit.
        """
        square = (1.0 - self.share) * drive * drive + self.share * strip * strip
        return math.copysign(math.sqrt(square), drive)


def electrode_of(values):
    """Return the SensingElectrode of a joint's parameter ``values``, or None (the drive pair)."""
    if values.get('sensing_electrode', 'drive') != 'separate':
        return None
    return SensingElectrode(values.get('sensing_electrode_share', 0.2),
                            values.get('sensing_electrode_resistance', 0.0))


class SensingPair:
    """
    The strip's circuit: the probe behind its resistance into share x C(strain), R_l / share.

    step() holds the probe's voltage over a sample interval with the
    capacitance at the interval's end (the charge carried across its
    change) and returns the current at the interval's end: the sampled
    circuit that hasel_ros.sensing.probe.LockIn inverts.
    """

    def __init__(self, electrode, stack):
        """``electrode``: a SensingElectrode; ``stack``: the joint (PouchStack)."""
        pouch = stack.pouch
        self.resistance = electrode.resistance_of(pouch)
        self.leakage = (pouch.leakage_resistance / electrode.share
                        if pouch.leakage_resistance > 0.0 else math.inf)
        self.map = CapacitanceMap(pouch, stack.units_in_series, electrode.calibration())
        self.reset()

    def reset(self):
        """Discharge the strip, at rest, at 0 V."""
        self.charge = 0.0               # C
        self.pouch_voltage = 0.0
        """V across the strip at the last step."""
        self.voltage = 0.0              # V, held since the last step
        self.current = 0.0              # A, at the last step
        self.time = None                # s, of the last step

    def apply(self, voltage):
        """Hold ``voltage`` (V, the probe's) on the strip from now on."""
        self.voltage = float(voltage)

    def step(self, time, strain):
        """Advance to ``time`` (s) and a pouch ``strain``; return the strip's current there, A."""
        capacitance = float(self.map.capacitance(strain))
        interval, self.time = (0.0 if self.time is None else time - self.time), time
        if interval > 0.0:
            share = 1.0 if math.isinf(self.leakage) else self.leakage / (self.leakage
                                                                         + self.resistance)
            decay = math.exp(-interval / (capacitance * self.resistance * share))
            pouch = decay * self.charge / capacitance + (1.0 - decay) * share * self.voltage
            self.charge, self.pouch_voltage = capacitance * pouch, pouch
            self.current = (self.voltage - pouch) / self.resistance
        return self.current
