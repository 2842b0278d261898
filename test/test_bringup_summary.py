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

"""bringup --cycles N --summary: the samples lost, and a wrong count of cycles is exit 1."""

import subprocess
from types import SimpleNamespace

import numpy as np

from hasel_ros.analysis.cycle_analysis import CycleAnalyzer
from hasel_ros.control import waveforms
from hasel_ros.model.simulator import simulate
from hasel_ros.nodes.bringup import miscounted, summary_of

PRESET = 'fig3_inertial'


def observer_of(actuator, lose=()):
    """Return an observer-like object whose one analyzer took a 1-cycle square wave."""
    times = np.arange(4500) / 1000.0
    voltages = waveforms.square(times, actuator.amplitude, 0.25, start_delay=0.5, cycles=1)
    trajectory = simulate(actuator, times, voltages)
    keep = np.ones(len(trajectory.time), bool)
    keep[list(lose)] = False
    analyzer = CycleAnalyzer(actuator)
    analyzer.feed_all(trajectory.time[keep], trajectory.voltage[keep], trajectory.stroke[keep])
    return SimpleNamespace(analyzers={'hasel': analyzer})


def test_the_summary_counts_the_samples_lost_and_flags_their_cycle(viscous):
    observer = observer_of(viscous, lose=(700, 1800, 1801))
    summary = summary_of(observer)
    assert '  samples: ' in summary and ' 0 dropped, 3 lost, 0 gaps' in summary
    assert 'lost_samples' in summary.splitlines()[2]           # the one cycle's row
    assert miscounted(observer, 1) == ''
    assert miscounted(observer, 2) == ('bringup: 2 cycles commanded, but measured hasel: 1 '
                                       '(see the status and flags of each cycle)')


def bringup(install_tree, *arguments):
    """Run bringup with ``arguments``; return the CompletedProcess."""
    return subprocess.run([str(install_tree / 'lib' / 'hasel_ros' / 'bringup'), *arguments],
                          capture_output=True, text=True, timeout=180)


def test_as_fast_as_it_can_it_measures_the_one_cycle_commanded(install_tree, ros_domain):
    result = bringup(install_tree, '--preset', PRESET, '--simulated-time', '--time-scale', '0',
                     '--cycles', '1', '--summary')
    assert result.returncode == 0, result.stdout + result.stderr
    rows = [line.split() for line in result.stdout.splitlines() if line.startswith('      ')]
    assert len(rows) == 1 and rows[0][0] == '1' and rows[0][-1] == 'ok', result.stdout
    assert 'watchdog holds' not in result.stderr    # the commands kept up on /clock
    assert ' 0 dropped, 0 lost, 0 gaps' in result.stdout


def test_another_count_of_cycles_than_commanded_is_exit_1(install_tree, ros_domain, repo,
                                                          tmp_path):
    path = tmp_path / 'deaf.yaml'
    # The observer counts no voltage as on: it measures no cycle of the one commanded.
    path.write_text((repo / 'config' / f'{PRESET}.yaml').read_text()
                    + 'observer:\n  ros__parameters:\n    voltage_threshold: 9000.0\n')
    result = bringup(install_tree, '--params', str(path), '--simulated-time', '--time-scale',
                     '0', '--cycles', '1', '--summary')
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'bringup: 1 cycles commanded, but measured hasel: 0' in result.stderr
    assert 't_R (ms)' in result.stdout              # the table is still printed
