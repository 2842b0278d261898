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
A stack of pouches (units_in_series) by one rule in every tool: the plant's.

The recording is a 14-pouch stack of the geometry another lab measured
(90.25 x 9.86 mm pouches, 15 um film, 170 g), simulated by the plant's
backend and driven by a staircase from 250 V to 8 kV.
"""

import json

import numpy as np
import pytest
import yaml

from hasel_ros.analysis import identification
from hasel_ros.cli import analyze, identify, predict, simulate, sweep
from hasel_ros.config.node_settings import FIG3_VISCOUS
from hasel_ros.config.paramfile import WILDCARD
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.model.simulator import simulate as simulate_pouch

UNITS = 14
STACK = {**FIG3_VISCOUS, 'width': 0.09025, 'length': 0.00986, 'film_thickness': 15e-6,
         'relative_permittivity': 3.15, 'load_mass': 0.17, 'viscosity': 0.05,
         'amplitude': 8000.0, 'units_in_series': UNITS}
"""The stack's parameter file (/** section), SI units."""

LEVELS = (250.0, 1000.0, 2000.0, 3000.0, 4000.0, 5500.0, 7000.0, 8000.0)
"""The staircase, V: each held 1 s after 0.5 s at 0 V, then 2 s at 0 V."""


def staircase(rate=1000.0):
    """Return (times s, voltages V) of the staircase."""
    times = np.arange(int((0.5 + len(LEVELS) + 2.0) * rate)) / rate
    step = np.floor(times - 0.5).astype(int)
    voltages = np.where((times >= 0.5) & (step < len(LEVELS)),
                        np.take(LEVELS, np.clip(step, 0, len(LEVELS) - 1)), 0.0)
    return times, voltages


def parameter_file(path, values):
    """Write ``values`` as the /** section of a parameter file; return its path."""
    path.write_text(yaml.safe_dump({WILDCARD: {'ros__parameters': values}}))
    return str(path)


def record(path, times, voltages):
    """Drive the stack through the simulated plant's backend; 0.5 % noise; write a CSV."""
    stack = PouchStack.from_mapping(STACK)
    backend = SimulatedBackend(stack.pouch, stack.units_in_series)
    backend.configure()
    backend.activate()
    strokes = []
    for time, voltage in zip(times, voltages):
        strokes.append(backend.read_all(time).stroke[0])
        backend.apply_all([voltage])
    strokes = np.array(strokes)
    strokes += np.random.default_rng(14).normal(0.0, 0.005 * np.ptp(strokes), strokes.size)
    np.savetxt(path, np.column_stack((times, voltages, strokes)), delimiter=',',
               header='time,voltage,stroke', comments='', fmt='%.9g')
    return path, times, voltages, strokes


@pytest.fixture
def recording(tmp_path):
    """Return the stack's staircase: (CSV path, times s, voltages V, strokes m)."""
    return record(tmp_path / 'staircase.csv', *staircase())


def read_csv(text):
    """Return (header names, rows) of a CSV text."""
    rows = text.splitlines()
    return rows[0].split(','), np.loadtxt(rows[1:], delimiter=',', ndmin=2)


def test_the_stack_is_built_by_one_rule_and_checked():
    stack = PouchStack.from_mapping(STACK)
    assert stack.units_in_series == UNITS and stack.describe() == 'a stack of 14 pouches'
    assert stack.rest_length == pytest.approx(UNITS * stack.pouch.rest_length)
    assert stack.strain(1e-3) == pytest.approx(1e-3 / stack.pouch.rest_length)
    measured = PouchStack.from_mapping({**STACK, 'rest_length': 0.2})
    assert measured.rest_length == 0.2 and measured.strain(1e-3) == pytest.approx(UNITS * 5e-3)
    for bad in (0, 101, 2.5, True):
        with pytest.raises(ParameterError, match='units_in_series'):
            PouchStack.from_mapping({**STACK, 'units_in_series': bad})
    with pytest.raises(ValueError, match='units_in_series'):
        SimulatedBackend(stack.pouch, 101)


