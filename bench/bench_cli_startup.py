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
Start-up of the installed tools as whole processes: --help, a short and a long simulate.

    python bench/bench_cli_startup.py [--runs 5] [--no-fresh]

Each case is a new process, timed from its start to its exit, ``--runs``
times (median and fastest), beside ``python -c pass`` measured in the same
run: every executable's ``--help``; ``simulate`` of 0.01 s; ``simulate`` of
a 20 s sine at 10 kHz (200,001 samples written as CSV), beside the same
simulation in this process (the model alone, its kernels loaded) and the
39.75 s that the open PH-HASEL-Python model takes for that task (a number
quoted from issue 21: it is not run here).  Then, unless ``--no-fresh``,
what a fresh clone sees: the install tree copied without its compiled
kernels and numba cache, tools/build_kernels.py run on the copy as
tools/setup.sh does after colcon build (timed), and the first and second
0.01 s simulate from it.  Goals (issue 21): ``simulate --help`` <= 0.15 s
above ``python -c pass``, the 0.01 s run <= 0.3 s above it, the 20 s sine
<= 39.75 s / 50 = 0.795 s, the fresh clone's first run within 1.5 x its
second.

Needs the environment of tools/env.sh (source it first) and a built install.
"""

import argparse
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parent.parent
PREFIX = REPO / 'install' / 'hasel_ros'
BIN = PREFIX / 'lib' / 'hasel_ros'

TOOLS = ('predict', 'simulate', 'analyze', 'sweep', 'identify', 'emulator', 'record', 'bringup',
         'plant', 'command', 'observer')
"""The executables whose --help is timed."""

SHORT = ('--preset', 'fig3_viscous', '--duration', '0.01')
"""simulate's arguments for 0.01 s of the Fig. 3 viscous actuator (11 samples at 1 kHz)."""

SINE = ('--preset', 'fig3_viscous', '--set', 'waveform=sine', '--set', 'offset=3000',
        '--duration', '20', '--rate', '10000')
"""simulate's arguments for a 20 s sine (0.25 Hz, 3 +- 6 kV) at 10 kHz."""

REFERENCE = 39.75
"""s, the open PH-HASEL-Python model on the 20 s sine at 10 kHz (quoted, not run here)."""

GOALS = {'help': 0.15, 'short': 0.3, 'sine': REFERENCE / 50, 'fresh': 1.5}
"""s above python -c pass (help, short), s (sine), first / second run (fresh)."""


def seconds(command, environment=None, cwd=None):
    """Return the wall-clock seconds of one run of ``command``; it must exit with 0."""
    start = time.perf_counter()
    result = subprocess.run(command, env=environment, cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - start
    if result.returncode:
        raise RuntimeError(f'{command[0]} exited with {result.returncode}: {result.stderr}')
    return elapsed


def timed(command, runs, environment=None):
    """Return (median, fastest) seconds of ``runs`` runs of ``command``."""
    times = [seconds(command, environment) for _ in range(runs)]
    return statistics.median(times), min(times)


def model_alone():
    """Return the seconds of the 20 s sine in this process (kernels loaded) and AHEAD_OF_TIME."""
    import numpy as np

    from hasel_ros.config.paramfile import load_parameters, preset_path
    from hasel_ros.control import waveforms
    from hasel_ros.model import integrator, simulator
    from hasel_ros.model.actuator import PouchStack
    parameters = dict(load_parameters(preset_path('fig3_viscous')), waveform='sine',
                      offset=3000.0)
    pouch = PouchStack.from_mapping(parameters).pouch
    signal = waveforms.Signal(**{name: parameters[name] for name in waveforms.SIGNAL_SETTINGS
                                 if name in parameters})
    times = np.arange(200_001) / 1e4
    simulator.simulate(pouch, times[:2], signal.value(times[:2]))
    start = time.perf_counter()
    simulator.simulate(pouch, times, signal.value(times))
    return time.perf_counter() - start, integrator.AHEAD_OF_TIME


def fresh_clone():
    """Return (build, first run, second run), s, of the install tree copied without kernels."""
    site = f'lib/python{sys.version_info[0]}.{sys.version_info[1]}/site-packages'
    with tempfile.TemporaryDirectory() as scratch:
        prefix = Path(scratch) / 'hasel_ros'
        shutil.copytree(PREFIX, prefix, symlinks=True,
                        ignore=shutil.ignore_patterns('_kernels_*', '*.nbi', '*.nbc'))
        environment = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(prefix / site), os.environ.get('PYTHONPATH', '')]))
        build = seconds([sys.executable, str(REPO / 'tools' / 'build_kernels.py')], environment,
                        cwd=scratch)
        command = [str(BIN / 'simulate'), *SHORT]
        return build, seconds(command, environment), seconds(command, environment)


