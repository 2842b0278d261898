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

"""A separate sensing electrode pair: its map, its circuit, the plant's outputs, bad input."""

import math

import numpy as np
import pytest
from test_plant_loop import Log

from hasel_ros.config.node_settings import PLANT
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.config.plant_settings import joint_control, joint_sensing, PlantSettings
from hasel_ros.control.joint_control import Setpoints
from hasel_ros.hardware.backend import BackendError, SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import Actuator, ParameterError, PouchStack
from hasel_ros.plant_loop import PlantLoop, SimulatedTime
from hasel_ros.safety import GuardLimits
from hasel_ros.sensing.capacitance_map import CapacitanceMap
from hasel_ros.sensing.electrode import electrode_of, SensingElectrode, SensingPair
from hasel_ros.sensing.probe import LockIn, Probe, sampled_admittance
from hasel_ros.sensing.self_sensing import calibration_of, SelfSensing

RESISTANCE = 2e7
"""Ohm: the rig's series resistance."""

PERIOD = 1e-3
PROBE = Probe(1000.0, 25.0, 0.08)
STRIP = SensingElectrode(0.2)


def viscous(**changes):
    """Return the Fig. 3 viscous Actuator behind the rig's series resistance."""
    return Actuator.from_mapping(dict(load_parameters(preset_path('fig3_viscous')),
                                      **dict({'series_resistance': RESISTANCE}, **changes)))


def settled_strain(backend, voltage, seconds=4.0, start=0.0):
    """Hold ``voltage`` (V) on a backend's drive for ``seconds``; return the last strain."""
    backend.apply(voltage)
    reading = None
    for k in range(1, round(seconds / 0.01) + 1):
        reading = backend.read(start + 0.01 * k)
    return reading.stroke / backend.actuator.rest_length


def test_the_strip_is_its_share_of_the_pouchs_capacitance_from_rest_to_zipped():
    pouch = viscous()
    whole = CapacitanceMap(pouch)
    strip = CapacitanceMap(pouch, calibration=STRIP.calibration())
    strains = np.linspace(0.0, whole.strains[-1], 7)
    assert strip.capacitance(strains) == pytest.approx(0.2 * whole.capacitance(strains))
    assert strip.strain(strip.capacitance(strains)) == pytest.approx(strains, abs=1e-9)
    values = {'sensing_electrode': 'separate', 'sensing_electrode_share': 0.3,
              'capacitance_gain': 1.1, 'capacitance_offset': 2e-12}
    calibration = calibration_of(values)        # the nodes' maps are the strip's
    assert (calibration.gain, calibration.offset) == pytest.approx((0.33, 2e-12))
    assert calibration_of(dict(values, sensing_electrode='drive')).gain == 1.1
    assert electrode_of({'sensing_electrode': 'drive'}) is None


def test_the_drive_pair_moves_as_the_whole_pouch_under_its_share_of_the_force():
    pouch = viscous(series_resistance=0.0)      # an ideal source: the force alone
    with_strip = SimulatedBackend(pouch, electrodes=[SensingElectrode(0.2, 1e8)])
    narrower = SimulatedBackend(pouch)
    strain = settled_strain(with_strip, 6000.0)
    assert strain == pytest.approx(settled_strain(narrower, 6000.0 * math.sqrt(0.8)), rel=1e-6)
    assert strain < 0.95 * settled_strain(SimulatedBackend(pouch), 6000.0)   # the cost
    # behind R, with a leak per area: the drive pair's leak is R_l / 0.8, its pouch settles
    # at V R_l' / (R + R_l'), and moves as the whole ideal pouch under sqrt(0.8) of that
    leaky = viscous(leakage_resistance=2e8)
    drive_leak = 2e8 / 0.8
    settled = 6000.0 * drive_leak / (RESISTANCE + drive_leak)
    assert settled_strain(SimulatedBackend(leaky, electrodes=[STRIP]), 6000.0) == pytest.approx(
        settled_strain(SimulatedBackend(pouch), math.sqrt(0.8) * settled), rel=1e-3)


def test_the_strip_draws_the_sampled_circuits_current():
    pair = SensingPair(STRIP, PouchStack(viscous(leakage_resistance=5e9)))
    strain = 0.02
    assert pair.resistance == pytest.approx(RESISTANCE / 0.2)
    assert pair.leakage == pytest.approx(5e9 / 0.2)
    times = np.arange(800) * PERIOD
    voltages, currents = PROBE.voltage(times), []
    for t, voltage in zip(times, voltages):
        currents.append(pair.step(t, strain))
        pair.apply(voltage)
    lock_in = LockIn(PROBE.frequency, PROBE.window, PERIOD)
    for voltage, current in zip(voltages[:-1], currents[1:]):
        lock_in.add(voltage, current)
    capacitance = float(pair.map.capacitance(strain))
    estimate = lock_in.estimate(0.0, pair.leakage)
    assert estimate.capacitance == pytest.approx(capacitance, rel=1e-4)
    assert estimate.resistance == pytest.approx(pair.resistance, rel=1e-4)
    expected = sampled_admittance(pair.resistance, capacitance, pair.leakage,
                                  PROBE.frequency, PERIOD)
    assert abs(lock_in.phasors()[1] / lock_in.phasors()[0] / expected - 1.0) < 1e-4


