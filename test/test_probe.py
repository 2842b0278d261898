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

"""The self-sensing probe: the lock-in, the probe through the guards, bad input, 0 V and falls."""

import math

import numpy as np
import pytest
from test_plant_loop import Log

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.hardware import protocol
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.emulated_device import Device
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.plant_loop import PlantLoop, SimulatedTime
from hasel_ros.safety import EMERGENCY_STOP, GuardLimits, VoltageGuard
from hasel_ros.sensing.probe import LockIn, Probe, probe_problem
from hasel_ros.sensing.self_sensing import JointSensing, SelfSensing

RESISTANCE = 2e7
"""Ohm: the rig's series resistance."""

PERIOD = 1e-3
PROBE = Probe(1000.0, 25.0, 0.08)
"""The viscous rig's probe of bench/bench_self_sensing.py."""


def sampled_circuit(voltages, resistance, capacitance, leakage=math.inf, noise=0.0, seed=0):
    """
    Return the currents I_{k+1} (A) of a series R, C and leak R_l under held voltages V_k.

    Each interval: the pouch relaxes towards V R_l / (R + R_l) with
    tau = C R R_l / (R + R_l); the current at its end is (V_k - v) / R.
    """
    share = 1.0 if math.isinf(leakage) else leakage / (leakage + resistance)
    tau = capacitance * resistance * share
    random = np.random.default_rng(seed)
    pouch, currents = 0.0, []
    for voltage in voltages:
        target = voltage * share
        pouch = target + (pouch - target) * math.exp(-PERIOD / tau)
        currents.append((voltage - pouch) / resistance + noise * random.standard_normal())
    return np.array(currents)


@pytest.mark.parametrize('leakage', [math.inf, 3e8])
def test_the_lock_in_recovers_the_series_resistance_and_the_capacitance(leakage):
    times = np.arange(2000) * PERIOD
    # a slow drive (ramp and offset), the probe, and a monitor offset of 1 uA
    voltages = 800.0 + 500.0 * times + PROBE.voltage(times)
    currents = sampled_circuit(voltages, RESISTANCE, 1.2e-9, leakage) + 1e-6
    lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD)
    for voltage, current in zip(voltages, currents):
        lock_in.add(voltage, current)
    estimate = lock_in.estimate(0.0, leakage)
    assert estimate.valid
    assert estimate.capacitance == pytest.approx(1.2e-9, rel=1e-5)
    assert estimate.resistance == pytest.approx(RESISTANCE, rel=1e-5)
    if math.isfinite(leakage):      # the leak ignored: a wrong capacitance
        assert abs(lock_in.estimate(0.0).capacitance / 1.2e-9 - 1.0) > 1e-3


def test_the_lock_in_divides_out_the_current_monitors_bandwidth():
    times = np.arange(2000) * PERIOD
    voltages = 800.0 + PROBE.voltage(times)
    currents = sampled_circuit(voltages, RESISTANCE, 1.2e-9)
    monitor = CurrentMonitor(bandwidth=60.0)
    monitored = [monitor.measure(current, t) for current, t in zip(currents, times)]
    assert abs(monitored[-1] / currents[-1] - 1.0) > 0.05     # the monitor lags
    for bandwidth, exact in ((60.0, True), (0.0, False)):
        lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD, bandwidth)
        for voltage, current in zip(voltages, monitored):
            lock_in.add(voltage, current)
        estimate = lock_in.estimate(0.0)
        assert (abs(estimate.capacitance / 1.2e-9 - 1.0) < 1e-5) == exact


def test_the_lock_in_noise_is_its_standard_error():
    noise, capacitance = 3e-7, 1.2e-9     # 1 % of C per window: the linear regime
    times = np.arange(60000) * PERIOD
    voltages = PROBE.voltage(times)
    currents = sampled_circuit(voltages, RESISTANCE, capacitance, noise=noise, seed=4)
    lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD)
    values, errors = [], []
    for index, (voltage, current) in enumerate(zip(voltages, currents)):
        lock_in.add(voltage, current)
        if index % lock_in.samples == lock_in.samples - 1 and index > lock_in.samples:
            estimate = lock_in.estimate(noise)   # disjoint windows: independent estimates
            values.append(estimate.capacitance)
            errors.append(estimate.capacitance_error)
    values = np.array(values)
    spread, error = values.std(ddof=1), float(np.median(errors))
    assert len(values) > 700
    assert 0.85 < spread / error < 1.15
    assert abs(values.mean() - capacitance) < 5 * spread / math.sqrt(len(values)) + 1e-3 * error


