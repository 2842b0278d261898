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

"""Self-sensing in the core: the capacitance map, the charge estimator, SelfSensing, contacts."""

import math

from lsoda_reference import capacitance
import numpy as np
import pytest

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model import geometry
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.sensing.capacitance_map import Calibration, CapacitanceMap
from hasel_ros.sensing.charge_estimator import ChargeEstimator, MIN_REST, SensingCircuit
from hasel_ros.sensing.contact import ContactDetector
from hasel_ros.sensing.self_sensing import SelfSensing

RESISTANCE = 2e7
"""Ohm: the amplifier's series resistance of the tests' rig."""

PERIOD = 1e-3


@pytest.fixture(scope='module')
def viscous():
    return Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))


# the map -----------------------------------------------------------------------------


def test_the_map_spans_the_pouch_from_flat_to_fully_zipped(viscous):
    capacitance_map = CapacitanceMap(viscous)
    assert capacitance_map.rest == pytest.approx(capacitance(viscous, geometry.ALPHA_UNZIPPED),
                                                 rel=1e-9)
    assert capacitance_map.zipped == pytest.approx(viscous.zipped_capacitance, rel=1e-9)
    assert capacitance_map.strain(capacitance_map.rest) == 0.0
    assert capacitance_map.strain(capacitance_map.zipped) == pytest.approx(geometry.MAX_STRAIN)
    assert capacitance_map.strain(0.0) == 0.0                   # below rest: noise at rest
    assert capacitance_map.strain(1.0) == pytest.approx(geometry.MAX_STRAIN)
    assert not capacitance_map.contains(2 * capacitance_map.zipped)


def test_strain_from_capacitance_inverts_the_model_between_its_limits(viscous):
    capacitance_map = CapacitanceMap(viscous)
    alpha = np.linspace(geometry.ALPHA_UNZIPPED + 1e-3, geometry.ALPHA_ZIPPED - 1e-3, 50)
    exact = np.array([capacitance(viscous, a) for a in alpha])
    assert capacitance_map.strain(exact) == pytest.approx(geometry.strain(alpha), abs=2e-6)
    strains = np.linspace(0.0, geometry.MAX_STRAIN, 200)
    assert capacitance_map.strain(capacitance_map.capacitance(strains)) == pytest.approx(
        strains, abs=1e-12)


def test_a_stack_of_pouches_in_parallel_and_a_calibration_scale_the_capacitance(viscous):
    one, stack = CapacitanceMap(viscous), CapacitanceMap(viscous, 4)
    assert stack.capacitances == pytest.approx(4 * one.capacitances, rel=1e-12)
    calibrated = CapacitanceMap(viscous, 1, Calibration(gain=0.8, offset=5e-11))
    assert calibrated.capacitance(0.03) == pytest.approx(0.8 * one.capacitance(0.03) + 5e-11)
    assert calibrated.strain(0.8 * one.capacitance(0.03) + 5e-11) == pytest.approx(0.03)


@pytest.mark.parametrize('gain, offset', [(0.0, 0.0), (-1.0, 0.0), (math.nan, 0.0),
                                          (1.0, math.inf)])
def test_a_calibration_without_meaning_is_refused(gain, offset):
    with pytest.raises(ValueError, match='capacitance'):
        Calibration(gain, offset)


# the charge estimator on an RC circuit --------------------------------------------------


class Capacitor:
    """A constant capacitance C behind R, exactly: the current at each sample, A."""

    def __init__(self, capacitance_value, noise=0.0, offset=0.0, seed=0):
        self.capacitance, self.voltage, self.pouch = capacitance_value, 0.0, 0.0
        self.monitor = CurrentMonitor(noise, offset, seed=seed)

    def sample(self, drive):
        """Hold ``drive`` V for one period; return the monitored current at its end."""
        tau = RESISTANCE * self.capacitance
        self.pouch = drive + (self.pouch - drive) * math.exp(-PERIOD / tau)
        return self.monitor.measure((drive - self.pouch) / RESISTANCE)


def circuit(**changes):
    values = dict(series_resistance=RESISTANCE, rest_voltage=1000.0, rest_capacitance=3e-11,
                  settle_time=0.3, quiet_time=0.1, rest_time=0.05)
    return SensingCircuit(**{**values, **changes})


def run(estimator, capacitor, voltages):
    """Feed ``voltages`` (one per sample) through the capacitor; return the Estimates."""
    estimates = []
    for voltage in voltages:
        estimates.append(estimator.measure(capacitor.sample(estimator_drive(estimator))))
        estimator.drive(voltage)
    return estimates


def estimator_drive(estimator):
    drive = estimator._drive
    return 0.0 if math.isnan(drive) else drive


def test_the_charge_of_a_step_through_r_is_exact_for_a_constant_capacitance():
    capacitor = Capacitor(1.4e-9)
    estimator = ChargeEstimator(circuit(), PERIOD)
    rest = int((0.3 + 1.1 * MIN_REST) / PERIOD)   # settle_time, then the offset
    estimates = run(estimator, capacitor, [0.0] * rest + [6000.0] * 300)
    assert all(not e.valid for e in estimates[:int(MIN_REST / PERIOD)])
    assert estimates[rest - 1].valid                                   # at rest: the anchor
    late = estimates[-1]
    assert late.valid and late.capacitance == pytest.approx(1.4e-9, rel=1e-6)
    assert late.charge == pytest.approx(1.4e-9 * capacitor.pouch, rel=1e-6)


