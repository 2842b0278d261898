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
Benchmark of the cycle analysis: the core's throughput and the observer node's CPU.

    python bench/bench_observer.py

Prints the samples per second that hasel_ros.analysis.cycle_analysis.CycleAnalyzer takes
(both Fig. 3 actuators, square waves at 10 kHz, with and without the noise
filter) beside a baseline measured in the same run: a bare Python loop that
only converts and stores each sample.  Then the CPU share of the installed
observer node fed at 1 kHz by the installed plant, and that share with
``self_sensing`` on against off for a plant whose current is monitored.
Goals: >= 200,000 samples/s, so that a 10 kHz sensor costs under 5 % of a
core (issue 5); self-sensing <= 2x the observer's cost without (issue 25).

Needs the environment of tools/env.sh (source it first).
"""

import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros.analysis import cycle_analysis
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.control import waveforms  # noqa: E402
from hasel_ros.model.actuator import Actuator  # noqa: E402
from hasel_ros.model.simulator import simulate  # noqa: E402

BIN = Path(__file__).resolve().parent.parent / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros'


def trace(preset, cycles, rate):
    """Return a simulated square-wave response: (actuator, times, voltages, strokes)."""
    parameters = load_parameters(preset_path(preset))
    actuator = Actuator.from_mapping(parameters)
    frequency = parameters['frequency']
    times = np.arange(int((0.5 + cycles / frequency) * rate)) / rate
    voltages = waveforms.square(times, actuator.amplitude, frequency, start_delay=0.5,
                                cycles=cycles)
    return actuator, times, voltages, simulate(actuator, times, voltages).stroke


def bare_loop(times, voltages, strokes):
    """Convert and keep every sample, nothing else (the baseline)."""
    kept = []
    for sample in zip(times.tolist(), voltages.tolist(), strokes.tolist()):
        kept.append((float(sample[0]), float(sample[1]), float(sample[2])))
    return kept


def rate_of(function, *arguments):
    """Return the samples per second of ``function`` over the arrays (best of 3)."""
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        function(*arguments)
        best = min(best, time.perf_counter() - start)
    return arguments[-3].size / best


def cpu_seconds(pid):
    """User plus system CPU time of a process, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


SELF_SENSING = ['-p', 'series_resistance:=2e7', '-p', 'current_noise:=3e-6']
"""A plant whose current is monitored (20 MOhm, 1 % noise), for the observer to self-sense."""


def node_cpu_share(seconds, plant_arguments=(), observer_arguments=()):
    """CPU share of the observer node fed at 1 kHz by the plant, real time."""
    plant = subprocess.Popen([str(BIN / 'plant'), '--ros-args', *plant_arguments],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    observer = subprocess.Popen([str(BIN / 'observer'), '--ros-args', *plant_arguments,
                                 *observer_arguments],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(3.0)
        start_cpu, start = cpu_seconds(observer.pid), time.monotonic()
        time.sleep(seconds)
        return (cpu_seconds(observer.pid) - start_cpu) / (time.monotonic() - start)
    finally:
        for process in (observer, plant):
            process.send_signal(subprocess.signal.SIGINT)
            process.wait(timeout=10)


def main():
    """Run the benchmarks and print the numbers."""
    print('samples per second (10 kHz square-wave responses; best of 3)')
    print(f'  {"":34s} {"analyzer":>12s} {"bare loop":>12s} {"ratio":>7s}')
    for preset, cycles in (('fig3_viscous', 3), ('fig3_inertial', 1)):
        actuator, times, voltages, strokes = trace(preset, cycles, 10000.0)
        baseline = rate_of(bare_loop, times, voltages, strokes)
        for label, window in (('raw', 0), ('filtered (51 samples)', 51)):
            settings = cycle_analysis.AnalysisSettings(filter_window=window)
            throughput = rate_of(
                lambda t, v, x, s=settings: cycle_analysis.analyze(actuator, t, v, x, settings=s),
                times, voltages, strokes)
            print(f'  {preset + ", " + label:34s} {throughput:12,.0f} {baseline:12,.0f} '
                  f'{throughput / baseline:7.3f}')
    print('  goal: >= 200,000 samples/s (a 10 kHz sensor under 5 % of a core)')
    share = node_cpu_share(10.0)
    print(f'observer node at 1 kHz input: {100 * share:.1f} % of a core')
    plain = node_cpu_share(10.0, SELF_SENSING)
    sensing = node_cpu_share(10.0, SELF_SENSING, ['-p', 'self_sensing:=true'])
    print(f'  with a monitored current: {100 * plain:.1f} % without self_sensing, '
          f'{100 * sensing:.1f} % with it: {sensing / plain:.2f}x (goal <= 2x)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
