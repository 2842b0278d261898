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

"""Start-up: --help without the model, the install tree's compiled kernels, a fast CSV."""

import io
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from hasel_ros.analysis import cycle_analysis, identification, recording
from hasel_ros.cli import analyze, identify, simulate
from hasel_ros.nodes import executables

TOOLS = ('predict', 'simulate', 'analyze', 'sweep', 'identify', 'emulator', 'record', 'bringup',
         'plant', 'command', 'observer')
"""Every executable whose --help must answer at once."""

SLOW = ('numpy', 'scipy', 'numba', 'rclpy')
"""Packages that --help must not import: 0.1-0.7 s each (doc/benchmarks.md)."""

MODEL = ('hasel_ros.model.integrator', 'hasel_ros.model.prediction', 'hasel_ros.model.simulator')
"""The model's modules, which --help must not import either."""

ALLOWED = {'record': ('numpy', 'rclpy')}
"""What a tool whose module defines its node class (with rclpy and the spin glue) may load."""

HELP = """
import importlib, json, sys
module, _, function = sys.argv[1].partition(':')
sys.argv = [sys.argv[2], '--help']
try:
    status = getattr(importlib.import_module(module), function)()
except SystemExit as exit:
    status = exit.code
print(json.dumps({'status': status, 'modules': sorted(sys.modules)}))
"""
"""Calls an entry point (argv: module:function, name) with --help; prints status and modules."""


def entry_points(repo):
    """Return {executable: 'module:function'} of setup.py's console scripts."""
    return dict(re.findall(r"'(\w+) = ([\w.]+:\w+)'", (repo / 'setup.py').read_text()))


@pytest.mark.parametrize('name', TOOLS)
def test_help_answers_without_the_model(repo, name):
    result = subprocess.run([sys.executable, '-c', HELP, entry_points(repo)[name], name],
                            cwd=repo, capture_output=True, text=True, timeout=30)
    *usage, last = result.stdout.splitlines()
    found = json.loads(last)
    assert found['status'] == 0 and 'usage: ' in '\n'.join(usage), result.stderr
    slow = set(SLOW) - set(ALLOWED.get(name, ()))
    loaded = [m for m in found['modules'] if m in MODEL or m.split('.')[0] in slow]
    assert loaded == [], f'{name} --help imported {loaded}'


def test_the_nodes_run_blas_in_their_own_thread(monkeypatch):
    # A BLAS thread pool made a 3 x 3 expm take 8 ms on a busy machine (executables.py).
    monkeypatch.delenv('OPENBLAS_NUM_THREADS', raising=False)
    monkeypatch.setenv('OMP_NUM_THREADS', '3')
    executables.single_threaded_blas()
    assert os.environ['OPENBLAS_NUM_THREADS'] == '1'
    assert os.environ['OMP_NUM_THREADS'] == '3'        # the caller's choice is kept


def test_a_node_says_it_takes_ros_arguments(capsys):
    assert executables.plant(['plant', '--ros-args', '-p', 'load_mass:=0.6', '--', '-h']) == 0
    usage = capsys.readouterr().out
    for part in ('--ros-args', '-p NAME:=VALUE', '--params-file FILE', 'doc/interface.md',
                 'doc/nodes.md', 'Peano-HASEL'):
        assert part in usage


def test_a_help_flag_among_the_ros_arguments_is_rcls():
    assert executables.user_arguments(['plant', 'a', '--ros-args', '-h', '-p', 'x:=1', '--',
                                       'b', '--ros-args', '-r', '__ns:=/n']) == ['plant', 'a', 'b']
    assert not executables.wants_help(['plant', '--ros-args', '--help'])
    assert executables.wants_help(['observer', '--help', '--ros-args', '-p', 'x:=1'])


def help_text(capsys, main):
    with pytest.raises(SystemExit) as exit:
        main(['--help'])
    assert exit.value.code == 0
    return ' '.join(capsys.readouterr().out.split())


