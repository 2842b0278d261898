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
Benchmark of the model's extensions (issue 24): integrator speed and accuracy, and identify.

    python bench/bench_extensions.py [--seeds 50] [--quick]

Prints (ratios are against baselines measured in the same run):

- the stepper (ActuatorSimulator.advance once per sample) with the charge
  and the spring, at 1 kHz on square, sine, chirp and random histories and
  at 10 kHz on the sine and the random one, 20 s each, on the Fig. 3
  actuators, as real-time factors and against the paper's model (the
  extensions off) on the same history;
- the error against the LSODA reference of the charged model (rtol 1e-9) on
  the first 2 s of each history, share of the largest stroke;
- identify of a synthetic 14-pouch recording (the issue's stack: 90.25 x
  9.86 mm, 15 um, eps_r 3.15, 170 g; a 5.5 kV step held 9 s, 12 s at 1 kHz,
  5 um noise) with 4 parameters (viscosity, relative_permittivity,
  series_resistance, stiffness): its time, RMS, t_R and t_F against the
  measured, and the fitted model, unfitted, on a staircase (250 V to 8 kV);
  the default 2-parameter fit for comparison;
- recovery: the share of ``--seeds`` noisy recordings whose fitted series
  resistance and stiffness are within 2 standard errors of the truth.

Goals: >= 200x real time at 1 kHz, >= 50x at 10 kHz, <= 0.1 % of the
largest stroke; identify <= 10 s, RMS <= 2.5 %, t_R and t_F within 10 %,
staircase <= 4 %, recovery >= 95 %.
"""

import argparse
from pathlib import Path
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))

from lsoda_reference import charged_reference_strokes, reference_strokes  # noqa: E402
from voltage_histories import history, NAMES  # noqa: E402

from hasel_ros.analysis import identification  # noqa: E402
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.model import integrator  # noqa: E402
from hasel_ros.model.actuator import Actuator, PouchStack  # noqa: E402
from hasel_ros.model.simulator import ActuatorSimulator, simulate  # noqa: E402

EXTENDED = {'R 50 MOhm': {'series_resistance': 5e7},
            'I 20 uA': {'current_limit': 2e-5},
            'R, k, R_l': {'series_resistance': 5e7, 'stiffness': 300.0,
                          'leakage_resistance': 2e9}}
"""The extensions timed, on the Fig. 3 actuators."""

STACK = Actuator(width=0.09025, length=0.00986, film_thickness=15e-6, relative_permittivity=3.15,
                 viscosity=0.06, load_mass=0.17, amplitude=5500.0, series_resistance=3.5e7,
                 stiffness=50.0)
"""The synthetic truth of the identify benchmark: one pouch of the issue's 14-pouch stack."""

UNITS = 14
NOISE = 5e-6
"""Stroke noise of the synthetic recordings, m (standard deviation)."""

FIT = ('viscosity', 'relative_permittivity', 'series_resistance', 'stiffness')


def factors(actuator, times, voltages):
    """Return the real-time factors of advance() once per sample and of simulate()."""
    simulator = ActuatorSimulator(actuator)
    start = time.perf_counter()
    for dt, voltage in zip(np.diff(times), voltages[:-1]):
        simulator.advance(dt, voltage)
    stepping = time.perf_counter() - start
    start = time.perf_counter()
    simulate(actuator, times, voltages)
    whole = time.perf_counter() - start
    return times[-1] / stepping, times[-1] / whole


def bench_speed(duration):
    """Print real-time factors with the extensions, and against them off, same history."""
    fig3 = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
    print(f'{duration:g} s histories: real-time factor of advance() / simulate() (in brackets: '
          'x the paper model, extensions off, on the same history)')
    worst = {}
    for viscosity in (0.96, 4.6e-3):
        for name, rate in [(n, 1000.0) for n in NAMES] + [('sine', 1e4), ('random', 1e4)]:
            times, voltages = history(name, duration, rate)
            base = fig3.with_values(viscosity=viscosity)
            plain = factors(base, times, voltages)
            cells = []
            for changes in EXTENDED.values():
                extended = factors(base.with_values(**changes), times, voltages)
                for kind, value in zip(('advance', 'simulate'), extended):
                    worst[kind, rate] = min(worst.get((kind, rate), np.inf), value)
                cells.append(f'{extended[0]:4.0f}/{extended[1]:4.0f}x '
                             f'({extended[0] / plain[0]:4.2f}/{extended[1] / plain[1]:4.2f})')
            print(f'  {viscosity:6g} Pa s {name:6s} {rate / 1e3:2.0f} kHz  off {plain[0]:4.0f}/'
                  f'{plain[1]:4.0f}x  ' + '  '.join(f'{label} {cell}'
                                                    for label, cell in zip(EXTENDED, cells)))
    for kind in ('advance', 'simulate'):
        print(f'  slowest {kind}() with extensions: {worst[kind, 1000.0]:.0f}x at 1 kHz (goal '
              f'>= 200x), {worst[kind, 10000.0]:.0f}x at 10 kHz (goal >= 50x)')