def test_the_monitor_offset_is_measured_at_rest_and_removed():
    capacitor = Capacitor(1.4e-9, noise=3e-6, offset=2e-6, seed=4)
    estimator = ChargeEstimator(circuit(), PERIOD)
    estimates = run(estimator, capacitor, [0.0] * 2000 + [6000.0] * 600)
    assert estimator.offset == pytest.approx(2e-6, abs=4 * 3e-6 / math.sqrt(1700))
    assert estimator.noise == pytest.approx(3e-6, rel=0.1)
    assert estimates[-1].capacitance == pytest.approx(1.4e-9, rel=0.02)
    unaware = ChargeEstimator(circuit(), PERIOD)
    unaware.offset = 0.0
    unaware._rest[0] = math.inf                 # pretend calibrated with no offset at all
    unaware.noise = 3e-6
    capacitor = Capacitor(1.4e-9, noise=3e-6, offset=2e-6, seed=4)
    biased = run(unaware, capacitor, [0.0] * 2000 + [6000.0] * 600)
    assert abs(biased[-1].capacitance / 1.4e-9 - 1.0) > 0.05    # what the offset would do


def test_a_ten_minute_hold_does_not_walk_away():
    capacitor = Capacitor(1.4e-9, noise=3e-6, offset=1.5e-6, seed=7)
    estimator = ChargeEstimator(circuit(), PERIOD)
    hold = int(600.0 / PERIOD)
    estimates = run(estimator, capacitor, [0.0] * 2000 + [6000.0] * hold)
    start = estimates[2000 + 2000].capacitance
    end = estimates[-1].capacitance
    assert estimator.frozen
    assert end == pytest.approx(start, rel=2e-3)
    assert end == pytest.approx(1.4e-9, rel=0.02)
    assert capacitor.monitor.noise_stddev * math.sqrt(hold) * PERIOD / 1.4e-9 / 6000.0 > 0.05


def test_a_dropout_or_a_saturated_monitor_leaves_the_charge_unknown_until_a_rest():
    estimator = ChargeEstimator(circuit(full_scale=4e-4), PERIOD)
    capacitor = Capacitor(1.4e-9)
    run(estimator, capacitor, [0.0] * 1400 + [6000.0] * 100)
    assert estimator.measure(math.nan).reason.startswith('the current monitor gave no value')
    estimator.drive(6000.0)
    later = run(estimator, capacitor, [6000.0] * 50)
    assert not any(e.valid for e in later) and estimator.counts['dropouts'] == 1
    saturated = estimator.measure(5e-4)
    assert not saturated.valid and 'saturated' in saturated.reason
    run(estimator, capacitor, [0.0] * 400 + [6000.0] * 100)
    estimator.drive(math.nan)                           # a voltage that is not known
    unknown = estimator.measure(capacitor.sample(6000.0))
    assert not unknown.valid and unknown.reason.startswith('the voltage is unknown')
    estimator.drive(0.0)
    after = run(estimator, capacitor, [0.0] * 400 + [6000.0] * 200)
    assert after[-1].valid and after[-1].capacitance == pytest.approx(1.4e-9, rel=1e-6)


def test_no_capacitance_at_zero_volts_or_when_charge_and_voltage_disagree():
    estimator = ChargeEstimator(circuit(rest_time=0.2), PERIOD)
    capacitor = Capacitor(1.4e-9)
    estimates = run(estimator, capacitor, [0.0] * 1400 + [6000.0] * 100 + [0.0] * 400)
    falling = [e for e in estimates[1500:] if not e.valid]
    assert len(falling) > 50 and all('below' in e.reason for e in falling)
    assert estimates[-1].valid and estimates[-1].capacitance == 3e-11     # at rest: C_rest
    estimator.charge = -abs(estimator.charge) - 1e-6          # a wrong sign: never a strain
    estimator.drive(6000.0)
    wrong = estimator.measure(capacitor.sample(6000.0))
    assert not wrong.valid and 'disagree in sign' in wrong.reason


def test_an_ideal_source_cannot_be_self_sensed(viscous):
    with pytest.raises(ValueError, match='series_resistance or current_limit'):
        SelfSensing(PouchStack(viscous), PERIOD)


# self-sensing on the model -------------------------------------------------------------


