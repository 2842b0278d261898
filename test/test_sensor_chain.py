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

"""The measurement chain: its maths, batch against streaming, and where it acts."""

import math

import numpy as np
import pytest

from hasel_ros.analysis import cycle_analysis
from hasel_ros.cli import simulate as simulate_cli
from hasel_ros.config.paramfile import write_parameters
from hasel_ros.hardware import protocol
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.emulated_device import Device
from hasel_ros.model import geometry, prediction
from hasel_ros.model.actuator import Actuator, ParameterError, PouchStack
from hasel_ros.model.sensor_chain import ChainTerms, reported, SensorChain
from hasel_ros.model.simulator import simulate

POUCH = Actuator(width=0.09025, length=0.00986, film_thickness=15e-6, relative_permittivity=3.15,
                 viscosity=0.05, load_mass=0.17, amplitude=5500.0)
"""One pouch of a 14-pouch stack like a lab's rig."""

CHAIN = {'sensor_window': 0.3, 'sensor_time_constant': 0.02, 'sensor_delay': 0.01,
         'stroke_offset': 4e-5}


def streamed(terms, times, strokes):
    chain = SensorChain(terms)
    return np.array([chain.report(t, x) for t, x in zip(times.tolist(), strokes.tolist())])


@pytest.mark.parametrize('terms', [ChainTerms(0.3, 0.02, 0.01, 4e-5), ChainTerms(window=0.3),
                                   ChainTerms(time_constant=0.05), ChainTerms(delay=0.013),
                                   ChainTerms(offset=-1e-3)])
@pytest.mark.parametrize('uniform', [True, False])
def test_the_streaming_chain_reports_what_the_batch_one_does(terms, uniform):
    rng = np.random.default_rng(3)
    times = np.arange(4000) * 1e-3 if uniform else np.sort(rng.uniform(0.0, 4.0, 4000))
    strokes = 1e-3 * (np.sin(7.0 * times) + (times > 1.0)) + rng.normal(0.0, 1e-5, times.size)
    assert np.allclose(streamed(terms, times, strokes), reported(terms, times, strokes),
                       rtol=0.0, atol=1e-15)


def test_a_step_is_reported_as_the_chains_closed_form():
    times = np.arange(3000) * 1e-3
    step = np.where(times >= 1.0, 1.0, 0.0)
    step[1000] = 0.0            # the step completes at 1.001 s: a ramp over one sample
    window, lag, delay, offset = 0.3, 0.05, 0.02, 0.25
    # the moving average of the ramped step, delayed: a ramp of the window's length
    averaged = reported(ChainTerms(window=window, delay=delay), times, step)
    late = times - delay - 1.0005           # the middle of the one-sample ramp
    assert np.allclose(averaged[np.abs(late) > 2e-3],
                       np.clip(late / window, 0.0, 1.0)[np.abs(late) > 2e-3], atol=2e-3)
    # the lag of a held value: 1 - exp(-t / tau) after the edge
    lagged = reported(ChainTerms(time_constant=lag), times, step)
    after = times > 1.01
    assert np.allclose(lagged[after], 1.0 - np.exp(-(times[after] - 1.0005) / lag), atol=2e-4)
    assert np.array_equal(reported(ChainTerms(offset=offset), times, step), step + offset)
    assert reported(ChainTerms(), times, step) is not step          # off: a copy, unchanged
    assert np.array_equal(reported(ChainTerms(), times, step), step)


def test_the_chain_terms_are_settings_off_by_default_and_checked():
    assert all(getattr(POUCH, name) == 0.0 for name in CHAIN)
    assert ChainTerms.of(POUCH).off and not ChainTerms.of(POUCH.with_values(**CHAIN)).off
    for name, bad in (('sensor_window', -0.1), ('sensor_delay', math.inf),
                      ('sensor_time_constant', 11.0), ('stroke_offset', 2.0)):
        with pytest.raises(ParameterError, match=name):
            POUCH.with_values(**{name: bad})


def test_the_chain_leaves_the_actuator_and_its_equilibrium_alone():
    times = np.arange(3000) * 1e-3
    voltages = np.where(times >= 0.5, 5500.0, 0.0)
    chained = POUCH.with_values(**CHAIN)
    plain = simulate(PouchStack(POUCH, 14).model_pouch, times, voltages)
    own = simulate(PouchStack(chained, 14).model_pouch, times, voltages)
    assert np.array_equal(plain.stroke, own.stroke)
    assert chained.equilibrium_strain() == POUCH.equilibrium_strain()
    seen = PouchStack(chained, 14).reported_stroke(times, own.stroke)
    assert not np.allclose(seen, 14 * own.stroke)
    assert seen[0] == CHAIN['stroke_offset']


