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
Batch work on executors: a local process pool and a dask.distributed LocalCluster.

Every result is compared with the serial one to the bit.  The cluster's two
worker processes are shared by the module's tests; the test that kills one
of them runs last.  No test judges a duration: the machine may be loaded.
"""

import csv
import io
import logging
import os
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest

from hasel_ros.analysis import campaign
from hasel_ros.cli import executors, identify, sweep
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model import ensemble
from hasel_ros.model.actuator import Actuator
from hasel_ros.model.simulator import simulate

distributed = pytest.importorskip('distributed')

GRID = ('viscosity', np.geomspace(1e-3, 10.0, 30), 'load_mass', np.geomspace(0.05, 2.0, 20))
"""A 30 x 20 grid around the Fig. 3 viscous actuator."""


@pytest.fixture(scope='module')
def client():
    """Yield a client of a LocalCluster of two single-threaded worker processes."""
    import dask
    # generous timeouts: the workers may start slowly on a loaded machine
    with dask.config.set({'distributed.comm.timeouts.connect': '120s',
                          'distributed.comm.timeouts.tcp': '120s'}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=':0',
                                     silence_logs=logging.ERROR) as cluster, \
            distributed.Client(cluster, set_as_default=False) as connected:
        connected.wait_for_workers(2, timeout=120)
        yield connected


def fig3(viscosity):
    """Return the Fig. 3 actuator of config/fig3_viscous.yaml with another oil, Pa s."""
    return Actuator.from_mapping(load_parameters(preset_path('fig3_viscous'))).with_values(
        viscosity=viscosity)


@pytest.fixture(scope='module')
def viscous_module():
    return fig3(0.96)


@pytest.fixture(scope='module')
def serial_grid(viscous_module):
    return sweep.sweep(viscous_module, *GRID)


def recording(path, viscosity, start, seed):
    """Write a CSV recording of the Fig. 3 actuator at ``viscosity`` from ``start`` s; its path."""
    times = np.arange(3000) / 1000.0
    voltages = np.where((times >= 0.05) & (times < 1.5), 6000.0, 0.0)
    stroke = simulate(fig3(viscosity), times, voltages).stroke
    stroke += np.random.default_rng(seed).normal(0.0, 0.005 * np.ptp(stroke), stroke.size)
    np.savetxt(path, np.column_stack((times + start, voltages, stroke)), delimiter=',',
               header='time,voltage,stroke', comments='', fmt='%.10g')
    return str(path)


@pytest.fixture(scope='module')
def recordings(tmp_path_factory):
    """Two good recordings an hour apart and one that cannot be read, in a directory."""
    directory = tmp_path_factory.mktemp('campaign')
    paths = [recording(directory / 'a.csv', 1.3, 0.0, 1),
             recording(directory / 'b.csv', 1.4, 3600.0, 2)]
    (directory / 'c.csv').write_text('time,voltage\n0,0\n')
    return directory, paths + [str(directory / 'c.csv')]


def test_sweep_on_the_cluster_is_the_serial_sweep_to_the_bit(client, viscous_module,
                                                              serial_grid):
    rows = sweep.sweep(viscous_module, *GRID, executor=client.get_executor(pure=False),
                       piece_points=70)
    assert len(rows) == 600 and rows == serial_grid
    assert {row['regime'] for row in rows} == {'inertial', 'viscous'}


def test_sweep_on_local_workers_prints_what_serial_prints(capsys):
    axes = ['--preset', 'fig3_viscous', '--x', 'viscosity:1e-3:10:12:log',
            '--y', 'load_mass:0.05:2:10:log']
    assert sweep.main(axes) == 0
    serial = capsys.readouterr().out
    assert sweep.main([*axes, '--workers', '2']) == 0
    captured = capsys.readouterr()
    assert captured.out == serial and len(serial.splitlines()) == 121
    assert captured.err == ''       # no progress bar: stderr is not a terminal


def test_simulate_batch_on_the_cluster_is_serial_to_the_bit(client, monkeypatch):
    monkeypatch.setattr(ensemble, 'PIECE_ACTUATORS', 2)
    actuators = [fig3(viscosity) for viscosity in (0.01, 0.1, 0.96, 3.0, 9.0)]
    times = np.arange(500) / 1000.0
    voltages = np.outer(np.linspace(3000.0, 7000.0, 5), (times > 0.01).astype(float))
    serial = ensemble.simulate_batch(actuators, times, voltages)
    spread = ensemble.simulate_batch(actuators, times, voltages,
                                     executor=client.get_executor(pure=False))
    for field in ('stroke', 'velocity', 'strain'):
        assert np.array_equal(getattr(spread, field), getattr(serial, field)), field
    assert np.ptp(serial.stroke[:, -1]) > 0.0      # five different runs


def test_identify_many_on_the_cluster_is_serial_to_the_bit(client, recordings, viscous_module):
    _, paths = recordings
    serial = campaign.identify_many(paths, viscous_module)
    spread = campaign.identify_many(paths, viscous_module,
                                    executor=client.get_executor(pure=False))
    assert [fit.status for fit in serial] == ['ok', 'ok', 'failed']
    assert 'no column(s) stroke' in serial[2].reason
    for one, other in zip(serial, spread):
        assert (one.recording, one.status, one.reason, one.start_time) == (
            other.recording, other.status, other.reason, other.start_time)
    for one, other in zip(serial[:2], spread[:2]):
        assert one.identification.fitted == other.identification.fitted
        assert np.array_equal(one.identification.fitted_stroke,
                              other.identification.fitted_stroke)
    assert serial[1].identification.fitted['viscosity'] == pytest.approx(1.4, rel=0.01)


def test_identify_campaign_on_local_workers(recordings, tmp_path, capsys):
    directory, _ = recordings
    fits = tmp_path / 'fits'
    status = identify.main([str(directory), '--preset', 'fig3_viscous', '--csv',
                            '--output-dir', str(fits), '--workers', '2'])
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert status == 1          # one recording failed; the others are still fitted
    assert [row['status'] for row in rows] == ['ok', 'ok', 'failed', 'campaign', 'campaign',
                                               'campaign']
    assert sorted(path.name for path in fits.iterdir()) == ['a.yaml', 'b.yaml']
    mean, trend = float(rows[3]['viscosity']), float(rows[5]['viscosity'])
    assert mean == pytest.approx(1.35, rel=0.01)
    assert trend * 3600.0 == pytest.approx(0.1, rel=0.05)      # 1.3 -> 1.4 Pa s in an hour


def refused_address():
    """Return a tcp:// address on this machine where nothing listens."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    return f'tcp://127.0.0.1:{port}'