def test_the_lock_in_follows_a_moving_capacitance_a_quarter_window_behind():
    times = np.arange(400) * PERIOD
    capacitances = 0.4e-9 + 2e-9 * times         # 0.16 nF over the window, a 40 % ramp
    voltages = PROBE.voltage(times)
    pouch, currents = 0.0, []
    for voltage, capacitance in zip(voltages, capacitances):     # the charge carried over
        pouch = voltage + (pouch - voltage) * math.exp(-PERIOD / (RESISTANCE * capacitance))
        currents.append((voltage - pouch) / RESISTANCE)
    lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD)
    for voltage, current in zip(voltages, currents):
        lock_in.add(voltage, current)
    estimate = lock_in.estimate(0.0, math.inf, RESISTANCE).capacitance
    window = lock_in.samples * PERIOD
    quarter = np.interp(times[-1] - 0.25 * window, times, capacitances)
    centre = np.interp(times[-1] - 0.5 * window, times, capacitances)
    assert estimate == pytest.approx(quarter, rel=0.01)
    assert abs(estimate - centre) > 3 * abs(estimate - quarter)
    assert lock_in.misfit(1e-8) < 4.0           # the moving phasor fits: no transient


def test_the_lock_in_takes_the_known_resistance_unless_the_window_contradicts_it():
    noise = 3e-7
    times = np.arange(2000) * PERIOD
    voltages = PROBE.voltage(times)
    currents = sampled_circuit(voltages, RESISTANCE, 35e-12, noise=noise, seed=3)
    lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD)
    for voltage, current in zip(voltages, currents):
        lock_in.add(voltage, current)
    free, known = lock_in.estimate(noise), lock_in.estimate(noise, math.inf, RESISTANCE)
    assert known.capacitance_error < 0.5 * free.capacitance_error     # a flat pouch
    assert known.capacitance == pytest.approx(35e-12, abs=3 * known.capacitance_error)
    zipped = sampled_circuit(voltages, RESISTANCE, 1.2e-9, noise=1e-9, seed=3)
    for voltage, current in zip(voltages, zipped):
        lock_in.add(voltage, current)
    wrong = lock_in.estimate(1e-9, math.inf, 0.5 * RESISTANCE)     # the cable is not the R
    assert wrong.capacitance == pytest.approx(1.2e-9, rel=1e-3)
    assert wrong.resistance == pytest.approx(RESISTANCE, rel=1e-3)


def test_the_lock_in_on_the_model_at_rest_gives_the_rest_capacitance():
    actuator = Actuator.from_mapping(dict(load_parameters(preset_path('fig3_viscous')),
                                          series_resistance=RESISTANCE))
    backend = SimulatedBackend(actuator)
    sensing = SelfSensing(PouchStack(actuator), PERIOD, probe=PROBE, observer=False)
    for k in range(1000):
        current = backend.read(k * PERIOD).current
        sensing.measure(current)
        voltage = PROBE.voltage(k * PERIOD)    # 0 V drive, the probe only
        sensing.drive(voltage, voltage)
        backend.apply(voltage)
    estimate = sensing.lock_in_latest
    assert estimate.capacitance == pytest.approx(sensing.map.rest, rel=1e-3)
    assert estimate.resistance == pytest.approx(RESISTANCE, rel=1e-3)


def test_the_emulator_carries_the_probe_and_its_monitor():
    actuator = Actuator.from_mapping(dict(load_parameters(preset_path('fig3_viscous')),
                                          series_resistance=RESISTANCE))
    device = Device(actuator, protocol.Identity(1, 8000.0, 1e6, 1000.0, 10.0, 'unit'),
                    monitor=CurrentMonitor(bandwidth=200.0))
    device.handle(protocol.encode_arm(), 0.0)
    lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD, bandwidth=200.0)
    held = 0.0
    for _ in range(1000):
        sample = protocol.parse_line(device.tick())
        lock_in.add(held, sample.current)           # the voltage held over the interval
        held = sample.voltage                       # the output from this sample on
        device.handle(protocol.encode_voltage(float(PROBE.voltage(device.time))), device.time)
    estimate = lock_in.estimate(0.0)
    rest = SelfSensing(PouchStack(actuator), PERIOD).map.rest
    assert estimate.capacitance == pytest.approx(rest, rel=2e-3)
    assert estimate.resistance == pytest.approx(RESISTANCE, rel=2e-3)