def main():
    """Measure every case and print it beside the baseline and the goals."""
    parser = argparse.ArgumentParser(description='Benchmark the start-up of the tools.')
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--no-fresh', action='store_true',
                        help='skip the fresh clone (it compiles the kernels, 10-20 s)')
    args = parser.parse_args()
    baseline, fastest = timed([sys.executable, '-c', 'pass'], args.runs)
    print(f'whole processes, {args.runs} runs each: median, fastest and median above '
          'python -c pass (s)')
    print(f'  {"python -c pass (baseline)":44s} {baseline:8.3f} {fastest:8.3f}')
    verdicts = []
    for tool in TOOLS:
        median, fastest = timed([str(BIN / tool), '--help'], args.runs)
        goal = GOALS['help'] if tool == 'simulate' else None
        print(f'  {tool + " --help":44s} {median:8.3f} {fastest:8.3f} {median - baseline:+10.3f}'
              + (f'   goal <= +{goal:g}' if goal else ''))
        if goal:
            verdicts.append(('simulate --help', median - baseline <= goal))
    median, fastest = timed([str(BIN / 'simulate'), *SHORT], args.runs)
    print(f'  {"simulate, 0.01 s":44s} {median:8.3f} {fastest:8.3f} {median - baseline:+10.3f}'
          f'   goal <= +{GOALS["short"]:g}')
    verdicts.append(('simulate 0.01 s', median - baseline <= GOALS['short']))
    with tempfile.TemporaryDirectory() as scratch:
        output = Path(scratch) / 'sine.csv'
        median, fastest = timed([str(BIN / 'simulate'), *SINE, '--output', str(output)],
                                max(1, min(args.runs, 3)))
        rows = len(output.read_text().splitlines()) - 1
    print(f'  {f"simulate, 20 s sine at 10 kHz ({rows} rows)":44s} {median:8.3f} {fastest:8.3f}'
          f' {median - baseline:+10.3f}   goal <= {GOALS["sine"]:.3g} s')
    verdicts.append(('20 s sine, whole process', median <= GOALS['sine']))
    alone, ahead = model_alone()
    print(f'  {"  the model alone, in this process":44s} {alone:8.3f} '
          f'{"":8s} {"":10s}   kernels: {"ahead of time" if ahead else "numba JIT"}')
    print(f'  {"  PH-HASEL-Python (quoted, not run here)":44s} {REFERENCE:8.2f}   '
          f'{REFERENCE / median:.0f} x the whole process, goal >= 50 x')
    if not args.no_fresh:
        build, first, second = fresh_clone()
        print('a fresh clone: the install tree copied without its kernels, then '
              'tools/build_kernels.py (s)')
        print(f'  {"build_kernels.py (setup.sh, once)":44s} {build:8.3f}')
        print(f'  {"simulate, 0.01 s: first run":44s} {first:8.3f} {"":8s} '
              f'{first - baseline:+10.3f}')
        print(f'  {"simulate, 0.01 s: second run":44s} {second:8.3f} {"":8s} '
              f'{second - baseline:+10.3f}   first / second {first / second:.2f}, goal <= '
              f'{GOALS["fresh"]:g}')
        verdicts.append(('fresh clone, first / second', first / second <= GOALS['fresh']))
    print('goals: ' + ', '.join(f'{name} {"met" if met else "MISSED"}' for name, met in verdicts))
    return 0


if __name__ == '__main__':
    sys.exit(main())
