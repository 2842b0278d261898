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
Benchmark of identify: a synthetic fit against a baseline, and a real rig's recordings.

    python bench/bench_identify.py [--lab DIR]       (or HASEL_ROS_LAB_DATA=DIR)

Part 1 (issue 13): fitting 10 s of a 1 kHz recording.
The recording: the Fig. 3 actuator with 1.3 Pa s and eps_r 3.2, two 0.25 Hz
square cycles after 0.5 s, 1 % sensor noise; the fit starts from the preset
(0.96 Pa s, 3.5).  Prints the time of hasel_ros.analysis.identification.identify()
and, measured in the same run, of the baseline: scipy.optimize.minimize
(Nelder-Mead, log parameters) over solve_ivp (LSODA, rtol 1e-6) of the
equation of motion (hasel_ros.model.dynamics), voltage segment by voltage segment
with the unzipped stop as an event.  Goal: identify under 10 s.

Part 2 (issue 33), where DIR holds the Data/ files of the lab behind
github.com/amrkzp/PH-HASEL-Python (Step_Ref_Short.txt, Step_Ref_Voltage_Short.txt,
Step_DS.txt, Step_Voltage_DS.txt; never part of this repository, see
doc/identify.md): the 10 kHz step averaged to 1 kHz and the 100 Hz pulse
train, in m, fitted at once (identify --shared) with the measurement chain, the
liquid layer and the spring, the film's permittivity fixed; each recording's
RMS residual, the step's t_R and t_F against measured, the fit's wall time;
then fitted on one, the other predicted unfitted (simulate --voltage-file),
and the step with half the pulse train fitted, the other half predicted.
Baseline in the same run: the paper's model (the default fit, viscosity and
relative_permittivity) fitted to both at once.  Goals: exit 0, each
recording <= 2.0 % RMS, t_R and t_F within 10 %, held out <= 3.5 %, the fit
<= 20 s.  Skipped with a message when the data are not there.
"""

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros.analysis import identification
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.control import waveforms
from hasel_ros.model import dynamics, geometry, integrator  # noqa: E402
from hasel_ros.model.actuator import Actuator  # noqa: E402
from hasel_ros.model.simulator import simulate  # noqa: E402

TRUTH = {'viscosity': 1.3, 'relative_permittivity': 3.2}


def recording(start):
    """Return (times, voltages, strokes) of the truth: 10 s at 1 kHz, 1 % noise."""
    truth = start.with_values(**TRUTH)
    times = np.arange(10_000) / 1000.0
    voltages = waveforms.square(times, truth.amplitude, 0.25, start_delay=0.5, cycles=2)
    stroke = simulate(truth, times, voltages).stroke
    rng = np.random.default_rng(13)
    return times, voltages, stroke + rng.normal(0.0, 0.01 * np.ptp(stroke), stroke.size)


def _pulls_away(alpha, coefficients):
    """Return the static force (k_e Z' - k_g X') at rest at ``alpha``: > 0 leaves the stop."""
    x1, _, z1 = geometry.derivatives(alpha)
    return coefficients.electrostatic * z1 - coefficients.gravity * x1


def solve_ivp_strokes(actuator, times, voltages):
    """Stroke, m, under the zero-order-held voltages: solve_ivp per constant-voltage segment."""
    edges = np.concatenate(([0], np.flatnonzero(np.diff(voltages)) + 1, [times.size]))
    low = geometry.ALPHA_UNZIPPED
    alpha, rate, out = low, 0.0, np.empty(times.size)
    for a, b in zip(edges[:-1], edges[1:]):
        coefficients = actuator.coefficients(voltages[a])
        end = times[b] if b < times.size else times[-1]
        segment = times[a:b]
        if alpha <= low and _pulls_away(low, coefficients) <= 0.0:
            out[a:b] = 0.0
            continue

        def rhs(_t, y, c=coefficients):
            return [y[1], dynamics.acceleration(y[0], y[1], c)]

        def hits_low(_t, y):
            return y[0] - low
        hits_low.terminal, hits_low.direction = True, -1.0
        solution = solve_ivp(rhs, (segment[0], max(end, segment[-1])), [alpha, rate],
                             method='LSODA', rtol=1e-6, atol=[1e-9, 1e-6],
                             t_eval=segment, events=hits_low)
        values = np.full(segment.size, low)
        values[:solution.y.shape[1]] = solution.y[0]
        out[a:b] = geometry.stroke(values) * actuator.length
        if solution.status == 1:
            alpha, rate = low, 0.0
        else:
            alpha, rate = solution.y[0, -1], solution.y[1, -1]
            if b < times.size:      # on to the next segment's first sample
                step = solve_ivp(rhs, (segment[-1], times[b]), [alpha, rate], method='LSODA',
                                 rtol=1e-6, atol=[1e-9, 1e-6])
                alpha, rate = max(step.y[0, -1], low), step.y[1, -1]
    return out


def baseline(start, times, voltages, strokes):
    """Fit with minimize(Nelder-Mead) over solve_ivp: (fitted dict, evaluations)."""
    names = tuple(TRUTH)
    scale = float(np.ptp(strokes))

    def cost(x):
        actuator = start.with_values(**{n: math.exp(v) for n, v in zip(names, x)})
        return float(np.sum(((solve_ivp_strokes(actuator, times, voltages) - strokes)
                             / scale) ** 2))

    result = minimize(cost, np.log([getattr(start, n) for n in names]), method='Nelder-Mead',
                      options={'xatol': 1e-4, 'fatol': 1e-6})
    return {n: math.exp(v) for n, v in zip(names, result.x)}, result.nfev


LAB_FILES = ('Step_Ref_Short.txt', 'Step_Ref_Voltage_Short.txt', 'Step_DS.txt',
             'Step_Voltage_DS.txt')
"""The lab's recordings: the step's stroke (mm) and voltage (V) at 10 kHz, the pulse train's."""

