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

"""The analyze executable, called in-process: outputs, options and errors."""

import csv
import json
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import get_typestore, Stores

from hasel_ros.analysis.cycle import CYCLE_KEYS
from hasel_ros.cli import analyze, simulate
from hasel_ros.model import prediction

CONTRACT_KEYS = {'t_on', 't_off', 'e_eq', 't_rise', 't_fall', 'overshoot', 'regime'}


@pytest.fixture(scope='module')
def viscous_csv(tmp_path_factory):
    """Two simulated cycles of the Fig. 3 viscous actuator, as simulate writes them."""
    path = tmp_path_factory.mktemp('runs') / 'viscous.csv'
    assert simulate.main(['--preset', 'fig3_viscous', '--cycles', '2', '--output',
                          str(path)]) == 0
    return path


def run_json(capsys, *args):
    status = analyze.main([*map(str, args), '--json'])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return json.loads(captured.out)


def test_json_cycles_match_the_model(capsys, viscous_csv, viscous):
    cycles = run_json(capsys, viscous_csv, '--preset', 'fig3_viscous')
    model = prediction.predict(viscous)
    assert len(cycles) == 2
    for cycle, t_on in zip(cycles, (0.5, 4.5)):
        assert CONTRACT_KEYS <= set(cycle)
        assert cycle['t_on'] == pytest.approx(t_on) and cycle['t_off'] == pytest.approx(t_on + 2)
        assert cycle['t_rise'] == pytest.approx(model.t_rise, abs=1e-3)
        assert cycle['t_fall'] == pytest.approx(model.t_fall, abs=1e-3)
        assert cycle['e_eq'] == pytest.approx(model.e_eq, rel=1e-4)
        assert cycle['regime'] == 'viscous' and cycle['status'] == 'ok'
    assert [np.sign(c['voltage']) for c in cycles] == [1.0, -1.0]


def test_table_csv_and_options(capsys, viscous_csv, tmp_path, viscous):
    table_csv = tmp_path / 'cycles.csv'
    assert analyze.main([str(viscous_csv), '--preset', 'fig3_viscous', '--csv',
                         str(table_csv), '--rest-length', '0.05', '--filter-window', '0.05',
                         '--voltage-threshold', '3000']) == 0
    out = capsys.readouterr().out
    assert 'viscous' in out and 't_R (ms)' in out and '|V| >= 3000 V' in out
    assert 'l0 = 50.000 mm' in out
    rows = list(csv.DictReader(table_csv.open()))
    assert list(rows[0]) == list(CYCLE_KEYS) and len(rows) == 2
    # The measured rest length scales the strain: e_eq shrinks by l0 / 0.05 m.
    expected = viscous.equilibrium_strain() * viscous.rest_length / 0.05
    assert float(rows[0]['e_eq']) == pytest.approx(expected, rel=1e-4)


def test_a_voltage_outside_the_model_is_n_a_in_the_table(capsys, viscous_csv, tmp_path):
    data = np.genfromtxt(viscous_csv, delimiter=',', names=True)
    absurd = tmp_path / 'absurd.csv'
    np.savetxt(absurd, np.column_stack((data['time'], data['voltage'] * 1e5, data['stroke'])),
               delimiter=',', header='time,voltage,stroke', comments='')
    assert analyze.main([str(absurd), '--preset', 'fig3_viscous']) == 0
    out = capsys.readouterr().out
    assert "model at 6e+05 kV: n/a (phi = 1.12e+10 is outside the model's range" in out
    assert len(run_json(capsys, absurd, '--preset', 'fig3_viscous')) == 2


def write_bag(bag, csv_path, joint='hasel', topic='/joint_states', others=()):
    """Write a simulate CSV as ``joint`` on ``topic``, and one Float64 on each of ``others``."""
    data = np.genfromtxt(csv_path, delimiter=',', names=True)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = typestore.types
    message_type = 'sensor_msgs/msg/JointState'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(topic, message_type, typestore=typestore)
        for other in others:
            writer.write(writer.add_connection(other, 'std_msgs/msg/Float64', typestore=typestore),
                         1, typestore.serialize_cdr(types['std_msgs/msg/Float64'](data=0.1),
                                                    'std_msgs/msg/Float64'))
        for time, voltage, stroke in zip(data['time'], data['voltage'], data['stroke']):
            nanoseconds = int(round(time * 1e9))
            stamp = types['builtin_interfaces/msg/Time'](sec=nanoseconds // 10 ** 9,
                                                         nanosec=nanoseconds % 10 ** 9)
            message = types[message_type](
                header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=''),
                name=[joint], position=np.array([stroke]), velocity=np.array([0.0]),
                effort=np.array([voltage]))
            writer.write(connection, nanoseconds,
                         typestore.serialize_cdr(message, message_type))
    return bag


def test_a_bag_gives_the_same_cycles_as_the_csv(capsys, viscous_csv, tmp_path):
    bag = write_bag(tmp_path / 'bag', viscous_csv)
    from_csv = run_json(capsys, viscous_csv, '--preset', 'fig3_viscous')
    from_bag = run_json(capsys, bag, '--preset', 'fig3_viscous')
    assert len(from_bag) == len(from_csv) == 2
    for a, b in zip(from_bag, from_csv):
        for key in ('t_on', 't_off', 't_rise', 't_fall', 'e_eq'):
            assert a[key] == pytest.approx(b[key], abs=1e-9)