def sensed_square(actuator, calibration=Calibration(), cycles=4, seed=3, observer=False):
    """
    Return (true strain, sensed strain) of a square wave with a noisy, offset monitor.

    ``observer``: the strain of the model observer (else the charge's).
    """
    rig = actuator.with_values(series_resistance=RESISTANCE)
    peak = actuator.amplitude / RESISTANCE
    backend = SimulatedBackend(rig, monitors=CurrentMonitor(0.01 * peak, 0.005 * peak,
                                                            seed=seed))
    sensing = SelfSensing(PouchStack(rig), PERIOD, calibration, observer=observer)
    times = np.arange(int((1.5 + cycles / 0.25) / PERIOD)) * PERIOD
    on = (times > 1.5) & (((times - 1.5) % 4.0) < 2.0)
    sign = np.where(((times - 1.5) // 4.0) % 2 == 1, -1.0, 1.0)
    voltages = np.where(on, sign * actuator.amplitude, 0.0)
    true, sensed = np.empty(len(times)), np.full(len(times), np.nan)
    for k, (t, voltage) in enumerate(zip(times, voltages)):
        reading = backend.read(t)
        true[k] = reading.stroke / actuator.rest_length
        result = sensing.update(voltage, reading.current)
        if result.valid:
            sensed[k] = result.strain
        backend.apply(voltage)
    return true, sensed


def test_the_sensed_strain_follows_the_model_within_5_percent_of_e_eq(viscous):
    e_eq = viscous.equilibrium_strain()
    true, sensed = sensed_square(viscous)
    valid = np.isfinite(sensed)
    rms = np.sqrt(np.mean((sensed[valid] - true[valid]) ** 2)) / e_eq
    assert valid.mean() > 0.4 and rms < 0.05
    _, wrong = sensed_square(viscous, Calibration(gain=1.1))   # a map 10 % off
    both = valid & np.isfinite(wrong)
    assert np.sqrt(np.mean((wrong[both] - true[both]) ** 2)) / e_eq > 2 * rms


# contacts -----------------------------------------------------------------------------


def hold_sequence(capacitances, hold=1.0, voltage=6000.0):
    """Feed holds of ``capacitances`` (F, one per hold, alternating polarity, 0 V between)."""
    detector = ContactDetector(settle_time=0.5)
    events, t = [], 0.0
    for index, value in enumerate(capacitances):
        for level, c in ((voltage * (-1) ** index, value), (0.0, math.nan)):
            for _ in range(int(hold / 0.01)):
                event = detector.update(t, level, c)
                if event is not None:
                    events.append((index, event))
                t += 0.01
    return detector, events


def test_a_five_percent_change_at_the_same_voltage_is_a_contact_within_three_holds():
    noise = np.random.default_rng(1).normal(0.0, 0.01, 140)
    values = 1.39e-9 * (1.0 + noise)
    detector, events = hold_sequence(values[:100])
    assert events == [] and detector.holds == 100
    values[100:] *= 0.95
    detector, events = hold_sequence(values)
    index, event = events[0]
    assert 100 <= index <= 103 and event.contact and event.change == pytest.approx(-0.05,
                                                                                  abs=0.03)


def frozen_hold(freeze_time, seed):
    """Return (s from the step to the freeze, the capacitance at the end) of a noisy 1 s hold."""
    capacitor = Capacitor(1.4e-9, noise=3e-6, offset=1.5e-6, seed=seed)
    estimator = ChargeEstimator(circuit(freeze_time=freeze_time), PERIOD)
    rest = 2000
    estimates, frozen_at = [], math.nan
    for index, voltage in enumerate([0.0] * rest + [6000.0] * 1000):
        estimates.append(estimator.measure(capacitor.sample(estimator_drive(estimator))))
        estimator.drive(voltage)
        if estimator.frozen and math.isnan(frozen_at):
            frozen_at = (index - rest) * PERIOD
    return frozen_at, estimates[-1].capacitance


def test_an_early_quiet_test_freezes_the_hold_sooner_and_its_charge_walks_less():
    # R C = 28 ms: settle_time 0.3 s (circuit()) is 11 R C, freeze_time 0.12 s 4 R C
    early = [frozen_hold(0.12, seed) for seed in range(24)]
    late = [frozen_hold(math.nan, seed) for seed in range(24)]
    assert all(0.12 + 0.1 - 2 * PERIOD <= at < 0.3 for at, _ in early)   # quiet_time's test
    assert all(at >= 0.3 + 0.1 - 2 * PERIOD for at, _ in late)
    spread = [np.std([c for _, c in runs]) / 1.4e-9 for runs in (early, late)]
    assert spread[0] < 0.85 * spread[1]
    mean = np.mean([c for _, c in early]) / 1.4e-9 - 1.0
    assert abs(mean) < 3.0 * spread[0] / math.sqrt(24)            # and it is not biased


def test_the_plants_circuit_tests_a_hold_for_quiet_after_four_r_c(viscous):
    from hasel_ros.sensing.self_sensing import FREEZE_RC, sensing_circuit
    stack = PouchStack.from_mapping(dict(load_parameters(preset_path('fig3_inertial')),
                                         series_resistance=RESISTANCE))
    sensing = SelfSensing(stack, PERIOD)
    circuit_ = sensing_circuit(stack, sensing.map)
    assert circuit_.quiet_after == pytest.approx(FREEZE_RC * RESISTANCE * sensing.map.zipped)
    assert circuit_.quiet_after < circuit_.settle_time
    with pytest.raises(ValueError, match='freeze_time'):
        circuit(freeze_time=-1.0)