LAB_RIG = {'width': 0.09025, 'length': 0.00986, 'film_thickness': 15e-6,
           'relative_permittivity': 3.15, 'viscosity': 0.05, 'load_mass': 0.17,
           'amplitude': 5500.0, 'units_in_series': 14}
"""What the lab states of its rig; the viscosity (its oil's) is a guess, not fitted."""

LAB_FIT = ('liquid_layer', 'stiffness', 'sensor_window', 'stroke_offset')
"""The fitted terms: the statics (liquid layer, spring) and the measurement chain."""

STEP_FIT = ('liquid_layer', 'sensor_window', 'stroke_offset')
"""
Fitted to the step alone: one point of the static curve holds one static term,
the liquid layer (the spring and the layer are one correlation there).
"""

SPLIT_PULSE = 16
"""The pulse train split before this pulse (4.5 kV): its lower and upper halves."""

STEP_AVERAGE = 10
"""The 10 kHz step is averaged over this many samples (centred) and kept at every 10th: 1 kHz."""


def lab_recordings(directory, folder):
    """Write the lab's step (1 kHz) and pulse train (100 Hz) as CSV in ``folder``, in m."""
    step, step_volts, train, train_volts = (np.loadtxt(Path(directory) / name)
                                            for name in LAB_FILES)
    times = np.arange(step.size) / 10_000.0
    smooth = np.convolve(step, np.ones(STEP_AVERAGE) / STEP_AVERAGE, mode='same')
    keep = slice(STEP_AVERAGE, -STEP_AVERAGE, STEP_AVERAGE)
    paths = {}
    for name, columns in (('step', (times[keep], step_volts[keep], 1e-3 * smooth[keep])),
                          ('train', (np.arange(train.size) / 100.0, train_volts,
                                     1e-3 * train))):
        paths[name] = str(Path(folder) / f'{name}.csv')
        np.savetxt(paths[name], np.column_stack(columns), delimiter=',',
                   header='time,voltage,stroke', comments='', fmt='%.9g')
    on = np.flatnonzero(np.diff((np.abs(train_volts) >= 200.0).astype(int)) == 1) + 1
    cut = on[SPLIT_PULSE] - 100         # 1 s before that pulse: at rest
    for name, part in (('train_low', slice(None, cut)), ('train_high', slice(cut, None))):
        paths[name] = str(Path(folder) / f'{name}.csv')
        np.savetxt(paths[name], np.column_stack((np.arange(train[part].size) / 100.0,
                                                  train_volts[part], 1e-3 * train[part])),
                   delimiter=',', header='time,voltage,stroke', comments='', fmt='%.9g')
    rig = Path(folder) / 'rig.yaml'
    rig.write_text('/**:\n  ros__parameters:\n' + ''.join(
        f'    {key}: {value!r}\n' for key, value in LAB_RIG.items()))
    return paths, str(rig)