def test_an_unreachable_scheduler_is_one_line_and_status_2_before_any_work(
        monkeypatch, capsys, recordings):
    monkeypatch.setattr(executors, 'CONNECT_TIMEOUT', 1.0)

    def no_work(*args, **kwargs):
        raise AssertionError('work started without a scheduler')
    monkeypatch.setattr(sweep, 'sweep', no_work)
    monkeypatch.setattr(campaign, 'identify_many', no_work)
    address = refused_address()
    for main, argv in ((sweep.main, ['--x', 'viscosity:1:2:2', '--y', 'load_mass:0.1:1:2']),
                       (identify.main, [str(recordings[0])])):
        assert main(['--preset', 'fig3_viscous', *argv, '--scheduler', address]) == 2
        captured = capsys.readouterr()
        assert captured.out == ''
        assert captured.err == (f'error: --scheduler {address}: no dask scheduler answered '
                                'within 1 s\n')


def test_an_unreachable_scheduler_leaves_the_process_at_once(repo, recordings):
    # A distributed.Client that failed to connect once made the interpreter print a
    # traceback and wait 10 s at exit: the process must end with the one line.
    result = subprocess.run(
        [sys.executable, '-m', 'hasel_ros.cli.identify', str(recordings[0]), '--preset',
         'fig3_viscous', '--scheduler', refused_address()], cwd=repo, capture_output=True,
        text=True, timeout=120)
    assert result.returncode == 2 and result.stdout == ''
    assert len(result.stderr.splitlines()) == 1 and 'no dask scheduler' in result.stderr


@pytest.mark.parametrize('workers', ['0', '-1', 'two'])
def test_bad_workers_exit_2(workers, capsys):
    with pytest.raises(SystemExit) as stopped:
        sweep.main(['--preset', 'fig3_viscous', '--x', 'viscosity:1:2:2', '--y',
                    'load_mass:0.1:1:2', '--workers', workers])
    assert stopped.value.code == 2 and '--workers: must be a whole number >= 1' in (
        capsys.readouterr().err)


def test_the_progress_bar_shows_on_a_terminal_only(monkeypatch, viscous_module):
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(executors, 'PROGRESS_DELAY', 0.0)
    for stream, shown in ((io.StringIO(), False), (Terminal(), True)):
        monkeypatch.setattr(sys, 'stderr', stream)
        with executors.progress_bar('sweep', 600) as progress:
            sweep.sweep(viscous_module, *GRID, progress=progress, piece_points=100)
        assert ('sweep:' in stream.getvalue() and '/600' in stream.getvalue()) == shown


def test_a_worker_killed_mid_sweep_loses_nothing(client, viscous_module):
    # 300 distinct (phi, eta): 15 tasks of 20 regime boundaries, about 0.1 s each
    grid = ('phi', np.geomspace(0.3, 5.0, 30), 'eta', np.linspace(0.5, 2.0, 10))
    serial = sweep.sweep(viscous_module, *grid)
    pids = client.run(os.getpid)
    killed = []

    def kill_one_busy_worker(done, total):
        if killed or done <= len(serial):   # the first task of boundaries is done
            return
        busy = [worker for worker, keys in client.processing().items() if keys]
        assert busy, 'no worker had a task running: nothing to kill mid-sweep'
        os.kill(pids[busy[0]], signal.SIGKILL)
        killed.append(pids[busy[0]])

    rows = sweep.sweep(viscous_module, *grid, executor=client.get_executor(pure=False),
                       progress=kill_one_busy_worker)
    assert killed and rows == serial       # the killed worker's task ran again elsewhere