def test_the_simulated_plant_reports_through_the_chain():
    chained = POUCH.with_values(**CHAIN)
    backend = SimulatedBackend(chained, 14)
    backend.configure()
    times = np.arange(1, 2000) * 1e-3
    strokes, own = [], []
    for time in times.tolist():
        if time >= 0.2:
            backend.apply(5000.0)
        strokes.append(backend.read(time).stroke)
        own.append(14 * backend.simulator.state().stroke[0])
    again = backend.read(times[-1]).stroke                 # a read at the same time
    expected = reported(ChainTerms.of(chained), times, np.array(own))
    assert np.allclose(strokes, expected, rtol=0.0, atol=1e-12) and again == strokes[-1]
    assert strokes[0] == pytest.approx(CHAIN['stroke_offset'])
    backend.reset()
    assert backend.read(1e-3).stroke == pytest.approx(CHAIN['stroke_offset'])


def test_simulate_writes_the_reported_and_the_actuators_stroke(tmp_path):
    path = tmp_path / 'rig.yaml'
    write_parameters(path, {**POUCH.as_dict(), **CHAIN, 'units_in_series': 14})
    output = tmp_path / 'run.csv'
    assert simulate_cli.main(['--params', str(path), '--set', 'frequency=0.25', '--cycles', '1',
                              '--rate', '1000', '--output', str(output)]) == 0
    table = np.genfromtxt(output, delimiter=',', names=True)
    assert {'stroke', 'strain', 'actuator_stroke', 'pouch_stroke'} <= set(table.dtype.names)
    assert np.allclose(table['actuator_stroke'], 14 * table['pouch_stroke'])
    assert np.allclose(table['stroke'], reported(ChainTerms.of(POUCH.with_values(**CHAIN)),
                                                 table['time'], table['actuator_stroke']),
                       atol=1e-9)
    stack = PouchStack(POUCH, 14)
    assert np.allclose(table['strain'], table['stroke'] / stack.rest_length)


def test_the_prediction_is_what_the_sensor_would_see():
    chained = POUCH.with_values(**CHAIN)
    own, seen = prediction.predict(POUCH, 5000.0), prediction.predict(chained, 5000.0)
    assert seen.source == 'sensor chain' and own.source != 'sensor chain'
    assert seen.t_rise > 0.5 * CHAIN['sensor_window'] > 5 * own.t_rise   # an overshoot: < W
    assert seen.e_eq == pytest.approx(own.e_eq + CHAIN['stroke_offset'] / POUCH.rest_length)
    # the analysis of a simulated recording through the chain measures the same
    times = np.arange(8000) * 5e-4
    voltages = np.where((times >= 0.1) & (times < 2.0), 5000.0, 0.0)
    strokes = PouchStack(chained).reported_stroke(times, simulate(chained, times, voltages).stroke)
    (cycle,) = cycle_analysis.analyze(chained, times, voltages, strokes).cycles
    assert cycle.t_rise == pytest.approx(seen.t_rise, rel=0.02)
    assert cycle.t_fall == pytest.approx(seen.t_fall, rel=0.02)


def test_a_liquid_layer_raises_the_threshold_as_a_thicker_film_would():
    layer = 30e-6
    wet = POUCH.with_values(liquid_layer=layer)
    thickness = POUCH.film_thickness + layer * POUCH.relative_permittivity / (2.0 * 2.7)
    assert wet.effective_thickness == pytest.approx(thickness)
    threshold = geometry.PHI_ZIPPING_THRESHOLD
    assert wet.voltage_for_phi(threshold) == pytest.approx(
        POUCH.voltage_for_phi(threshold) * math.sqrt(thickness / POUCH.film_thickness))
    assert wet.equilibrium_strain(5500.0) < POUCH.equilibrium_strain(5500.0)
    assert wet.zipped_capacitance == pytest.approx(
        POUCH.zipped_capacitance * POUCH.film_thickness / thickness)


def emulated_strokes(actuator, count=400, rate=200.0):
    """Return the strokes (m) an emulated 14-pouch device reports, 5 kV from sample 40."""
    unit = Device(actuator, protocol.Identity(1, 8000.0, 4e5, rate, 1.0, 'unit'),
                  units_in_series=14)
    strokes = []
    for k in range(count):
        now = k / rate
        if k == 1:
            assert unit.handle(b'ARM\n', now) == b'OK ARM\n'
        if k >= 1:
            assert unit.handle(f'V {5000.0 if k >= 40 else 0.0:.1f}\n'.encode(),
                               now) == b'OK V\n'
        strokes.append(protocol.parse_line(unit.tick()).stroke)
    return np.arange(count) / rate, np.array(strokes)


def test_the_emulated_device_reports_through_the_chain():
    chained = POUCH.with_values(**CHAIN)
    times, seen = emulated_strokes(chained)
    _, own = emulated_strokes(POUCH)
    assert np.allclose(seen, reported(ChainTerms.of(chained), times, own), rtol=1e-8,
                       atol=1e-12)
    assert seen[0] == pytest.approx(CHAIN['stroke_offset']) and np.ptp(own) > 1e-3