def bench_accuracy(window):
    """Print the largest error against the charged LSODA reference, share of the stroke."""
    fig3 = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
    print(f'accuracy against LSODA rtol 1e-9 (first {window:g} s at 1 kHz), % of the largest '
          'stroke')
    worst = 0.0
    for viscosity in (0.96, 4.6e-3):
        for name in NAMES:
            times, voltages = history(name, window, 1000.0)
            cells = []
            for label, changes in EXTENDED.items():
                actuator = fig3.with_values(viscosity=viscosity, **changes)
                stroke = simulate(actuator, times, voltages).stroke
                reference = (charged_reference_strokes if actuator.charging else
                             reference_strokes)(actuator, times, voltages, rtol=1e-9)[0]
                error = np.max(np.abs(stroke - reference)) / np.max(np.abs(reference))
                worst = max(worst, error)
                cells.append(f'{label} {error * 1e2:.1e}')
            print(f'  {viscosity:6g} Pa s {name:7s} ' + '  '.join(cells))
    print(f'  worst {worst * 1e2:.2e} % (goal <= 0.1 %)')


def recording(times, voltages, seed, truth=STACK):
    """Return the synthetic stack's stroke under ``voltages``, with noise (seeded), m."""
    stroke = UNITS * simulate(PouchStack(truth, UNITS).model_pouch, times, voltages).stroke
    return stroke + np.random.default_rng(seed).normal(0.0, NOISE, times.size)


def step_history():
    """Return the issue's step: 5.5 kV held 9 s from 1 s, 12 s at 1 kHz."""
    times = np.arange(12000) * 1e-3
    return times, np.where((times >= 1.0) & (times < 10.0), 5500.0, 0.0)


def staircase_history():
    """Return a staircase of steps from 250 V to 8 kV, 1.5 s each, then 3 s off, 1 kHz."""
    levels = np.geomspace(250.0, 8000.0, 8)
    times = np.arange(int(1000 * (1.5 * levels.size + 3.0))) * 1e-3
    index = np.minimum((times // 1.5).astype(int), levels.size)
    return times, np.where(index < levels.size, levels[np.minimum(index, levels.size - 1)], 0.0)


def bench_identify():
    """Print the 4-parameter fit of the synthetic stack: time, residual, times, staircase."""
    times, voltages = step_history()
    strokes = recording(times, voltages, 1)
    start = STACK.with_values(viscosity=0.05, series_resistance=0.0, stiffness=0.0)
    began = time.perf_counter()
    result = identification.identify(start, times, voltages, strokes, fit=FIT,
                                     units_in_series=UNITS)
    seconds = time.perf_counter() - began
    print(f'identify, 12 s at 1 kHz, {len(FIT)} parameters: {seconds:.2f} s (goal <= 10 s), '
          f'{result.evaluations} model runs')
    for name in FIT:
        print(f'  {name:22s} {result.fitted[name]:11.5g} +- {result.standard_error[name]:.2g}'
              f'  (truth {getattr(STACK, name):g})')
    print(f'  rms {result.rms_residual * 1e2:.3f} % of the range (noise '
          f'{result.noise * 1e2:.3f} %), misfits: {list(result.misfit_phases) or "none"}')
    for key in ('t_rise', 't_fall'):
        measured, model = result.measured[key], result.model[key]
        print(f'  {key}: measured {measured * 1e3:.2f} ms, fitted {model * 1e3:.2f} ms '
              f'({(model / measured - 1) * 1e2:+.2f} %, goal within 10 %)')
    stair_times, stair_voltages = staircase_history()
    check = identification.validate(result.actuator, stair_times, stair_voltages,
                                    recording(stair_times, stair_voltages, 2),
                                    units_in_series=UNITS)
    print(f'  the fitted model on a staircase 250 V - 8 kV: rms {check.rms_residual * 1e2:.3f} % '
          '(goal <= 4 %)')
    began = time.perf_counter()
    plain = identification.identify(start, times, voltages, strokes, units_in_series=UNITS)
    seconds = time.perf_counter() - began
    print(f'  the default fit (viscosity, relative_permittivity): {seconds:.2f} s, rms '
          f'{plain.rms_residual * 1e2:.2f} %, viscosity {plain.fitted["viscosity"]:.3g} Pa s '
          f'(truth {STACK.viscosity:g}), misfits: {list(plain.misfit_phases) or "none"}')


def bench_recovery(seeds):
    """Print how often R and k are recovered within 2 standard errors over ``seeds`` recordings."""
    times, voltages = step_history()
    start = STACK.with_values(viscosity=0.05, series_resistance=0.0, stiffness=0.0)
    hits = {name: 0 for name in FIT}
    began = time.perf_counter()
    for seed in range(seeds):
        result = identification.identify(start, times, voltages,
                                         recording(times, voltages, 100 + seed), fit=FIT,
                                         units_in_series=UNITS)
        for name in FIT:
            error = abs(result.fitted[name] - getattr(STACK, name))
            hits[name] += error <= 2.0 * result.standard_error[name]
    print(f'recovery over {seeds} seeded recordings ({time.perf_counter() - began:.0f} s): '
          + ', '.join(f'{name} {count}/{seeds}' for name, count in hits.items())
          + ' within 2 standard errors (goal >= 95 % for series_resistance, stiffness)')


def main():
    """Run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seeds', type=int, default=50)
    parser.add_argument('--quick', action='store_true', help='5 s histories, 10 seeds')
    args = parser.parse_args()
    integrator.warm_up(batch=True)
    print(f'ahead-of-time kernels: {integrator.AHEAD_OF_TIME}')
    bench_speed(5.0 if args.quick else 20.0)
    bench_accuracy(2.0)
    bench_identify()
    bench_recovery(10 if args.quick else args.seeds)


if __name__ == '__main__':
    main()