def tool(name):
    """Return the command of tool ``name``: installed (HASEL_ROS_BIN), else the module."""
    folder = os.environ.get('HASEL_ROS_BIN')
    if folder and Path(folder, name).exists():
        return [str(Path(folder, name))]
    return [sys.executable, '-m', f'hasel_ros.cli.{name}']


def run_identify(recordings, rig, names, output):
    """Run identify on ``recordings`` (shared if several): (exit status, JSON, wall time s)."""
    command = tool('identify') + list(recordings) + (['--shared'] if len(recordings) > 1
                                                     else [])
    command += ['--params', rig, '--fit', *names, '--json', '--output', output]
    began = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - began
    document = json.loads(done.stdout) if done.stdout.strip() else None
    if document is None:
        print(done.stderr.strip())
    return done.returncode, document, seconds


def held_out(fitted, recording, folder):
    """RMS residual (share of the range) of ``fitted`` run unfitted on ``recording``."""
    table = np.loadtxt(recording, delimiter=',', skiprows=1)
    rate = 1.0 / np.median(np.diff(table[:, 0]))
    voltage_file = Path(folder) / 'held_out_voltage.csv'
    np.savetxt(voltage_file, np.column_stack((table[:, 0] - table[0, 0], table[:, 1])),
               delimiter=',', header='time,voltage', comments='', fmt='%.9g')
    output = Path(folder) / 'held_out.csv'
    subprocess.run(tool('simulate') + ['--params', fitted, '--voltage-file', str(voltage_file),
                                       '--rate', f'{rate:.6g}', '--output', str(output)],
                   check=True, capture_output=True)
    model = np.genfromtxt(output, delimiter=',', names=True)
    stroke = np.interp(table[:, 0] - table[0, 0], model['time'], model['stroke'])
    return float(np.sqrt(np.mean((stroke - table[:, 2]) ** 2)) / np.ptp(table[:, 2]))


