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
Benchmark of identify (issue 13): fitting 10 s of a 1 kHz recording.

    python bench/bench_identify.py

The recording: the Fig. 3 actuator with 1.3 Pa s and eps_r 3.2, two 0.25 Hz
square cycles after 0.5 s, 1 % sensor noise; the fit starts from the preset
(0.96 Pa s, 3.5).  Prints the time of hasel_ros.analysis.identification.identify()
and, measured in the same run, of the baseline: scipy.optimize.minimize
(Nelder-Mead, log parameters) over solve_ivp (LSODA, rtol 1e-6) of the
equation of motion (hasel_ros.model.dynamics), voltage segment by voltage segment
with the unzipped stop as an event.  Goal: identify under 10 s.
"""

import math
from pathlib import Path
import sys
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


def solve_ivp_strokes(actuator, times, voltages):
    """Stroke, m, under the zero-order-held voltages: solve_ivp per constant-voltage segment."""
    edges = np.concatenate(([0], np.flatnonzero(np.diff(voltages)) + 1, [times.size]))
    low = geometry.ALPHA_UNZIPPED
    alpha, rate, out = low, 0.0, np.empty(times.size)
    for a, b in zip(edges[:-1], edges[1:]):
        coefficients = actuator.coefficients(voltages[a])
        end = times[b] if b < times.size else times[-1]
        segment = times[a:b]
        if alpha <= low and dynamics.static_force(low, coefficients) <= 0.0:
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


def main():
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
