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
Strain from the amplifier's monitors: ChargeEstimator, then CapacitanceMap.

SelfSensing is what the plant runs per joint (doc/self_sensing.md): the
circuit comes from the joint's parameters (the series resistance or
current limit, the leakage, the model's zipping threshold, R C and step
times), the capacitance C = Q / V_pouch from the estimator, the strain
from the calibrated map, and the strain's standard error from the
capacitance's through the map's slope.  With a probe (hasel_ros.sensing.
probe) the lock-in measures the capacitance too, at any voltage; the
sample takes the charge's strain while the drive is above the rest voltage
(there the probe's own small motion, times the drive, adds a current at the
probe's frequency), else whichever of the two has the smaller standard error;
the estimator then integrates the current less the probe's (the model's
at the measured capacitance) under the voltage less the probe.  A sample
whose strain is not known to ``tolerance`` is not a measurement.  With a
separate sensing electrode pair (hasel_ros.sensing.electrode) the probe is
that strip's only voltage and the lock-in its only estimate, the map the
strip's share of the pouch's.
"""

from collections import deque
from dataclasses import dataclass, replace
import math

import numpy as np

from hasel_ros.model import geometry, prediction
from hasel_ros.model.charging import CannotMove, time_scale
from hasel_ros.sensing.capacitance_map import Calibration, CapacitanceMap
from hasel_ros.sensing.charge_estimator import ChargeEstimator, Estimate, SensingCircuit
from hasel_ros.sensing.electrode import electrode_of
from hasel_ros.sensing.model_observer import GATE, ModelObserver
from hasel_ros.sensing.probe import LockIn
from hasel_ros.sensing.settings import SENSING_SETTINGS

TOLERANCE = SENSING_SETTINGS['sensing_tolerance'].default
"""Default standard error of the strain (dimensionless) beyond which a sample is no measurement."""

REST_MARGIN = 0.9
"""Share of the zipping threshold's voltage below which a held voltage leaves the pouch at rest."""

SETTLE_RC = 10.0
"""The electrical transient of a step lasts this many R C (at the zipped capacitance)."""

FREEZE_RC = 4.0
"""
A hold's current is tested for quiet after this many R C (at the zipped capacitance).

The charge's walk until the freeze is what e_eq carries, and t_R's 0.9 e_eq
with it; the quiet test, not this time, waits for the current to end.
"""

QUIET_RISE = 0.5
"""A hold's charge is frozen after this many rise times of quiet current (at least MIN_QUIET)."""

MIN_QUIET = 0.1
"""s of quiet current at least before a hold's charge is frozen."""

STEP_SHARE = 0.1
"""The drive steps where its second difference exceeds this share of the probe's amplitude."""

MODEL_SMOOTHING = 0.25
"""The model's capacitance follows the measured one over this share of the analysis window."""

TRANSIENT_RC = 1.5
"""After a step of the drive the lock-in waits this many R C (at the model's capacitance)."""

REST_FALLS = 2.0
"""
The pouch is at rest after this many fall times below the zipping threshold.

Two: the Fig. 3 viscous pouch is then within a few % of e_eq of rest, and
the rest's anchor (and the offset measured there) comes within the
off-phase of the paper's square wave, which lasts 3 fall times.
"""


@dataclass(frozen=True)
class SensedStrain:
    """One sample of self-sensing: the strain, its standard error, and the Estimate behind it."""

    strain: float
    """Dimensionless (NaN: no measurement; ``reason`` says why)."""

    error: float
    """The strain's standard error (NaN: unknown)."""

    estimate: Estimate
    """The charge, pouch voltage and capacitance."""

    reason: str = ''
    """Why there is no strain ('' when there is)."""

    lag: float = 0.0
    """s by which the strain lags the sample: the lock-in's (0 for the charge's, the model's)."""

    @property
    def valid(self):
        """Whether ``strain`` is a measurement."""
        return not self.reason


def calibration_of(values):
    """
    Return the Calibration of the monitored capacitance of a joint's parameter ``values``.

    capacitance_gain and capacitance_offset; with a separate sensing
    electrode pair (sensing_electrode, sensing_electrode_share) the gain
    times the strip's share: the map is then the strip's.
    """
    calibration = Calibration(values.get('capacitance_gain', 1.0),
                              values.get('capacitance_offset', 0.0))
    electrode = electrode_of(values)
    return calibration if electrode is None else electrode.calibration(calibration)