def lab(directory):
    """Part 2: the lab's recordings, fitted at once and held out; print the goals."""
    missing = [name for name in LAB_FILES if not (Path(directory) / name).is_file()]
    if missing:
        print(f'lab data: skipped, {directory} lacks {", ".join(missing)} (doc/identify.md '
              'says how to fetch them)')
        return
    with tempfile.TemporaryDirectory() as folder:
        paths, rig = lab_recordings(directory, folder)
        both = [paths['step'], paths['train']]
        fitted = str(Path(folder) / 'fitted.yaml')
        status, result, seconds = run_identify(both, rig, LAB_FIT, fitted)
        _, plain, plain_seconds = run_identify(both, rig, identification.DEFAULT_FIT,
                                               str(Path(folder) / 'plain.yaml'))
        print(f'lab rig, step (1 kHz) + pulse train (100 Hz), identify --shared --fit '
              f'{" ".join(LAB_FIT)}: exit {status} (goal 0), {seconds:.1f} s wall '
              f'(goal <= 20 s: {"met" if seconds <= 20.0 else "MISSED"}), verdict '
              f'{result["verdict"]}')
        print('  fitted: ' + ', '.join(f'{k} {v:.4g}' for k, v in result['fitted'].items()))
        for entry, baseline in zip(result['recordings'], plain['recordings']):
            rms = entry['rms_residual'] * 1e2
            print(f'  {Path(entry["file"]).name:<10} rms {rms:.2f} % of its range (goal <= 2.0 %: '
                  f'{"met" if rms <= 2.0 else "MISSED"}); the paper\'s model fitted alike '
                  f'{baseline["rms_residual"] * 1e2:.2f} % '
                  f'({baseline["rms_residual"] / entry["rms_residual"]:.1f}x)')
        step = result['recordings'][0]
        for key in ('t_rise', 't_fall'):
            measured, model = step['measured'][key], step['model'][key]
            off = model / measured - 1.0
            print(f'  step {key}: measured {measured * 1e3:.0f} ms, model {model * 1e3:.0f} ms '
                  f'({off:+.1%}; goal within 10 %: {"met" if abs(off) <= 0.1 else "MISSED"})')
        print(f"  baseline fit (paper's model) {plain_seconds:.1f} s wall")
        for fit_on, predict in ((('step',), 'train'), (('train',), 'step'),
                                (('step', 'train_low'), 'train_high'),
                                (('step', 'train_high'), 'train_low')):
            part = str(Path(folder) / f'fitted_{"_".join(fit_on)}.yaml')
            names = STEP_FIT if fit_on == ('step',) else LAB_FIT
            status, alone, _ = run_identify([paths[name] for name in fit_on], rig, names, part)
            rms = held_out(part, paths[predict], folder) * 1e2
            print(f'  fitted on the {" + ".join(fit_on)} (--fit {" ".join(names)}; exit '
                  f'{status}, rms {alone["rms_residual"] * 1e2:.2f} %), the {predict} held '
                  f'out: rms {rms:.2f} % (goal <= 3.5 %: {"met" if rms <= 3.5 else "MISSED"})')


def main():
    """Part 1: time identify() and the baseline on the same recording; then part 2."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--lab', metavar='DIR', default=os.environ.get('HASEL_ROS_LAB_DATA'),
                        help="the lab's Data/ files (default: $HASEL_ROS_LAB_DATA)")
    args = parser.parse_args()
    synthetic()
    if args.lab:
        lab(args.lab)
    else:
        print('lab data: skipped, no --lab DIR or HASEL_ROS_LAB_DATA (doc/identify.md says '
              'how to fetch them)')


def synthetic():
    """Time identify() and the baseline on the same recording; print both."""
    start = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
    integrator.warm_up(batch=True)
    times, voltages, strokes = recording(start)
    began = time.perf_counter()
    result = identification.identify(start, times, voltages, strokes)
    fast = time.perf_counter() - began
    began = time.perf_counter()
    slow_fit, slow_evaluations = baseline(start, times, voltages, strokes)
    slow = time.perf_counter() - began
    print(f'10 s at 1 kHz ({times.size} samples), 1 % noise; truth '
          + ', '.join(f'{k} {v:g}' for k, v in TRUTH.items()))
    for label, seconds, fitted, evaluations in (
            ('identify (RODAS4 batch, least_squares)', fast, result.fitted, result.evaluations),
            ('minimize(Nelder-Mead) over solve_ivp', slow, slow_fit, slow_evaluations)):
        errors = ', '.join(f'{k} {fitted[k] / v - 1.0:+.2e}' for k, v in TRUTH.items())
        print(f'  {label:<42} {seconds:8.3f} s  {evaluations:5d} model runs  error {errors}')
    print(f'  speed-up {slow / fast:.1f}x; goal identify < 10 s: '
          f'{"met" if fast < 10.0 else "MISSED"}')


if __name__ == '__main__':
    main()