def test_the_numbers_in_the_help_are_the_codes(capsys):
    # The help states them without importing the modules that define them.
    text = help_text(capsys, analyze.main)
    assert f'at most {cycle_analysis.MAX_FILTER_SAMPLES} samples' in text
    assert f'(default: {recording.DEFAULT_TOPIC})' in text
    text = help_text(capsys, identify.main)
    assert tuple(identify.UNITS) == identification.FITTABLE
    assert f'(default: {" ".join(identification.DEFAULT_FIT)})' in text
    assert f'(default: {recording.DEFAULT_TOPIC})' in text


KERNELS = """
import json, sys
import numpy as np
from hasel_ros.model import ensemble, integrator, simulator
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model.actuator import Actuator
actuators = [Actuator.from_mapping(load_parameters(preset_path(name)))
             for name in ('fig3_viscous', 'fig3_inertial')]
times = np.arange(2001) * 1e-3
voltages = np.where(times >= 0.5, 6000.0, 0.0)
strains = [simulator.simulate(a, times, voltages).strain.tolist() for a in actuators]
rise, fall = ensemble.transition_times(actuators)
print(json.dumps({
    'source': sys.modules['hasel_ros'].__file__, 'ahead': integrator.AHEAD_OF_TIME,
    'misses': 0 if integrator.AHEAD_OF_TIME else len(integrator.run_history.stats.cache_misses),
    'slow': sorted(m for m in ('numba', 'scipy') if m in sys.modules),
    'strains': strains, 'rise': rise.tolist(), 'fall': fall.tolist()}))
"""
"""Runs both Fig. 3 actuators for 2 s and the batch's transition times; prints them, as JSON."""


def test_the_install_tree_has_its_kernels_compiled(install_tree, tmp_path):
    # tools/setup.sh compiles them ahead of time (or, without a C compiler, fills numba's
    # cache there): a fresh clone's first run compiles nothing.
    site = install_tree / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}'
    result = subprocess.run([sys.executable, '-c', KERNELS], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120,
                            env={'PYTHONPATH': str(site / 'site-packages'), 'PATH': '/usr/bin'})
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found['source'].startswith(str(install_tree))
    if found['ahead']:
        assert found['slow'] == [], 'the compiled kernels still loaded numba or scipy'
    else:
        assert found['misses'] == 0, 'numba compiled: the cache in the install tree is cold'
    # the compiled build is the model of this source tree (numba's, compiled here)
    from hasel_ros.config.paramfile import load_parameters, preset_path
    from hasel_ros.model import ensemble, simulator
    from hasel_ros.model.actuator import Actuator
    times = np.arange(2001) * 1e-3
    voltages = np.where(times >= 0.5, 6000.0, 0.0)
    actuators = [Actuator.from_mapping(load_parameters(preset_path(name)))
                 for name in ('fig3_viscous', 'fig3_inertial')]
    for strain, actuator in zip(found['strains'], actuators):
        assert strain == pytest.approx(simulator.simulate(actuator, times, voltages).strain,
                                       rel=1e-12, abs=0.0)
    rise, fall = ensemble.transition_times(actuators)
    assert found['rise'] == pytest.approx(rise, rel=1e-12)
    assert found['fall'] == pytest.approx(fall, rel=1e-12)


def test_python_calls_only_the_kernels_compiled_ahead_of_time(repo):
    # Any other kernel is plain Python in a process that loaded the ahead-of-time build.
    from hasel_ros.model import integrator
    sources = ''.join(path.read_text() for path in (repo / 'hasel_ros').rglob('*.py')
                      if path.name != 'integrator.py')
    used = set(re.findall(r'integrator\.(\w+)', sources))
    kernels = {name for name in used if hasattr(getattr(integrator, name, None), 'py_func')}
    assert 'run_history' in kernels and kernels <= set(integrator.ENTRY_POINTS)


def test_simulate_writes_what_numpy_savetxt_would():
    table = np.random.default_rng(7).random((simulate.CSV_BLOCK + 3, 4)) * [20, 6e3, 1e-3, 0.04]
    table[1] = [0.0, -6000.0, 1e-300, 1.5e12]
    written, expected = io.StringIO(), io.StringIO()
    simulate.write_csv(written, 'time,voltage,stroke,strain', table)
    np.savetxt(expected, table, fmt='%.9g', delimiter=',', header='time,voltage,stroke,strain',
               comments='')
    assert written.getvalue() == expected.getvalue()