def test_the_strips_current_does_not_carry_the_drive():
    backend = SimulatedBackend(viscous(), electrodes=[STRIP])
    backend.apply(6000.0)                       # a step of the drive, the strip at 0 V
    currents = [backend.read(k * PERIOD).current for k in range(1, 300)]
    assert max(abs(current) for current in currents) == 0.0    # no charge on the strip
    assert backend.read(0.3).stroke > 0.0                      # while the pouch zips
    plain = SimulatedBackend(viscous())
    plain.apply(6000.0)
    assert plain.read(PERIOD).current > 1e-5                   # the drive's dV / R, decayed


def strip_rig(seed=0):
    """Return (stack, backend, SelfSensing) of the viscous rig with the strip, its own monitor."""
    pouch = viscous()
    full_scale = PROBE.amplitude / STRIP.resistance_of(pouch)
    monitor = CurrentMonitor(0.01 * full_scale, 0.005 * full_scale, seed=seed)
    backend = SimulatedBackend(pouch, monitors=monitor, electrodes=[STRIP])
    stack = PouchStack(pouch)
    return stack, backend, SelfSensing(stack, PERIOD, STRIP.calibration(), probe=PROBE,
                                       electrode=STRIP)


def test_the_strip_senses_the_strain_driven_falling_and_at_rest():
    stack, backend, sensing = strip_rig()
    times = np.arange(9000) * PERIOD
    drives = np.where((times >= 3.0) & (times < 5.0), 6000.0, 0.0)
    true, sensed = np.full(len(times), np.nan), np.full(len(times), np.nan)
    for k, (t, drive) in enumerate(zip(times, drives)):
        reading = backend.read(t)
        true[k] = reading.stroke / stack.rest_length
        result = sensing.measure(reading.current)
        if result.valid:
            sensed[k] = result.strain
        probe = PROBE.voltage(t)
        sensing.drive(drive + probe, probe)
        backend.apply(drive)
        backend.apply_sensing([probe])
    e_eq = true[4900]
    for name, part in (('driven', (times >= 3.0) & (times < 5.0)),
                       ('falling at 0 V', (times >= 5.0) & (true > 0.1 * e_eq)),
                       ('at rest', times >= 8.0)):
        valid = part & np.isfinite(sensed)
        assert valid.sum() > 0.9 * part.sum(), name
        rms = np.sqrt(np.mean((sensed[valid] - true[valid]) ** 2))
        assert rms < 0.05 * e_eq, name
    assert abs(np.mean(sensed[4500:5000]) / e_eq - 1.0) < 0.03


def test_a_strip_needs_a_probe():
    with pytest.raises(ValueError, match='needs a probe'):
        SelfSensing(PouchStack(viscous()), PERIOD, electrode=STRIP)
    for share in (0.0, 0.6, math.nan):
        with pytest.raises(ValueError, match='share'):
            SensingElectrode(share)
    with pytest.raises(ValueError, match='resistance'):
        SensingElectrode(0.2, -1.0)
    with pytest.raises(ValueError, match='resistance'):
        STRIP.resistance_of(viscous(series_resistance=0.0))


def plant_values(**changes):
    """Return the plant's parameter values on the viscous rig with the strip and the probe."""
    values = {name: setting.default for name, setting in PLANT.items()}
    values.update(load_parameters(preset_path('fig3_viscous')), series_resistance=RESISTANCE,
                  sample_rate=1000.0, sensing_probe_amplitude=PROBE.amplitude,
                  sensing_probe_frequency=PROBE.frequency,
                  sensing_probe_window=PROBE.window, sensing_electrode='separate')
    values.update(changes)
    return values


def test_the_plant_refuses_a_strip_without_a_probe_or_on_a_device():
    from hasel_ros.hardware.serial_backend import SerialBackend

    def settings(values, backend=SimulatedBackend):
        return PlantSettings.of(values, backend)
    assert settings(plant_values()).joints[0].electrode.share == pytest.approx(0.2)
    with pytest.raises(ParameterError, match='needs sensing_probe_amplitude'):
        settings(plant_values(sensing_probe_amplitude=0.0))
    with pytest.raises(ParameterError, match='SerialBackend does not'):
        settings(plant_values(backend='serial'), SerialBackend)
    with pytest.raises(BackendError, match='no sensing electrode pair'):
        SimulatedBackend(viscous()).apply_sensing([10.0])