# the probe through the guards -----------------------------------------------------------


def test_the_probe_goes_through_the_guard_limits_and_holds():
    guard = VoltageGuard(GuardLimits(max_voltage=1000.0, command_timeout=0.5,
                                     slew_rate=20000.0))
    assert guard.update(0.0, 90.0) == 0.0 and guard.probe == 0.0   # before the first command
    guard.command(950.0, 0.0)
    outputs = []
    for k in range(1, 400):
        t = k * PERIOD
        guard.command(950.0, t)
        outputs.append(guard.update(t, 90.0 * math.sin(2 * math.pi * 50.0 * t)))
    outputs = np.array(outputs)
    assert outputs.max() <= 1000.0 and outputs.max() > 999.0    # clamped at max_voltage
    assert np.abs(np.diff(outputs)).max() <= 20000.0 * PERIOD + 1e-9    # slew-limited
    assert outputs[-40:].min() < 870.0                          # the probe is there
    guard.stop(0.4)                     # a commanded stop: 0 V at once, the probe goes on
    assert guard.update(0.4, 90.0) == 90.0 and guard.probe == 90.0
    assert guard.update(0.401, 0.0) == pytest.approx(70.0)      # slew-limited again
    guard.hold(EMERGENCY_STOP)
    assert guard.update(0.5, 90.0) == 0.0 and guard.probe == 0.0


def probed_loop(max_voltage=10000.0):
    """Return a PlantLoop on the simulated viscous rig whose joint has the probe PROBE."""
    actuator = Actuator.from_mapping(dict(load_parameters(preset_path('fig3_viscous')),
                                          series_resistance=RESISTANCE))
    limits = GuardLimits(max_voltage=max_voltage, command_timeout=0.5)
    loop = PlantLoop(('j',), limits, round(PERIOD * 1e9), Log(),
                     simulated=SimulatedTime(1.0, 1.0, 1.0))
    loop.configure(SimulatedBackend(actuator), max_voltage)
    loop.sensing = JointSensing([SelfSensing(PouchStack(actuator), PERIOD, probe=PROBE)],
                                [False])
    return loop


def test_the_plants_probe_is_within_max_voltage_and_zero_under_an_emergency_stop():
    loop = probed_loop(max_voltage=6200.0)
    loop.activate()
    applied = []
    for index in range(200):
        loop.offer([6000.0])
        applied.append(loop.step(index).applied[0])
    applied = np.array(applied[1:])
    assert applied.max() == 6200.0 and applied.min() < 5100.0     # clamped, and probing
    loop.emergency_stop(True)
    for index in range(200, 260):
        loop.offer([6000.0])
        sample = loop.step(index)
        assert sample.applied[0] == 0.0 and loop.guards.probes == [0.0]
    loop.emergency_stop(False)
    loop.deactivate()
    inactive = loop.step(300)                       # read at 0 V, no probe
    assert inactive.applied[0] == 0.0 and inactive.probes is None
    assert loop.guards[0].update(0.3, 100.0) == 0.0


# bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize('amplitude, frequency, window, words', [
    (700.0, 50.0, 0.06, 'above a tenth of max_voltage'),
    (100.0, 300.0, 0.06, 'above a quarter of the sample rate'),
    (100.0, 20.0, 0.06, 'fewer than 2'),
    (-1.0, 50.0, 0.06, 'must be finite and >= 0'),
    (100.0, math.nan, 0.06, 'must be finite and > 0'),
])
def test_a_probe_too_large_too_fast_or_too_slow_is_refused(amplitude, frequency, window,
                                                           words):
    assert words in probe_problem(amplitude, frequency, window, 6000.0, PERIOD)
    assert probe_problem(600.0, 50.0, 0.06, 6000.0, PERIOD) == ''
    assert probe_problem(600.0, 250.0, 0.04, 6000.0, PERIOD) == ''    # a quarter of 1 kHz
    assert probe_problem(600.0, 50.0, 0.04, 6000.0, PERIOD) == ''     # 2 periods exactly
    assert probe_problem(0.0, 1e6, 0.0, 6000.0, PERIOD) == ''      # off: nothing to check
    with pytest.raises(ValueError):
        LockIn(300.0, 0.06, PERIOD)