def sensing_circuit(stack, capacitance_map, full_scale=math.inf):
    """
    Return the SensingCircuit of ``stack`` (hasel_ros.model.actuator.PouchStack).

    ValueError for an ideal source (no series resistance, no current limit).
    """
    pouch, model = stack.pouch, stack.model_pouch
    resistance = pouch.source_resistance
    if not resistance > 0.0:
        raise ValueError('self-sensing needs series_resistance or current_limit > 0: the '
                         "current into an ideal source's pouch is not measurable")
    leakage = pouch.leakage_resistance or math.inf
    rest_voltage = REST_MARGIN * model.voltage_for_phi(geometry.PHI_ZIPPING_THRESHOLD)
    if math.isfinite(leakage):
        rest_voltage *= (leakage + resistance) / leakage
    rise, fall = rise_and_fall(model)
    return SensingCircuit(
        series_resistance=resistance, leakage_resistance=leakage,
        current_limit=pouch.current_limit or math.inf, rest_voltage=rest_voltage,
        rest_capacitance=capacitance_map.rest, full_scale=full_scale,
        settle_time=SETTLE_RC * resistance * capacitance_map.zipped,
        freeze_time=FREEZE_RC * resistance * capacitance_map.zipped,
        quiet_time=max(MIN_QUIET, QUIET_RISE * rise), rest_time=REST_FALLS * fall)


def rise_and_fall(model):
    """Return the model's (t_R, t_F), s: the prediction's, else the model's time scale for both."""
    try:
        times = prediction.predict(model)
        rise, fall = times.t_rise, times.t_fall
    except (prediction.OutsideModelRange, CannotMove):
        rise = fall = math.nan
    if not (math.isfinite(rise) and math.isfinite(fall)):
        rise = fall = time_scale(model)
    return rise, fall


