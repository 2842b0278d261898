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

"""The model observer: strain from the model corrected by the current, with the model off too."""

import math

import numpy as np
import pytest

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.sensing.capacitance_map import Calibration
from hasel_ros.sensing.model_observer import ModelObserver
from hasel_ros.sensing.self_sensing import SelfSensing

RESISTANCE = 2e7
"""Ohm: the rig's series resistance."""

PERIOD = 1e-3


def viscous(**changes):
    """Return the Fig. 3 viscous actuator behind RESISTANCE, with ``changes``."""
    values = dict(load_parameters(preset_path('fig3_viscous')), series_resistance=RESISTANCE)
    return Actuator.from_mapping(dict(values, **changes))


def square(model, plant, seed=0, cycles=3, lost=(), calibration=Calibration()):
    """
    Run SelfSensing of ``model`` on the ``plant``'s square wave (0.25 Hz, after 1.5 s at 0 V).

    The monitor's noise is 1 % of amplitude / R, its offset 0.5 %; the samples
    ``lost`` give NaN.  Return (true strain, sensed strain, its standard
    error, the charge estimator's strain, SelfSensing) from the first step on.
    """
    peak = model.amplitude / RESISTANCE
    backend = SimulatedBackend(plant, monitors=CurrentMonitor(0.01 * peak, 0.005 * peak,
                                                              seed=seed))
    sensing = SelfSensing(PouchStack(model), PERIOD, calibration)
    charge_only = SelfSensing(PouchStack(model), PERIOD, calibration, observer=False)
    times = np.arange(round((1.5 + cycles * 4.0) / PERIOD)) * PERIOD
    voltages = np.where((times >= 1.5) & (((times - 1.5) % 4.0) < 2.0), model.amplitude, 0.0)
    rows = np.full((len(times), 4), np.nan)
    for k, (t, voltage) in enumerate(zip(times.tolist(), voltages.tolist())):
        reading = backend.read(t)
        current = math.nan if k in lost else reading.current
        sensed, by_charge = sensing.update(voltage, current), charge_only.update(voltage,
                                                                                 current)
        rows[k, 0] = reading.stroke / plant.rest_length
        if sensed.valid:
            rows[k, 1:3] = sensed.strain, sensed.error
        if by_charge.valid:
            rows[k, 3] = by_charge.strain
        backend.apply(voltage)
    start = round(1.5 / PERIOD)
    return (*rows[start:].T, sensing)


def rms(sensed, true, e_eq):
    """Return the RMS of ``sensed`` less ``true`` over its finite samples, share of e_eq."""
    valid = np.isfinite(sensed)
    return np.sqrt(np.mean((sensed[valid] - true[valid]) ** 2)) / e_eq


def test_the_observer_follows_the_plant_closer_than_the_charge_and_everywhere():
    actuator = viscous()
    true, sensed, error, by_charge, _ = square(actuator, actuator)
    e_eq = actuator.equilibrium_strain()
    # through the falls and rests too: only the first rise, before the factors are
    # learnt, has samples whose standard error is beyond the tolerance
    assert np.isfinite(sensed).mean() > 0.98
    assert rms(sensed, true, e_eq) < 0.03
    assert rms(sensed, true, e_eq) < rms(by_charge, true, e_eq)
    # its standard error says how far it is: the normalized error is neither far above 1
    normalized = (sensed - true) / error
    moving = true > 0.1 * e_eq
    assert 0.2 < np.sqrt(np.mean(normalized[moving] ** 2)) < 3.0


@pytest.mark.parametrize('name, factor, column', [('viscosity', 1.2, 1), ('load_mass', 0.8, 0)])
def test_with_the_plant_off_from_the_model_the_observer_learns_the_factor(name, factor,
                                                                          column):
    model = viscous()
    plant = viscous(**{name: factor * getattr(model, name)})
    true, sensed, _, by_charge, sensing = square(model, plant, seed=1)
    e_eq = plant.equilibrium_strain()
    last = slice(-round(4.0 / PERIOD), None)            # the last cycle, the factors learnt
    assert rms(sensed[last], true[last], e_eq) < 0.03
    assert rms(sensed, true, e_eq) < rms(by_charge, true, e_eq)
    factors = sensing.observer.factors
    # a viscosity's error is the viscosity factor's; a lighter load, a stronger force
    expected = factor if column == 1 else 1.0 / factor
    assert factors[column] == pytest.approx(expected, rel=0.1)


def test_a_map_10_percent_off_is_learnt_as_the_capacitance_factor():
    actuator = viscous()
    true, sensed, _, by_charge, sensing = square(actuator, actuator, seed=2,
                                                 calibration=Calibration(gain=1.1))
    e_eq = actuator.equilibrium_strain()
    assert rms(sensed, true, e_eq) < 0.03
    assert rms(by_charge, true, e_eq) > 2.0 * rms(sensed, true, e_eq)
    assert sensing.observer.factors[2] * 1.1 == pytest.approx(1.0, abs=0.03)


def test_a_lost_current_gives_no_strain_and_the_model_carries_the_state_over_it():
    actuator = viscous()
    start = round(1.5 / PERIOD)
    lost = range(start + 2300, start + 2400)            # 0.1 s into the fall
    true, sensed, _, _, _ = square(actuator, actuator, lost=lost)
    assert np.isnan(sensed[2300:2400]).all()
    after = slice(2400, 2600)
    assert np.isfinite(sensed[after]).all()
    assert np.abs(sensed[after] - true[after]).max() < 0.05 * actuator.equilibrium_strain()


def test_the_observer_refuses_what_it_cannot_observe():
    with pytest.raises(ValueError, match='series_resistance or current_limit'):
        ModelObserver(PouchStack(viscous(series_resistance=0.0)), PERIOD, 0.5)
    with pytest.raises(ValueError, match='rise_time'):
        ModelObserver(PouchStack(viscous()), PERIOD, 0.0)


def test_a_reset_puts_the_state_at_rest_and_keeps_the_learnt_factors():
    model = viscous()
    _, _, _, _, sensing = square(model, viscous(viscosity=1.2 * model.viscosity), cycles=1)
    observer = sensing.observer
    learnt = observer.factors
    observer.drive(6000.0)
    for _ in range(300):
        observer.measure(math.nan, 0.0, math.nan)       # no current: the model alone
    assert observer.strain[0] > 0.0 and observer.estimate().charge > 0.0
    observer.reset()
    assert observer.strain == (0.0, 0.0) and observer.estimate().charge == 0.0
    assert observer.factors == pytest.approx(learnt, rel=1e-9) and learnt[1] > 1.05