def test_identify_then_simulate_from_its_file_reproduces_the_recording(tmp_path, recording,
                                                                       capsys):
    path, times, voltages, strokes = recording
    params = parameter_file(tmp_path / 'start.yaml', {**STACK, 'viscosity': 0.2,
                                                      'relative_permittivity': 2.5})
    fitted = tmp_path / 'fitted.yaml'
    assert identify.main([str(path), '--params', params, '--output', str(fitted), '--json']) == 0
    reported = json.loads(capsys.readouterr().out)['rms_residual']
    assert simulate.main(['--params', str(fitted), '--voltage-file', str(path),
                          '--rate', '1000']) == 0
    header, table = read_csv(capsys.readouterr().out)
    assert header == ['time', 'voltage', 'stroke', 'strain', 'pouch_stroke']
    assert table.shape[0] == times.size
    np.testing.assert_allclose(table[:, 4] * UNITS, table[:, 2], rtol=1e-8, atol=1e-15)
    rms = np.sqrt(np.mean((table[:, 2] - strokes) ** 2)) / np.ptp(strokes)
    assert abs(rms - reported) <= 0.005, (rms, reported)
    assert rms < 0.01


def test_analyze_and_predict_give_the_stacks_strain_and_stroke(tmp_path, capsys):
    times = np.arange(4000) / 1000.0
    path, *_ = record(tmp_path / 'step.csv', times,
                      np.where((times >= 0.5) & (times < 2.5), 8000.0, 0.0))
    params = parameter_file(tmp_path / 'stack.yaml', STACK)
    assert analyze.main([str(path), '--params', params, '--json']) == 0
    cycles = json.loads(capsys.readouterr().out)
    pouch = PouchStack.from_mapping(STACK).pouch
    assert cycles[0]['e_eq'] == pytest.approx(pouch.equilibrium_strain(8000.0), rel=0.05)
    assert analyze.main([str(path), '--params', params]) == 0
    assert 'samples of a stack of 14 pouches' in capsys.readouterr().out
    assert predict.main(['--params', params, '--json']) == 0
    model = json.loads(capsys.readouterr().out)
    assert model['units_in_series'] == UNITS
    assert model['stroke_eq'] == pytest.approx(
        UNITS * pouch.rest_length * pouch.equilibrium_strain(8000.0))
    assert model['rest_length'] == pytest.approx(UNITS * pouch.rest_length)


def test_sweep_gives_the_stacks_stroke(tmp_path, capsys):
    params = parameter_file(tmp_path / 'stack.yaml', STACK)
    assert sweep.main(['--params', params, '--x', 'amplitude:4000:8000:2',
                       '--y', 'load_mass:0.1:0.2:2', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['units_in_series'] == UNITS
    pouch = PouchStack.from_mapping(STACK).pouch
    for point in result['points']:
        assert point['stack_stroke_eq'] == pytest.approx(
            UNITS * pouch.rest_length * point['e_eq'])


def test_simulate_of_one_pouch_keeps_its_columns(capsys):
    assert simulate.main(['--preset', 'fig3_viscous', '--duration', '0.2']) == 0
    header, table = read_csv(capsys.readouterr().out)
    assert header == ['time', 'voltage', 'stroke', 'strain']
    times = np.arange(table.shape[0]) / 1000.0
    pouch = PouchStack.from_mapping(FIG3_VISCOUS).pouch
    expected = simulate_pouch(pouch, times, table[:, 1])
    np.testing.assert_array_equal(table[:, 2], np.array([float(f'{v:.9g}')
                                                         for v in expected.stroke]))


def test_identify_reports_strain_of_a_measured_rest_length(make_fig3):
    truth = make_fig3(0.96)
    times = np.arange(4000) / 1000.0
    voltages = np.where((times >= 0.05) & (times < 2.0), truth.amplitude, 0.0)
    strokes = 3 * simulate_pouch(truth, times, voltages).stroke
    result = identification.identify(truth, times, voltages, strokes, units_in_series=3,
                                     rest_length=6 * truth.rest_length)
    assert result.measured['e_eq'] == pytest.approx(truth.equilibrium_strain() / 2, rel=0.01)
    assert result.model['e_eq'] == pytest.approx(truth.equilibrium_strain() / 2, rel=0.01)
