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

"""Imports: the ROS-free core without rclpy, the plant without the slow scipy modules."""

import json
import subprocess
import sys

IMPORT_ALL = """
import importlib, importlib.util, json, sys
names = sys.argv[1:]
for name in names:
    importlib.import_module(name)
print(json.dumps({'loaded': [name for name in names if name in sys.modules],
                  'source': sys.modules['hasel_ros'].__file__,
                  'rclpy': sorted(name for name in sys.modules if name.split('.')[0] == 'rclpy'),
                  'rclpy_available': importlib.util.find_spec('rclpy') is not None}))
"""
"""Imports the modules named on its command line; prints what it loaded, as JSON."""


def core_modules(repo):
    """Return the dotted names of every ROS-free module: hasel_ros/ but nodes/ and testing/."""
    package = repo / 'hasel_ros'
    paths = [path for path in sorted(package.rglob('*.py'))
             if path.relative_to(package).parts[0] not in ('nodes', 'testing')]
    names = ['.'.join(path.relative_to(repo).with_suffix('').parts) for path in paths]
    return [name.removesuffix('.__init__') for name in names]


def test_the_core_imports_without_rclpy(repo):
    names = core_modules(repo)
    assert {'hasel_ros', 'hasel_ros.model', 'hasel_ros.analysis.cycle_analysis',
            'hasel_ros.hardware.serial_backend', 'hasel_ros.config.paramfile',
            'hasel_ros.control.strain_control', 'hasel_ros.plant_loop', 'hasel_ros.cli',
            'hasel_ros.cli.analyze'} <= set(names)
    result = subprocess.run([sys.executable, '-c', IMPORT_ALL, *names], cwd=repo,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found['loaded'] == names
    assert found['source'] == str(repo / 'hasel_ros' / '__init__.py')
    assert found['rclpy_available'], 'rclpy is not importable here: the check proves nothing'
    assert found['rclpy'] == [], f'the ROS-free core imported {found["rclpy"]}'


def test_no_tool_imports_dask_or_tqdm_until_asked(repo):
    # distributed comes only with --scheduler, tqdm only for a bar on a terminal
    # (hasel_ros.cli.executors): the tools start as fast without them.
    names = core_modules(repo)
    code = ('import importlib, sys\n'
            f'for name in {names!r}:\n'
            '    importlib.import_module(name)\n'
            'print(sorted({m.split(".")[0] for m in sys.modules} & {"dask", "distributed", '
            '"tqdm"}))')
    assert printed_by(repo, code) == '[]'


def printed_by(repo, code):
    """Return what Python ``code`` prints, run in a new interpreter in ``repo``."""
    result = subprocess.run([sys.executable, '-c', code], cwd=repo, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_the_plant_starts_without_the_slow_scipy_modules(repo):
    # scipy.optimize took 0.57 s to import here, scipy.linalg 0.18 s: the plant's start-up
    # (doc/benchmarks.md, bench_startup) must not wait for it.
    code = ('import sys, hasel_ros.nodes.plant; '
            'print(sorted(m for m in sys.modules if m.startswith(("scipy.optimize", '
            '"scipy.linalg"))))')
    assert printed_by(repo, code) == '[]'


def test_the_first_move_of_a_controller_imports_nothing(repo):
    # The controller's first move once waited 150-250 ms for scipy.optimize (brentq in
    # geometry.phi_for_strain): the first step of a closed-loop run overshot
    # (doc/control_results.md).
    code = ('import sys\n'
            'from hasel_ros.model.actuator import Actuator\n'
            'from hasel_ros.control.strain_control import StrainController\n'
            'from hasel_ros.config.paramfile import load_parameters, preset_path\n'
            'values = load_parameters(preset_path("fig3_inertial"))\n'
            'controller = StrainController(Actuator.from_mapping(values))\n'
            'before = set(sys.modules)\n'
            'voltages = [controller.update(k * 1e-3, 0.0, 0.03) for k in range(5)]\n'
            'assert max(abs(v) for v in voltages) > 0.0, voltages\n'
            'print(sorted(set(sys.modules) - before))')
    assert printed_by(repo, code) == '[]'
