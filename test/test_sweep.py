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

"""The sweep executable: grids of two parameters, its outputs and its budget."""

import csv
import io
import json

import pytest

from hasel_ros.cli import sweep
from hasel_ros.model import prediction


def run(capsys, *argv):
    status = sweep.main(['--preset', 'fig3_viscous', *argv])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_csv_over_viscosity_and_load_matches_predict(capsys, viscous):
    status, out, _ = run(capsys, '--x', 'viscosity:0.0046:0.96:2:log',
                         '--y', 'load_mass:0.6:1.2:2')
    assert status == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert list(rows[0]) == ['viscosity', 'load_mass', *sweep.COLUMNS] and len(rows) == 4
    fig3 = rows[1]
    assert (float(fig3['viscosity']), float(fig3['load_mass'])) == (0.96, 0.6)
    expected = prediction.predict(viscous)
    assert fig3['regime'] == expected.regime == 'viscous' and rows[0]['regime'] == 'inertial'
    for key in ('t_rise', 't_fall', 'e_eq', 'tau_ratio'):
        assert float(fig3[key]) == pytest.approx(getattr(expected, key), rel=1e-3)


def test_json_over_phi_and_tau_ratio(capsys):
    status, out, _ = run(capsys, '--x', 'tau_ratio:1e-5:1e-1:3:log', '--y', 'phi:0.05:2:2',
                         '--json')
    result = json.loads(out)
    assert status == 0 and (result['x'], result['y']) == ('tau_ratio', 'phi')
    points = result['points']
    assert [p['tau_ratio'] for p in points[:3]] == pytest.approx([1e-5, 1e-3, 1e-1])
    assert [p['phi'] for p in points[::3]] == pytest.approx([0.05, 2.0])
    below = points[0]
    assert below['regime'] == 'unknown' and below['t_rise'] is None
    assert [p['regime'] for p in points[3:]] == ['inertial', 'viscous', 'viscous']
    assert points[3]['t_fall'] < points[4]['t_fall'] < points[5]['t_fall']


def test_plot_is_written(capsys, tmp_path):
    path = tmp_path / 'map.png'
    status, _, _ = run(capsys, '--x', 'tau_ratio:1e-6:1e-1:6:log', '--y', 'phi:0.3:5:5:log',
                       '--plot', str(path), '--output', str(tmp_path / 'grid.csv'))
    assert status == 0 and path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert len((tmp_path / 'grid.csv').read_text().splitlines()) == 31


@pytest.mark.parametrize('argv, message', [
    (['--x', 'viscosity:1e-3:10:201:log', '--y', 'load_mass:0.05:2:200'], 'MAX_POINTS'),
    (['--x', 'amplitude:1e3:1e4:50', '--y', 'load_mass:0.05:2:50'], 'MAX_BOUNDARIES'),
    (['--x', 'viscosity:1e-3:10:2000', '--y', 'load_mass:0.05:2:2'], 'COUNT must be'),
    (['--x', 'colour:1:2:3', '--y', 'load_mass:0.05:2:2'], 'actuator parameter'),
    (['--x', 'viscosity:0:10:3:log', '--y', 'load_mass:0.05:2:2'], 'LOW > 0'),
    (['--x', 'phi:1:2000:2', '--y', 'load_mass:0.05:2:2'], 'amplitude'),
    (['--x', 'viscosity:1:2', '--y', 'load_mass:0.05:2:2'], 'NAME:LOW:HIGH:COUNT'),
])
def test_bad_grids_are_refused_with_status_2(capsys, argv, message):
    status, out, err = run(capsys, *argv)
    assert status == 2 and out == '' and message in err