class SelfSensing:
    """One joint's strain from its amplifier's voltage and current, sample by sample."""

    def __init__(self, stack, period, calibration=Calibration(), full_scale=math.inf,
                 tolerance=TOLERANCE, probe=None, bandwidth=0.0, electrode=None, observer=True):
        """
        ``stack``: the joint (PouchStack); ``period``: the sample period, s.

        ``calibration`` maps the model's capacitance to the rig's monitored
        one (a strip's: SensingElectrode.calibration(); calibration_of());
        ``full_scale`` (A) is where the current monitor saturates; ``tolerance``
        the largest standard error of a strain that is a measurement;
        ``probe`` (hasel_ros.sensing.probe.Probe, None: none) the sinusoid
        the plant adds to the joint's voltage; ``bandwidth`` (Hz, 0: none)
        the current monitor's, which the lock-in divides out; ``electrode``
        (hasel_ros.sensing.electrode.SensingElectrode, None: the drive pair)
        a separate sensing pair, which the probe alone drives (ValueError
        without a probe).  ``observer``: the drive pair's strain from the
        ModelObserver (the estimator then measures the monitor's offset and
        noise at rests); False: from the estimator's charge (and the lock-in).
        """
        if not (math.isfinite(tolerance) and tolerance > 0.0):
            raise ValueError(f'sensing tolerance must be finite and > 0, got {tolerance!r}')
        if electrode is not None and probe is None:
            raise ValueError('a separate sensing electrode pair needs a probe '
                             '(sensing_probe_amplitude > 0): nothing else drives it')
        self.electrode = electrode
        """The separate sensing pair (SensingElectrode; None: the drive pair senses)."""
        self.map = CapacitanceMap(stack.pouch, stack.units_in_series, calibration)
        circuit = sensing_circuit(stack, self.map, full_scale)
        if electrode is not None:       # the strip's own resistance, its share of the leak;
            resistance = electrode.resistance_of(stack.pouch)   # its current settles at rest
            circuit = replace(
                circuit, series_resistance=resistance,
                leakage_resistance=circuit.leakage_resistance / electrode.share,
                settle_time=max(SETTLE_RC * resistance * self.map.zipped, circuit.rest_time),
                freeze_time=FREEZE_RC * resistance * self.map.zipped)
        self.estimator = ChargeEstimator(circuit, period)
        self.observer = (ModelObserver(stack, period, rise_and_fall(stack.model_pouch)[0],
                                       calibration.gain)
                         if observer and electrode is None else None)
        """The drive pair's ModelObserver (None: a strip, or the charge's strain)."""
        self.tolerance = float(tolerance)
        self.probe = probe
        self.lock_in = (None if probe is None or self.observer is not None
                        else LockIn(probe.frequency, probe.window, period, bandwidth))
        """The probe's LockIn (None without a probe, or with the observer)."""
        self.latest = None
        """The SensedStrain of the last sample (None before the first)."""
        self.lock_in_latest = None
        """The lock-in's CircuitEstimate of the last sample (None without a probe)."""
        self.reset()

    def reset(self):
        """Forget the charge and state (no strain until the next rest) and the lock-in's window."""
        self.estimator.reset()
        self._waiting = True            # the observer's state is known again at a rest
        self.latest = self.lock_in_latest = None
        self._voltage = self._probe_voltage = math.nan   # V, held since the last sample
        self._model_pouch = [0.0, 0.0]  # V on the model's pouches: the drive's, the probe's
        self._capacitance = self.map.rest   # F, the model's: the measured ones, smoothed
        self._drives = deque(maxlen=3)  # V, the last drives (the voltage less the probe)
        self._quiet = 0                 # samples since the drive last stepped, or was lost
        if self.lock_in is not None:
            self.lock_in.reset()

    def drive(self, voltage, probe=0.0):
        """
        Note the voltage, V, held from the sample just measured on (``probe`` V of it).

        The estimator takes the drive (the voltage less the probe): the
        monitor's offset and noise are measured at its rests.  A separate
        sensing pair holds the probe alone.
        """
        drive = float(voltage) - float(probe)
        self.estimator.drive(drive)
        if self.observer is not None:
            self.observer.drive(float(voltage))
        if self.electrode is not None:
            voltage = probe
        self._voltage, self._probe_voltage = float(voltage), float(probe)
        if self.probe is not None:
            drives = self._drives
            drives.append(self._voltage - self._probe_voltage)
            if len(drives) == 3 and abs(drives[2] - 2.0 * drives[1] + drives[0]) > (
                    STEP_SHARE * self.probe.amplitude):
                self._quiet = 0

    def measure(self, current, interval=None):
        """Take one sample's monitored ``current`` (A); return its SensedStrain.

        ``interval``: s since the last sample (default: the period).
        """
        if self.observer is not None:
            self.latest = self._observe(current, interval)
            return self.latest
        if self.probe is None:
            self.latest = self.sense(self.estimator.measure(current, interval))
            return self.latest
        drive_current, probe_current = self._model_currents(interval)
        in_range = abs(current) < self.estimator.circuit.full_scale   # False for NaN too
        estimate = self.estimator.measure(current - probe_current if in_range else current,
                                          interval)
        by_charge = self.sense(estimate)
        residual = current - drive_current if in_range else math.nan
        by_lock_in = replace(self.sense(self._lock_in(residual, estimate)),
                             lag=self.lock_in.lag)
        driven = abs(self._voltage - self._probe_voltage) >= self.estimator.circuit.rest_voltage
        own = ((by_lock_in,) if self.electrode is not None       # a strip holds no drive
               else (by_charge,) if driven else (by_charge, by_lock_in))
        candidates = [sensed for sensed in own if sensed.valid]
        if candidates:
            self.latest = min(candidates, key=lambda sensed: sensed.error)
            self._follow(self.latest.estimate.capacitance, interval)
        elif self.electrode is not None:
            self.latest = by_lock_in
        else:
            self.latest = SensedStrain(math.nan, math.nan, estimate,
                                       f'{by_charge.reason}; lock-in: {by_lock_in.reason}')
            if self.estimator.resting:  # the pouch rests: the model's capacitance is known
                self._capacitance = self.map.rest
        return self.latest

    def _observe(self, current, interval):
        """
        Return the observer's SensedStrain of one sample's monitored ``current`` (A).

        The estimator takes the current (less the probe's, the model's) for
        the monitor's offset and noise at rests; the observer the whole
        current and voltage.  No strain before the noise is measured, nor at
        a sample whose current is lost (the observer predicts over it); after
        a reset none until the pouch rests, where the observer's state is
        put at rest (its factors kept).
        """
        estimator = self.estimator
        probe_current = 0.0 if self.probe is None else self._model_currents(interval)[1]
        in_range = abs(current) < estimator.circuit.full_scale     # False for NaN too
        by_charge = estimator.measure(current - probe_current if in_range else current,
                                      interval)
        estimate = self.observer.measure(current if in_range else math.nan, estimator.offset,
                                         estimator.noise, interval, estimator.frozen)
        strain, error = self.observer.strain
        slope = float(self.map.slope(strain))
        estimate = estimate._replace(capacitance=float(self.map.capacitance(strain)),
                                     capacitance_error=error * slope)
        if self.probe is not None:
            self._follow(estimate.capacitance, interval)
        if self._waiting and estimator.resting:     # at rest: the state is the rest's
            self.observer.reset()
            self._waiting = False
        if not in_range:
            reason = f'{by_charge.reason.split(":")[0]}: the model observer predicts over it'
        elif self._waiting or math.isnan(estimator.noise):
            reason = (by_charge.reason or estimator.unknown_reason
                      or "the monitor's noise is not measured yet (at a held rest)")
        elif self.observer.departure > GATE:
            reason = (f"the current departs from the model observer's by "
                      f'{self.observer.departure:.3g} standard deviations')
        else:
            return self.sense(estimate)
        return SensedStrain(math.nan, math.nan, estimate._replace(reason=reason), reason)

    def _follow(self, capacitance, interval):
        """Move the model's capacitance towards a measured one (F), MODEL_SMOOTHING's pace."""
        elapsed = self.estimator.period if interval is None else interval
        share = min(1.0, elapsed / (MODEL_SMOOTHING * self.probe.window))
        self._capacitance += share * (capacitance - self._capacitance)

    def _model_currents(self, interval):
        """
        Return the model's currents, A, of the drive and of the probe at this sample.

        The circuit (series R, the leak) with the model's capacitance (the
        measured ones, smoothed over MODEL_SMOOTHING of the analysis window:
        each one's noise would pass into the model's current), under the
        voltages held over the ``interval`` (s) that ends here.
        """
        if not math.isfinite(self._voltage):
            return 0.0, 0.0
        circuit = self.estimator.circuit
        resistance, leakage = circuit.series_resistance, circuit.leakage_resistance
        share = 1.0 if math.isinf(leakage) else leakage / (leakage + resistance)
        decay = math.exp(-(self.estimator.period if interval is None else interval)
                         / (self._capacitance * resistance * share))
        currents = []
        for part, voltage in enumerate((self._voltage - self._probe_voltage,
                                        self._probe_voltage)):
            pouch = self._model_pouch[part] = (decay * self._model_pouch[part]
                                               + (1.0 - decay) * share * voltage)
            currents.append((voltage - pouch) / resistance)
        return currents

    def _lock_in(self, residual, estimate):
        """
        Add the probe's voltage and the ``residual`` current (A: less the drive's model's).

        Return the lock-in's capacitance as an Estimate.  The residual is
        continuous across a step of the drive (the model's current jumps by
        dV / R as the pouch's does), and what is left of the step's
        transient is slow: the trend takes it, after TRANSIENT_RC time
        constants.
        """
        lock_in, circuit = self.lock_in, self.estimator.circuit
        if self.electrode is not None:  # the strip's voltage and charge are the probe's
            estimate = estimate._replace(charge=math.nan, pouch_voltage=math.nan)
        self._quiet += 1
        if not (math.isfinite(residual) and math.isfinite(self._voltage)):
            lock_in.reset()
            self._quiet = 0
            reason = 'the current monitor gave no value, or saturated, in the analysis window'
            self.lock_in_latest = None
            return Estimate(math.nan, estimate.pouch_voltage, math.nan, math.nan, reason)
        lock_in.add(self._probe_voltage, residual)
        result = lock_in.estimate(self.estimator.noise, circuit.leakage_resistance,
                                  circuit.series_resistance)
        self.lock_in_latest = result
        transient = TRANSIENT_RC * circuit.series_resistance * self._capacitance
        if self._quiet * self.estimator.period < transient:
            return Estimate(math.nan, estimate.pouch_voltage, math.nan, math.nan,
                            "a step of the drive: its transient's tail")
        if not result.valid:
            return Estimate(math.nan, estimate.pouch_voltage, math.nan, math.nan, result.reason)
        if math.isnan(result.capacitance_error):
            return Estimate(math.nan, estimate.pouch_voltage, math.nan, math.nan,
                            "the monitor's noise is not measured yet (at a held rest)")
        return estimate._replace(charge=result.capacitance * estimate.pouch_voltage,
                                 capacitance=result.capacitance,
                                 capacitance_error=result.capacitance_error, reason='')

    def update(self, voltage, current, probe=0.0):
        """measure(``current``), then drive(``voltage``, ``probe``): one recorded sample."""
        sensed = self.measure(current)
        self.drive(voltage, probe)
        return sensed

    def sense(self, estimate):
        """Return the SensedStrain of an Estimate."""
        if not estimate.valid:
            return SensedStrain(math.nan, math.nan, estimate, estimate.reason)
        strain = float(self.map.strain(estimate.capacitance))
        error = estimate.capacitance_error / float(self.map.slope(strain))
        if not error <= self.tolerance:
            return SensedStrain(math.nan, error, estimate,
                                f'the strain is known to +-{error:.2g} only, above the '
                                f'tolerance {self.tolerance:g}')
        return SensedStrain(strain, error, estimate)


