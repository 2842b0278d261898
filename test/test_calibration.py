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

"""The capacitance map's calibration from a recording: gain and offset of a rig recovered."""

import numpy as np
import pytest

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.sensing.calibration import fit_calibration
from hasel_ros.sensing.capacitance_map import CapacitanceMap

RESISTANCE = 2e7
"""Ohm: the amplifier's series resistance of the tests' rig."""

PERIOD = 1e-3

GAIN, STRAY = 0.8, 2e-10
"""The rig: its current monitor reads 0.8 x the current, and 200 pF lie beside the pouch."""

STAIRCASE = (3000.0, 4000.0, 5000.0, 6000.0, 7000.0) * 2
"""V of the holds, each 3 s from a rest at 0 V of 1.5 s, alternating in sign."""


def rig_stack():
    """Return the rig: the Fig. 3 viscous actuator behind RESISTANCE."""
    pouch = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
    return PouchStack(pouch.with_values(series_resistance=RESISTANCE))


@pytest.fixture(scope='module')
def rig():
    return rig_stack()


def rig_recording(stack, levels=STAIRCASE, gain=GAIN, stray=STRAY, seed=3):
    """
    Return (times s, voltages V, monitored currents A, strokes m) of the rig under ``levels``.

    The rig's capacitance is ``gain`` x the model's + ``stray`` (F): its monitor
    reads ``gain`` x the model's current, and the stray capacitance beside the
    pouch takes stray x dV_pouch/dt, its charge over each interval (the
    pouch's voltage is the model's), through a monitor with a noise of 1 % of
    the peak current (amplitude / R) and an offset of 0.5 %.
    """
    voltages = [0.0] * int(2.0 / PERIOD)
    for index, level in enumerate(levels):
        voltages += [(-1) ** index * level] * int(3.0 / PERIOD) + [0.0] * int(1.5 / PERIOD)
    voltages = np.array(voltages)
    times = np.arange(voltages.size) * PERIOD
    peak = stack.pouch.amplitude / RESISTANCE
    backend = SimulatedBackend(stack.pouch)
    monitor = CurrentMonitor(0.01 * peak, 0.005 * peak, seed=seed)
    currents, strokes, before = np.empty(times.size), np.empty(times.size), 0.0
    for k, (time, voltage) in enumerate(zip(times, voltages)):
        reading = backend.read(time)
        pouch = float(backend.simulator.electrical()[0][0])
        currents[k] = monitor.measure(gain * reading.current + stray * (pouch - before) / PERIOD)
        strokes[k], before = reading.stroke, pouch
        backend.apply(voltage)
    return times, voltages, currents, strokes


@pytest.fixture(scope='module')
def fitted(rig):
    return fit_calibration(rig, *rig_recording(rig))


def test_the_fit_recovers_the_rigs_gain_and_offset_within_two_standard_errors(fitted):
    assert fitted.samples.size == len(STAIRCASE)
    assert abs(fitted.gain - GAIN) < 2 * fitted.gain_error
    assert abs(fitted.offset - STRAY) < 2 * fitted.offset_error
    assert fitted.gain_error < 0.04 and fitted.offset_error < 0.3 * STRAY
    # The uncalibrated map is refused by the same test: it is far outside the errors.
    assert abs(1.0 - fitted.gain) > 4 * fitted.gain_error
    assert abs(0.0 - fitted.offset) > 3 * fitted.offset_error


def test_the_fitted_map_senses_the_holds_strain_and_the_model_map_does_not(rig, fitted):
    model = CapacitanceMap(rig.pouch)
    unfitted = np.sqrt(np.mean((model.strain(fitted.capacitance) - fitted.strain) ** 2))
    assert fitted.rms_strain < 0.5 * unfitted


def test_a_dropout_or_an_unknown_voltage_loses_its_hold_only(rig):
    times, voltages, currents, strokes = rig_recording(rig)
    currents[int(2.1 / PERIOD)] = np.nan              # in the first hold
    voltages[int(6.6 / PERIOD)] = np.nan              # in the second
    strokes[:] = np.where(times > 42.5, np.nan, strokes)     # the last without a stroke
    result = fit_calibration(rig, times, voltages, currents, strokes)
    assert result.samples.size == len(STAIRCASE) - 3 and np.all(times[result.samples] > 11.0)


def test_holds_at_one_voltage_cannot_tell_gain_from_offset(rig):
    with pytest.raises(ValueError, match='cannot be told apart'):
        fit_calibration(rig, *rig_recording(rig, levels=(6000.0,) * 4))


def test_too_few_holds_or_an_ideal_source_are_refused(rig):
    times, voltages, currents, strokes = rig_recording(rig, levels=(6000.0, 3000.0))
    with pytest.raises(ValueError, match='2 settled hold.*fewer than 4'):
        fit_calibration(rig, times, voltages, currents, strokes)
    with pytest.raises(ValueError, match='series_resistance or current_limit'):
        fit_calibration(PouchStack(rig.pouch.with_values(series_resistance=0.0)), times,
                        voltages, currents, strokes)
    with pytest.raises(ValueError, match='one value a sample'):
        fit_calibration(rig, times, voltages, currents[:-1], strokes)
