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
Benchmark of batch work on executors (issue 26): sweep and identify, serial and spread.

    python bench/bench_distributed.py [--workers 2] [--recordings 20]

In one run, each against the serial baseline measured beside it: the sweep
of a 200 x 200 grid (viscosity x load_mass about the Fig. 3 viscous
actuator) on a local process pool of --workers processes and on a
dask.distributed LocalCluster of as many single-threaded worker processes;
identify_many() of --recordings synthetic recordings (written by the
simulate tool, one cycle each, viscosity drifting by 1 % a recording, 1 %
noise, an hour apart) on the pool; and the overhead of a 10 x 10 sweep
through the cluster.  A pure-Python loop split over the pool, before and
after, says what speed-up the machine itself gives at the time (on a
shared machine, less than its cores).  The pools and the cluster are started (and their
workers warmed with a small task) before the clock runs; their start-up is
printed apart.  Every spread result is checked equal to the serial one.
Goals: sweep >= 1.7x on 2 local workers, >= 1.5x on 2 cluster workers,
identify >= 1.7x on 2 local workers, the 10 x 10 overhead < 1 s.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import logging
import multiprocessing
import os
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros.analysis import campaign  # noqa: E402
from hasel_ros.cli import simulate, sweep  # noqa: E402
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.model import integrator  # noqa: E402
from hasel_ros.model.actuator import Actuator  # noqa: E402

GRID = ('viscosity', np.geomspace(1e-3, 10.0, 200), 'load_mass', np.geomspace(0.05, 2.0, 200))


def timed(function, *args, **kwargs):
    """Return (seconds, result) of one call."""
    began = time.perf_counter()
    result = function(*args, **kwargs)
    return time.perf_counter() - began, result


def cpu_seconds(pids):
    """Return the CPU time (user + system) used so far by the processes ``pids``, s."""
    import psutil
    return sum(sum(psutil.Process(pid).cpu_times()[:2]) for pid in pids)


def timed_cpu(pids, function, *args, **kwargs):
    """Return (seconds, CPU seconds of ``pids``, result) of one call."""
    before = cpu_seconds(pids)
    seconds, result = timed(function, *args, **kwargs)
    return seconds, cpu_seconds(pids) - before, result


def write_recordings(directory, count):
    """Write ``count`` noisy one-cycle recordings with the simulate tool; return their paths."""
    paths = []
    for index in range(count):
        path = Path(directory) / f'run{index:02d}.csv'
        simulate.main(['--preset', 'fig3_viscous', '--cycles', '1', '--set',
                       f'viscosity={0.96 * 1.01 ** index:.6g}', '--output', str(path)])
        run = np.genfromtxt(path, delimiter=',', names=True)
        noise = np.random.default_rng(index).normal(0.0, 0.01 * np.ptp(run['stroke']), run.size)
        np.savetxt(path, np.column_stack((run['time'] + 3600.0 * index, run['voltage'],
                                          run['stroke'] + noise)),
                   delimiter=',', header='time,voltage,stroke', comments='', fmt='%.10g')
        paths.append(str(path))
    return paths


def spin(count):
    """Count to ``count`` in pure Python: CPU work that splits perfectly, a task."""
    total = 0
    for index in range(count):
        total += index
    return total


def machine_ratio(pool, workers, count=20_000_000):
    """Return serial over pool time of ``count`` steps of spin(): what the machine gives now."""
    serial, _ = timed(spin, count)
    spread, _ = timed(lambda: list(pool.map(spin, [count // workers] * workers)))
    return serial / spread


def same_fits(one, other):
    """Return whether two campaigns' fits agree to the bit."""
    return all(a.status == b.status and (a.identification is None or
                                         a.identification.fitted == b.identification.fitted)
               for a, b in zip(one, other))


def report(label, serial, spread, goal, cpu=None):
    """Print one line: the serial and spread times, the ratio, the goal and the CPU times."""
    verdict = 'met' if serial / spread >= goal else 'MISSED'
    print(f'  {label:<44} serial {serial:7.2f} s  spread {spread:7.2f} s  '
          f'{serial / spread:5.2f}x  goal >= {goal}x: {verdict}')
    if cpu is not None:
        print(f'  {"":<44} CPU: serial {cpu[0]:.2f} s, spread {cpu[1]:.2f} s (this process '
              'and the workers)')


def main():
    """Run the measurements; print the numbers and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--recordings', type=int, default=20)
    args = parser.parse_args()
    import distributed
    actuator = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
    integrator.warm_up(batch=True)
    small = (GRID[0], GRID[1][:10], GRID[2], GRID[3][:10])
    print(f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start')
    began = time.perf_counter()
    pool = ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context('spawn'))
    sweep.sweep(actuator, *small, executor=pool)
    pool_start = time.perf_counter() - began
    began = time.perf_counter()
    cluster = distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                       processes=True, dashboard_address=':0',
                                       silence_logs=logging.ERROR)
    client = distributed.Client(cluster)
    remote = client.get_executor(pure=False)
    sweep.sweep(actuator, *small, executor=remote)
    cluster_start = time.perf_counter() - began
    print(f'start-up, warmed: local pool {pool_start:.2f} s, LocalCluster {cluster_start:.2f} s '
          f'({args.workers} workers)')
    try:
        print(f'  a pure-Python loop split over the pool: '
              f'{machine_ratio(pool, args.workers):.2f}x serial (the most the machine gives now)')
        pids = [os.getpid(), *pool._processes]     # the pool's worker processes
        serial, serial_cpu, rows = timed_cpu(pids, sweep.sweep, actuator, *GRID)
        local, local_cpu, local_rows = timed_cpu(pids, sweep.sweep, actuator, *GRID,
                                                 executor=pool)
        spread, cluster_rows = timed(sweep.sweep, actuator, *GRID, executor=remote)
        assert local_rows == rows and cluster_rows == rows, 'a spread sweep differs'
        report(f'sweep 200 x 200, {args.workers} local workers', serial, local, 1.7,
               (serial_cpu, local_cpu))
        report(f'sweep 200 x 200, {args.workers} LocalCluster workers', serial, spread, 1.5)
        with tempfile.TemporaryDirectory() as directory:
            paths = write_recordings(directory, args.recordings)
            serial, serial_cpu, fits = timed_cpu(pids, campaign.identify_many, paths, actuator)
            local, local_cpu, local_fits = timed_cpu(pids, campaign.identify_many, paths,
                                                     actuator, executor=pool)
            assert same_fits(fits, local_fits), 'a spread fit differs'
        print(f'  ({sum(fit.status == "ok" for fit in fits)} of {len(fits)} fits good)')
        report(f'identify {args.recordings} recordings, {args.workers} local workers', serial,
               local, 1.7, (serial_cpu, local_cpu))
        serial, rows = timed(sweep.sweep, actuator, *small)
        spread, cluster_rows = timed(sweep.sweep, actuator, *small, executor=remote)
        assert cluster_rows == rows
        print(f'  {"sweep 10 x 10 through the LocalCluster":<44} serial {serial:7.3f} s  '
              f'spread {spread:7.3f} s  overhead {spread - serial:+.3f} s  goal < 1 s: '
              + ('met' if spread - serial < 1.0 else 'MISSED'))
        print(f'  a pure-Python loop split over the pool: '
              f'{machine_ratio(pool, args.workers):.2f}x serial, again')
    finally:
        pool.shutdown()
        client.close()
        cluster.close()
    print(f'load average {os.getloadavg()[0]:.2f} at the end')


if __name__ == '__main__':
    main()