def test_the_plant_refuses_a_bad_probe_with_its_reason():
    from hasel_ros.config.node_settings import PLANT
    from hasel_ros.config.plant_settings import PlantSettings
    from hasel_ros.model.actuator import ParameterError

    def check_values(values):
        return PlantSettings.of(values, SimulatedBackend)
    values = {name: setting.default for name, setting in PLANT.items()}
    values.update(load_parameters(preset_path('fig3_viscous')), series_resistance=RESISTANCE,
                  sample_rate=1000.0, sensing_probe_amplitude=600.0)
    check_values(values)
    for name, value, words in (('sensing_probe_amplitude', 1200.0, 'tenth of max_voltage'),
                               ('sensing_probe_frequency', 400.0, 'quarter of the sample'),
                               ('sensing_probe_window', 0.01, 'fewer than 2')):
        with pytest.raises(ParameterError, match=words):
            check_values(dict(values, **{name: value}))
    with pytest.raises(ParameterError, match='needs self-sensing'):
        check_values(dict(values, series_resistance=0.0))


def test_a_saturated_monitor_gives_no_capacitance_and_empties_the_lock_in():
    actuator = Actuator.from_mapping(dict(load_parameters(preset_path('fig3_viscous')),
                                          series_resistance=RESISTANCE))
    full_scale = 1e-4
    backend = SimulatedBackend(actuator, monitors=CurrentMonitor(1e-8, 0.0, full_scale))
    sensing = SelfSensing(PouchStack(actuator), PERIOD, full_scale=full_scale, probe=PROBE,
                          observer=False)
    results, lock_ins = [], []
    for k in range(3000):
        t = k * PERIOD
        current = backend.read(t).current
        if k == 2000:
            current = full_scale        # the monitor saturates once
        results.append(sensing.measure(current))
        lock_ins.append(sensing.lock_in_latest)
        sensing.drive(PROBE.voltage(t), PROBE.voltage(t))
        backend.apply(PROBE.voltage(t))
    assert results[1999].valid and results[1999].strain == pytest.approx(0.0, abs=1e-4)
    assert lock_ins[1999].valid
    assert math.isnan(results[2000].strain) and 'saturated' in results[2000].reason
    window = lock_ins[2000:2000 + sensing.lock_in.samples]      # no lock-in for a window
    assert not any(estimate is not None and estimate.valid for estimate in window)
    assert lock_ins[2000 + sensing.lock_in.samples].valid


# the estimate at 0 V and through the fall ------------------------------------------------


def sensed_fall(probe, seed=2):
    """Return (times, voltages, true strain, the charge's strain, e_eq) of a viscous cycle."""
    actuator = Actuator.from_mapping(dict(load_parameters(preset_path('fig3_viscous')),
                                          series_resistance=RESISTANCE))
    peak = actuator.amplitude / RESISTANCE
    backend = SimulatedBackend(actuator, monitors=CurrentMonitor(0.01 * peak, 0.005 * peak,
                                                                 seed=seed))
    sensing = SelfSensing(PouchStack(actuator), PERIOD, probe=probe, observer=False)
    guard = VoltageGuard(GuardLimits(10000.0))
    times = np.arange(round(6.0 / PERIOD)) * PERIOD
    voltages = np.where((times >= 1.5) & (times < 3.5), actuator.amplitude, 0.0)
    true, sensed = np.empty(len(times)), np.full(len(times), np.nan)
    for k, (t, voltage) in enumerate(zip(times.tolist(), voltages.tolist())):
        reading = backend.read(t)
        true[k] = reading.stroke / actuator.rest_length
        result = sensing.measure(reading.current)
        if result.valid:
            sensed[k] = result.strain
        guard.command(voltage, t)
        applied = guard.update(t, probe.voltage(t) if probe else 0.0)
        sensing.drive(applied, guard.probe)
        backend.apply(applied)
    return times, voltages, true, sensed, actuator.equilibrium_strain()


def test_the_probe_senses_the_strain_through_the_fall_and_at_zero_volts():
    times, voltages, true, sensed, e_eq = sensed_fall(PROBE)
    fall = (times >= 3.5) & (true > 0.1 * e_eq)         # at 0 V, the pouch still zipped
    assert fall.sum() > 500
    valid = fall & np.isfinite(sensed)
    assert valid.sum() > 0.8 * fall.sum()
    assert np.sqrt(np.mean((sensed[valid] - true[valid]) ** 2)) < 0.05 * e_eq
    rest = times >= 5.5
    assert np.isfinite(sensed[rest]).all() and np.abs(sensed[rest]).max() < 0.02 * e_eq
    # without the probe the same fall is blind
    _, _, _, blind, _ = sensed_fall(None)
    assert np.isfinite(blind[fall]).mean() < 0.2