class RecordingBackend(SimulatedBackend):
    """A SimulatedBackend that keeps the last drive voltages it was given."""

    drives = None

    def apply_all(self, voltages):
        """Note the drives, then hold them."""
        self.drives = list(voltages)
        super().apply_all(voltages)


def test_the_plant_drives_the_drive_pair_and_holds_the_probe_on_the_strip():
    settings = PlantSettings.of(plant_values(), SimulatedBackend)
    limits = GuardLimits(max_voltage=10000.0, command_timeout=0.5)
    loop = PlantLoop(('j',), limits, round(PERIOD * 1e9), Log(),
                     simulated=SimulatedTime(1.0, 1.0, 1.0))
    backend = RecordingBackend.from_settings(settings, {})
    loop.configure(backend, limits.max_voltage)
    loop.sensing = joint_sensing(settings)
    assert loop.sensing.separate
    loop.activate()
    strips = []
    for index in range(300):
        loop.offer([6000.0])
        sample = loop.step(index)
        strips.append(backend.sensing_voltages[0])
        assert sample.applied[0] - sample.probes[0] == pytest.approx(backend.drives[0])
        assert backend.sensing_voltages[0] == loop.guards.probes[0]
    assert backend.drives == [6000.0]                          # the drive, without the probe
    assert max(strips) > 0.9 * PROBE.amplitude and min(strips) < -0.9 * PROBE.amplitude
    assert SimulatedBackend.from_settings(settings, {}).sensing_voltages == [0.0]   # a strip
    loop.emergency_stop(True)
    loop.offer([6000.0])
    loop.step(300)
    assert backend.sensing_voltages == [0.0] and backend.drives == [0.0]
    loop.emergency_stop(False)
    loop.offer([6000.0])
    loop.step(301)
    assert backend.sensing_voltages != [0.0]
    loop.deactivate()
    assert backend.sensing_voltages == [0.0]


def test_strain_control_on_a_strip_whose_strain_is_too_old_to_act_on_is_refused():
    strip = plant_values(control_mode='strain', feedback='capacitance')
    settings = PlantSettings.of(strip, SimulatedBackend)
    lag = joint_sensing(settings).sensings[0].lock_in.lag
    assert 0.0 < lag < strip['feedback_delay_limit']
    with pytest.raises(ParameterError, match=f'{lag * 1e3:.3g} ms old .* over '
                                             'feedback_delay_limit 10 ms'):
        PlantSettings.of(dict(strip, feedback_delay_limit=0.01), SimulatedBackend)
    PlantSettings.of(dict(strip, feedback_delay_limit=0.01, feedback='stroke'),
                     SimulatedBackend)


def strain_loop(feedback):
    """Return (PlantLoop, JointControl, backend) of the plant on the strip, control_mode strain."""
    settings = PlantSettings.of(plant_values(control_mode='strain', feedback=feedback),
                                SimulatedBackend)
    limits = GuardLimits(max_voltage=10000.0, command_timeout=0.5, slew_rate=0.0)
    loop = PlantLoop(('j',), limits, round(PERIOD * 1e9), Log(),
                     simulated=SimulatedTime(1.0, 1.0, 1.0))
    backend = SimulatedBackend.from_settings(settings, {})
    loop.configure(backend, limits.max_voltage)
    loop.control = joint_control(settings)
    loop.sensing = joint_sensing(settings)
    loop.activate()
    return loop, loop.control, backend


def test_the_plants_controller_models_the_drive_pair_not_the_whole_pouch():
    loop, control, backend = strain_loop('stroke')
    for index in range(1500):
        if index % 50 == 0:
            control.offer(Setpoints({0: 0.03}))
        sample = loop.step(index)
    # the feedforward holds the drive pair (0.8 of the force) at 3 %: the integral
    # stays near 1 (a model of the whole pouch needs 1 / 0.8 of its phi)
    assert control.controllers[0].status.gain_correction == pytest.approx(1.0, abs=0.03)
    assert sample.readings.stroke[0] / backend.actuator.rest_length == pytest.approx(
        0.03, rel=0.02)
    assert control.scales == [pytest.approx(math.sqrt(0.8))]


def test_the_strips_strain_reaches_the_controller_as_old_as_the_lock_ins_lag():
    loop, control, _ = strain_loop('capacitance')
    sensing = loop.sensing.sensings[0]
    ages = []
    for index in range(3300):
        if index >= 3000 and index % 50 == 0:
            control.offer(Setpoints({0: 0.01}))
        loop.step(index)
        if index > 3000 and sensing.latest.valid:
            ages.append(control.controllers[0].status.feedback_age)
    assert sensing.lock_in.lag > 0.0
    assert ages and ages == pytest.approx([sensing.lock_in.lag] * len(ages))
    assert sensing.latest.lag == pytest.approx(sensing.lock_in.lag)