def test_plot_draws_a_png(viscous_csv, tmp_path):
    pytest.importorskip('matplotlib')
    image = tmp_path / 'run.png'
    assert analyze.main([str(viscous_csv), '--preset', 'fig3_viscous', '--plot',
                         str(image)]) == 0
    assert image.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and image.stat().st_size > 10_000


def test_plot_without_matplotlib_says_so(capsys, viscous_csv, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'matplotlib', None)     # import matplotlib fails
    status = analyze.main([str(viscous_csv), '--preset', 'fig3_viscous', '--plot',
                           str(tmp_path / 'run.png')])
    assert status == 1 and 'matplotlib' in capsys.readouterr().err
    assert not (tmp_path / 'run.png').exists()


def test_no_cycle_exits_1_with_a_message(capsys, tmp_path):
    path = tmp_path / 'idle.csv'
    path.write_text('time,voltage,stroke\n' + ''.join(f'{k / 1000},0,0\n' for k in range(100)))
    assert analyze.main([str(path), '--preset', 'fig3_viscous', '--json']) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out) == [] and 'no cycle' in captured.err


@pytest.mark.parametrize('args, message', [
    (['--preset', 'fig9'], 'unknown preset'),
    (['--preset', 'fig3_viscous', '--set', 'load_mass=0'], 'load_mass'),
    (['--preset', 'fig3_viscous', '--window', '1'], 'statistics_window'),
    (['--preset', 'fig3_viscous', '--filter-window', '-1'], 'filter window'),
    (['--preset', 'fig3_viscous', '--rest-length', '0'], 'rest length'),
    (['--preset', 'fig3_viscous', '--voltage-threshold', 'nan'], 'voltage_threshold'),
    (['--preset', 'fig3_viscous', '--filter-window', '100'], '1e+05 samples of 0.001 s, more '
                                                             'than the limit of 1001'),
    (['--preset', 'fig3_viscous', '--filter-window', '1e308'], 'limit of 1001'),
])
def test_bad_options_exit_2_with_a_message(capsys, viscous_csv, args, message):
    assert analyze.main([str(viscous_csv), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


def test_bad_recordings_exit_2_with_a_message(capsys, tmp_path):
    missing = tmp_path / 'missing.csv'
    no_columns = tmp_path / 'columns.csv'
    no_columns.write_text('time,volts,stroke\n0,0,0\n')
    truncated = tmp_path / 'broken.mcap'
    truncated.write_bytes(b'\x89MCAP0\r\n\x01' + b'\x00' * 40)
    for path, message in ((missing, 'cannot read'), (no_columns, 'no column(s) voltage'),
                          (truncated, 'truncated or corrupt')):
        assert analyze.main([str(path), '--preset', 'fig3_viscous']) == 2
        err = capsys.readouterr().err
        assert message in err and 'Traceback' not in err


def test_a_missing_topic_or_joint_lists_what_the_bag_has(capsys, viscous_csv, tmp_path):
    # bringup --actuators finger1 publishes joint finger1 on /joint_states
    bag = write_bag(tmp_path / 'run1', viscous_csv, joint='finger1',
                    others=('/finger1/rise_time',))
    assert analyze.main([str(bag), '--preset', 'fig3_viscous',
                         '--topic', '/finger1/joint_states']) == 2
    err = capsys.readouterr().err
    assert ("has no topic '/finger1/joint_states'; it has: "
            '/joint_states (sensor_msgs/msg/JointState), '
            '/finger1/rise_time (std_msgs/msg/Float64)') in err
    assert analyze.main([str(bag), '--preset', 'fig3_viscous',
                         '--topic', '/finger1/rise_time']) == 2
    err = capsys.readouterr().err
    assert 'carries std_msgs/msg/Float64, not sensor_msgs/msg/JointState' in err
    assert 'it has: /joint_states (sensor_msgs/msg/JointState)' in err
    assert analyze.main([str(bag), '--preset', 'fig3_viscous']) == 2     # joint_name: hasel
    err = capsys.readouterr().err
    assert "no message on /joint_states has joint 'hasel'; its joints: finger1" in err
    assert '--joint NAME' in err and 'Traceback' not in err
    assert len(run_json(capsys, bag, '--preset', 'fig3_viscous', '--joint', 'finger1')) == 2


@pytest.mark.parametrize('option', ['--csv', '--plot'])
def test_outputs_that_cannot_be_written_are_refused_first(capsys, viscous_csv, tmp_path,
                                                          option):
    for target, message in ((tmp_path / 'missing' / 'out', 'does not exist'),
                            (tmp_path, 'is a directory')):
        assert analyze.main([str(viscous_csv), '--preset', 'fig3_viscous', option,
                             str(target)]) == 2
        captured = capsys.readouterr()
        assert f'{option} {target}: ' in captured.err and message in captured.err
        assert captured.out == '' and 'Traceback' not in captured.err
    assert list(tmp_path.iterdir()) == []


def test_reversed_times_are_named_as_such(capsys, viscous_csv, tmp_path):
    lines = viscous_csv.read_text().splitlines()
    reversed_csv = tmp_path / 'reversed.csv'
    reversed_csv.write_text('\n'.join([lines[0], *lines[:0:-1]]) + '\n')
    assert analyze.main([str(reversed_csv), '--preset', 'fig3_viscous']) == 2
    err = capsys.readouterr().err
    assert 'times are not increasing' in err and 'never turned on' not in err
