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
Benchmark of the memory that ``analyze`` needs for a large CSV recording.

    python bench/bench_analyze_memory.py

Writes a CSV of about 20 MB (the Fig. 3 viscous actuator's square-wave
response at 10 kHz, a first-order approximation, as ``simulate`` would
write it) into a temporary directory, runs ``python -m
hasel_ros.cli.analyze`` of this source tree on it in a subprocess and prints
its peak resident memory (resource.getrusage(RUSAGE_CHILDREN).ru_maxrss,
in a small parent of its own) beside the file size, their ratio and the
goal of issue 8: a peak under 3 x the file size + 100 MB.  The baseline,
measured the same way in the same run, is a bare ``python -c 'import
numpy'``.

Needs the environment of tools/env.sh (source it first).
"""

import os
from pathlib import Path
import subprocess
import sys
import tempfile

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.model.actuator import Actuator  # noqa: E402
from hasel_ros.model.prediction import predict  # noqa: E402

TARGET_BYTES = 20e6
"""Size of the CSV to write, bytes (about)."""

RATE = 10_000.0
"""Sample rate of the recording, Hz."""

MEGABYTE = 2.0 ** 20
"""Bytes in a MB as printed here (MiB)."""


def write_recording(path):
    """Write a square-wave response of the Fig. 3 viscous actuator; return the sample count."""
    parameters = load_parameters(preset_path('fig3_viscous'))
    actuator = Actuator.from_mapping(parameters)
    model = predict(actuator)
    period = 1.0 / parameters['frequency']
    count = int(TARGET_BYTES / 40.0)          # about 40 bytes per row at %.9g
    time = np.arange(count) / RATE
    cycle = np.floor(time / period)
    on = (time - cycle * period) < 0.5 * period
    voltage = np.where(on, actuator.amplitude * np.where(cycle % 2, -1.0, 1.0), 0.0)
    # First-order lag towards e_eq while on, towards 0 while off, t_R = 2.2 tau.
    rate = 2.2 / model.t_rise / RATE
    strain = np.empty(count)
    level = 0.0
    target = np.where(on, model.e_eq, 0.0)
    for k in range(count):
        level += (target[k] - level) * rate
        strain[k] = level
    stroke = strain * actuator.rest_length
    np.savetxt(path, np.column_stack((time, voltage, stroke, strain)), fmt='%.9g',
               delimiter=',', header='time,voltage,stroke,strain', comments='')
    return count


_MEASURE = ('import resource, subprocess, sys; '
            'status = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; '
            'print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, status)')
"""A small parent that runs a command and prints its peak RSS (KiB) and exit status."""


def peak_rss_mb(command):
    """
    Return (peak RSS of ``command``, MB; its exit status), run from the repository root.

    ru_maxrss of a child also counts its parent's pages at the fork, so the
    command runs under a small Python parent of its own, not under this one.
    """
    output = subprocess.run([sys.executable, '-c', _MEASURE, *command], cwd=REPO,
                            check=True, capture_output=True, text=True).stdout.split()
    return int(output[0]) * 1024.0 / MEGABYTE, int(output[1])


def main():
    """Print the file size, the peak RSS of analyze, the ratio, the budget and the baseline."""
    baseline_mb, _ = peak_rss_mb([sys.executable, '-c', 'import numpy'])
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / 'large.csv'
        count = write_recording(path)
        size_mb = os.path.getsize(path) / MEGABYTE
        peak_mb, status = peak_rss_mb([sys.executable, '-m', 'hasel_ros.cli.analyze', str(path),
                                       '--preset', 'fig3_viscous', '--json'])
    if status != 0:
        print(f'analyze failed with status {status}')
        return 1
    budget_mb = 3.0 * size_mb + 100.0
    print(f'CSV: {count} samples, {size_mb:.1f} MB')
    print(f'baseline (python -c "import numpy"): peak RSS {baseline_mb:.1f} MB')
    print(f'analyze: peak RSS {peak_mb:.1f} MB = {peak_mb / size_mb:.2f} x the file, '
          f'{peak_mb / baseline_mb:.2f} x the baseline')
    verdict = 'within' if peak_mb <= budget_mb else 'OVER'
    print(f'goal: peak <= 3 x file + 100 MB = {budget_mb:.1f} MB: {verdict} '
          f'({peak_mb / budget_mb:.2f} of it)')
    return 0 if peak_mb <= budget_mb else 1


if __name__ == '__main__':
    sys.exit(main())
