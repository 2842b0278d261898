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

"""The model's terms declared once (hasel_ros.model.terms): the registry and its readers."""

from dataclasses import fields
import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from hasel_ros.analysis import fit_names, identification
from hasel_ros.cli import identify as identify_cli
from hasel_ros.model import terms
from hasel_ros.model.actuator import (
    Actuator,
    ACTUATOR_SETTINGS,
    ELECTRICAL,
    EXTENSIONS,
    MEASUREMENT_CHAIN,
)
from hasel_ros.nodes import plant
from hasel_ros.settings import Setting

REPO = Path(__file__).resolve().parent.parent
BASELINE = REPO / 'test' / 'data' / 'terms_baseline.npz'


def _baseline_tool():
    """Import tools/make_terms_baseline.py: the cases the baseline was made of."""
    import importlib.util
    path = REPO / 'tools' / 'make_terms_baseline.py'
    spec = importlib.util.spec_from_file_location('make_terms_baseline', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('preset', ['fig3_viscous', 'fig3_inertial'])
def test_every_term_gives_the_trajectories_it_gave_before_the_registry(preset):
    tool = _baseline_tool()
    baseline = np.load(BASELINE)
    strokes = tool.case_strokes(preset, baseline['times'], baseline['voltages'])
    assert set(strokes) == {f'{preset} {case}' for case in tool.CASES}
    for key, stroke in strokes.items():
        reference = baseline[key]
        assert np.max(np.abs(stroke - reference)) <= 1e-9 * np.max(np.abs(reference)), key


def test_the_actuator_and_its_tables_are_the_registry():
    assert [f.name for f in fields(Actuator)] == list(terms.TERMS)
    assert ACTUATOR_SETTINGS == {name: term.setting for name, term in terms.TERMS.items()}
    assert EXTENSIONS == ('series_resistance', 'current_limit', 'stiffness',
                          'leakage_resistance')
    assert ELECTRICAL == ('series_resistance', 'current_limit', 'leakage_resistance')
    assert MEASUREMENT_CHAIN == ('sensor_window', 'sensor_time_constant', 'sensor_delay',
                                 'stroke_offset')
    assert identification.FITTABLE[:-1] == terms.fitted()
    assert list(identify_cli.UNITS) == list(identification.FITTABLE)
    assert identify_cli.UNITS['viscosity'] == 'Pa s' and identify_cli.UNITS['eta'] == ''
    assert fit_names.STACK_SCALED == {'series_resistance': 1, 'current_limit': -1,
                                      'stiffness': 1, 'leakage_resistance': 1}
    assert {'series_resistance', 'width', 'relative_permittivity'} <= plant.SENSING_CHANGES
    assert 'stiffness' not in plant.SENSING_CHANGES


def test_a_record_that_contradicts_itself_is_refused():
    spring = Setting(0.0, 'N/m', 'a spring', low=0.0, high=1.0)
    with pytest.raises(terms.TermError, match='kind'):
        terms.Term('spring', spring, 'springy')
    with pytest.raises(terms.TermError, match='force power'):
        terms.Term('spring', spring, 'electrical', force_power=1)
    with pytest.raises(terms.TermError, match='force power'):
        terms.Term('spring', spring, 'mechanical', force_power=terms.RESTORING_POWERS + 1)
    with pytest.raises(terms.TermError, match='off at 0'):
        terms.Term('spring', Setting(1.0, 'N/m', 'a spring', low=0.0, high=2.0), 'mechanical',
                   force_power=1)
    with pytest.raises(terms.TermError, match='already registered|before'):
        terms.register(terms.TERMS['stiffness'])


@pytest.fixture(scope='module')
def demo():
    """Run test/demo_term.py (two terms registered, nothing of hasel_ros changed): its JSON."""
    environment = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(REPO), os.environ.get('PYTHONPATH', '')])}
    done = subprocess.run([sys.executable, str(REPO / 'test' / 'demo_term.py')],
                          capture_output=True, text=True, env=environment, timeout=600,
                          cwd=REPO, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_a_registered_term_is_an_actuator_parameter_everywhere(demo):
    assert demo['settings'] == {'bias_spring': 'N/m', 'hardening': 'N/m^3'}
    assert demo['extensions'] == ['bias_spring', 'hardening']
    # a stack of 3 shares a force of power n out as 3^n times the joint's
    assert demo['model_pouch'] == [300.0, pytest.approx(27e9)]
    assert demo['stack_axis'] == pytest.approx(1e9)
    assert demo['fittable'] == ['bias_spring', 'hardening']
    assert demo['units'] == {'bias_spring': 'N/m', 'hardening': 'N/m^3'}
    assert demo['axis'] == 'hardening' and demo['sweep_values'] == pytest.approx([1e8, 1e9, 1e10])
    assert demo['reset'] == ['bias_spring']     # only the one declared to change the sensing
    assert demo['described'] == 'the model with hardening 1e+09 N/m^3'
    assert 'before hasel_ros.model.actuator is imported' in demo['late_register']


def test_a_registered_force_moves_the_model_as_its_physics_says(demo):
    # a second linear spring is the stiffness, on one pouch and shared out over a stack
    assert demo['bias_vs_stiffness'] == {'1': pytest.approx(0.0, abs=1e-15),
                                         '3': pytest.approx(0.0, abs=1e-15)}
    # the cubic spring holds the stroke back, more the stiffer it is
    assert demo['hardening_stroke'] < 0.9 * demo['free_stroke']
    assert demo['sweep_e_eq'][0] > demo['sweep_e_eq'][1] > demo['sweep_e_eq'][2] > 0.0
    # the static balance: a linear spring with the cubic's force at the settled stroke
    # settles there as well, and the static curve (geometry) agrees with the simulation
    assert demo['equivalent_linear_stroke'] == pytest.approx(demo['hardening_stroke'], rel=1e-6)
    assert demo['hardening_equilibrium'] == pytest.approx(demo['hardening_stroke'], rel=1e-6)
    # identify recovers it from a recording made with it, from a start 5x off
    assert demo['fitted'] == pytest.approx(2e9, rel=1e-4) and demo['rms'] < 1e-6