class JointSensing:
    """
    Every joint's SelfSensing (None: a joint that is not self-sensed), as the plant's loop runs it.

    Per sample: measure() with the monitored currents, then, once the
    voltages are applied, drive() with the voltages held from the sample
    on; ``feedback[i]`` says whether joint i's controller measures its
    strain from the capacitance.
    """

    def __init__(self, sensings, feedback):
        """``sensings``: one SelfSensing or None per joint; ``feedback``: one bool per joint."""
        self.sensings = list(sensings)
        self.feedback = [bool(own) and sensing is not None
                         for own, sensing in zip(feedback, self.sensings)]
        self.latest = [None] * len(self.sensings)
        """Each joint's SensedStrain of the last sample (None: not sensed, or before one)."""
        self._time = None               # s, of the last sample

    def reset(self):
        """Forget every joint's charge: no strain until each one's next rest."""
        for sensing in self.sensings:
            if sensing is not None:
                sensing.reset()
        self.latest = [None] * len(self.sensings)
        self._time = None

    def measure(self, currents, time):
        """
        Take each joint's monitored current, A, at ``time`` (s); return the SensedStrains.

        None for a joint that is not sensed.
        """
        interval = None if self._time is None else time - self._time
        self._time = time
        self.latest = [None if sensing is None else sensing.measure(float(current), interval)
                       for sensing, current in zip(self.sensings, currents)]
        return self.latest

    def drive(self, monitored, applied, probes=None):
        """
        Note each joint's voltage, V, held from the sample just measured on.

        ``monitored``: the amplifier's monitored voltages (NaN: not monitored,
        then the ``applied`` one is the output); ``probes``: the probe's
        voltage in each applied one, V (None: no probe).
        """
        probes = [0.0] * len(self.sensings) if probes is None else probes
        for sensing, voltage, own, probe in zip(self.sensings, monitored, applied, probes):
            if sensing is not None:
                sensing.drive(float(voltage if math.isfinite(voltage) else own), float(probe))

    def probe_voltages(self, time):
        """Return each joint's probe voltage at ``time`` s, V (0 for a joint without one)."""
        return [sensing.probe.voltage(time) if sensing is not None and sensing.probe is not None
                else 0.0 for sensing in self.sensings]

    @property
    def probing(self):
        """Whether any joint has a probe."""
        return any(sensing is not None and sensing.probe is not None
                   for sensing in self.sensings)

    @property
    def separate(self):
        """Whether any joint senses through a separate electrode pair."""
        return any(sensing is not None and sensing.electrode is not None
                   for sensing in self.sensings)

    def outputs(self, applied, probes):
        """
        Return (the drive pairs' voltages, the sensing pairs' or None), V, of the guards' outputs.

        ``applied``: each guard's output, V, its ``probes`` (V) in it.  A joint
        with a separate sensing pair drives the output less the probe and
        holds the probe on its strip; the others drive the whole output and
        have no strip (0 V).  None for the strips if no joint has one.
        """
        if not self.separate:
            return applied, None
        drives, strips = list(applied), [0.0] * len(self.sensings)
        for index, (sensing, probe) in enumerate(zip(self.sensings, probes)):
            if sensing is not None and sensing.electrode is not None:
                drives[index], strips[index] = applied[index] - probe, probe
        return drives, strips

    def lags(self):
        """Return each joint's lag, s, of the strain fed back (0 where none is)."""
        return [latest.lag if use and latest is not None else 0.0
                for use, latest in zip(self.feedback, self.latest)]

    def strains(self, measured):
        """Return ``measured`` strains with the sensed ones (NaN if invalid) where fed back."""
        result = np.array(measured, dtype=float)
        for index, use in enumerate(self.feedback):
            if use:
                result[index] = self.latest[index].strain if self.latest[index] else math.nan
        return result
