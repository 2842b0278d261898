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

"""The colcon install tree and the ROS-free executables, run as a user would."""

import ast
import csv
import io
import json
import subprocess

import pytest

EXECUTABLES = ('predict', 'simulate', 'analyze', 'identify', 'plant', 'command', 'observer',
               'bringup')
"""The console entry points that must land in lib/hasel_ros (doc/interface.md)."""


def run(install_tree, name, *args):
    return subprocess.run([str(install_tree / 'lib' / 'hasel_ros' / name), *args],
                          capture_output=True, text=True, timeout=120)


def test_install_tree_layout(install_tree):
    for name in EXECUTABLES:
        assert (install_tree / 'lib' / 'hasel_ros' / name).is_file(), name
    assert (install_tree / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / 'hasel_ros').is_file()
    share = install_tree / 'share' / 'hasel_ros'
    assert (share / 'package.xml').is_file()
    assert {'fig3_viscous.yaml', 'fig3_inertial.yaml'} <= {p.name for p in
                                                           (share / 'config').iterdir()}


def test_predict_json(install_tree):
    result = run(install_tree, 'predict', '--preset', 'fig3_inertial', '--json')
    assert result.returncode == 0, result.stderr
    numbers = json.loads(result.stdout)
    assert {'phi', 'tau_i', 'tau_v', 'tau_ratio', 'regime', 'e_eq', 't_rise',
            't_fall'} <= set(numbers)
    assert numbers['regime'] == 'inertial'
    assert 0.0 < numbers['t_rise'] < numbers['t_fall'] < 0.1


def test_predict_voltage_option_and_table(install_tree):
    low = json.loads(run(install_tree, 'predict', '--preset', 'fig3_viscous', '--json',
                         '--voltage', '4000').stdout)
    high = json.loads(run(install_tree, 'predict', '--preset', 'fig3_viscous', '--json').stdout)
    assert low['e_eq'] < high['e_eq'] and low['phi'] == pytest.approx(high['phi'] * 4 / 9)
    table = run(install_tree, 'predict', '--preset', 'fig3_viscous')
    assert 'regime' in table.stdout and 'viscous' in table.stdout


def test_simulate_writes_the_csv_columns(install_tree, tmp_path):
    output = tmp_path / 'run.csv'
    result = run(install_tree, 'simulate', '--preset', 'fig3_viscous', '--cycles', '1',
                 '--output', str(output), '--summary')
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader(io.StringIO(output.read_text())))
    assert list(rows[0]) == ['time', 'voltage', 'stroke', 'strain']
    voltages = {float(row['voltage']) for row in rows}
    assert voltages == {0.0, 6000.0}
    assert max(float(row['strain']) for row in rows) == pytest.approx(0.03679, rel=1e-3)
    assert 't_R' in result.stdout and 'viscous' in result.stdout


def test_simulate_reverses_polarity_each_cycle(install_tree):
    result = run(install_tree, 'simulate', '--preset', 'fig3_viscous', '--cycles', '2',
                 '--rate', '100')
    rows = list(csv.DictReader(io.StringIO(result.stdout)))
    assert {float(row['voltage']) for row in rows} == {0.0, 6000.0, -6000.0}


@pytest.mark.parametrize('name, args, message', [
    ('predict', ['--preset', 'fig9'], 'unknown preset'),
    ('predict', ['--preset', 'fig3_viscous', '--set', 'load_mass=-1'], 'load_mass'),
    ('predict', ['--preset', 'fig3_viscous', '--set', 'mass=1'], 'NAME=VALUE'),
    ('predict', ['--params', '/nonexistent.yaml'], 'cannot read'),
    ('simulate', ['--preset', 'fig3_viscous', '--frequency', '-1'], 'frequency'),
    ('simulate', ['--preset', 'fig3_viscous', '--duty-cycle', '1.5'], 'duty_cycle'),
    ('simulate', ['--preset', 'fig3_viscous', '--rate', 'nan'], 'rate'),
])
def test_bad_input_exits_non_zero_with_a_message(install_tree, name, args, message):
    result = run(install_tree, name, *args)
    assert result.returncode == 2
    assert message in result.stderr and 'Traceback' not in result.stderr


def test_bad_parameter_file(install_tree, tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    width: 0.12\n    viscosity: fast\n')
    result = run(install_tree, 'predict', '--params', str(path))
    assert result.returncode == 2 and 'missing actuator parameter' in result.stderr


def test_launch_file_is_installed_and_starts_the_three_nodes(install_tree, repo):
    installed = install_tree / 'share' / 'hasel_ros' / 'launch' / 'hasel.launch.py'
    assert installed.read_text() == (repo / 'launch' / 'hasel.launch.py').read_text()
    tree = ast.parse(installed.read_text())
    started = [keyword.value.value for node in ast.walk(tree) if isinstance(node, ast.Call)
               for keyword in node.keywords if keyword.arg == 'executable']
    assert sorted(started) == ['command', 'observer', 'plant']
    assert any(isinstance(node, ast.FunctionDef) and node.name == 'generate_launch_description'
               for node in tree.body)
