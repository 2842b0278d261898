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
Benchmark of the physics core: the stepping simulator and the prediction table.

    python bench/bench_core.py [--quick]

Prints, for 10 square-wave cycles of each Fig. 3 actuator at 1 kHz output,
the stepping simulator's real-time factor and its speed against a baseline
measured in the same run (scipy solve_ivp called once per output sample,
from the previous sample's state), with both methods' t_R and t_F against
an event-located reference; then the table lookup's time per query and its
worst error against direct simulation over phi 0.3-5, tau_v/tau_i 1e-6-1e-1.
Goals (issue 2): >= 50x real time, >= 20x the baseline, < 50 us per query,
< 1 % error.
"""

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros import dynamics, geometry, transitions, waveforms  # noqa: E402
from hasel_ros.actuator import Actuator  # noqa: E402
from hasel_ros.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.prediction import normalized_transition_times, shipped_table  # noqa: E402
from hasel_ros.simulator import ActuatorSimulator  # noqa: E402

RATE = 1000.0


def baseline_stroke(actuator, times, voltages, rtol=1e-8):
    """Stroke from one solve_ivp (LSODA) call per output sample, clamped at the stops."""
    state = [geometry.ALPHA_UNZIPPED, 0.0]
    alphas = np.empty(times.size)
    alphas[0] = state[0]
    for k in range(times.size - 1):
        coefficients = actuator.coefficients(voltages[k])
        solution = solve_ivp(
            lambda _t, y: [y[1], dynamics.acceleration(y[0], y[1], coefficients)],
            (times[k], times[k + 1]), state, method='LSODA', rtol=rtol, atol=[1e-10, 1e-8])
        alpha, rate = solution.y[:, -1]
        if alpha < geometry.ALPHA_UNZIPPED:
            alpha, rate = geometry.ALPHA_UNZIPPED, 0.0
        elif alpha > geometry.ALPHA_ZIPPED:
            alpha, rate = geometry.ALPHA_ZIPPED, 0.0
        state = [alpha, rate]
        alphas[k + 1] = alpha
    return actuator.length * geometry.stroke(alphas)


def stepping_stroke(actuator, times, voltages):
    """Stroke from the stepping simulator, one advance() per output sample."""
    simulator = ActuatorSimulator(actuator)
    stroke = np.empty(times.size)
    stroke[0] = 0.0
    for k in range(times.size - 1):
        stroke[k + 1] = simulator.advance(times[k + 1] - times[k], voltages[k]).stroke
    return stroke


def first_cycle_times(actuator, times, strain, settings):
    """t_R and t_F of the first square-wave cycle, s."""
    e_eq = actuator.equilibrium_strain()
    t_on = settings['start_delay']
    t_off = t_on + settings['duty_cycle'] / settings['frequency']
    return (transitions.rise_time(times, strain, t_on, e_eq),
            transitions.fall_time(times, strain, t_off, e_eq))


def bench_simulator(preset, cycles):
    """Print the simulator's speed and accuracy on a preset's square wave."""
    parameters = load_parameters(preset_path(preset))
    actuator = Actuator.from_mapping(parameters)
    settings = {name: parameters[name] for name in ('frequency', 'duty_cycle',
                                                    'polarity_reversal', 'start_delay')}
    duration = settings['start_delay'] + cycles / settings['frequency']
    times = np.arange(int(duration * RATE) + 1) / RATE
    voltages = waveforms.square(times, actuator.amplitude, cycles=cycles, **settings)

    start = time.perf_counter()
    stroke = stepping_stroke(actuator, times, voltages)
    stepping_seconds = time.perf_counter() - start

    # The baseline over the first cycle only: the whole run would take minutes.
    first_cycle = settings['start_delay'] + 1.0 / settings['frequency']
    window = int(first_cycle * RATE) + 1
    start = time.perf_counter()
    baseline = baseline_stroke(actuator, times[:window], voltages[:window])
    baseline_per_sample = (time.perf_counter() - start) / (window - 1)
    start = time.perf_counter()
    stepping_stroke(actuator, times[:window], voltages[:window])
    stepping_per_sample = (time.perf_counter() - start) / (window - 1)

    reference = np.array(normalized_transition_times(
        actuator.phi(), actuator.eta * actuator.tau_ratio)) * actuator.tau_inertial
    measured = first_cycle_times(actuator, times, stroke / actuator.rest_length, settings)
    base = first_cycle_times(actuator, times[:window], baseline / actuator.rest_length,
                             settings)
    print(f'{preset}: {cycles} cycles, {duration:.0f} s simulated, {times.size} samples')
    print(f'  stepping simulator  {stepping_seconds:8.3f} s  real-time factor '
          f'{duration / stepping_seconds:7.1f}x (goal >= 50x)')
    print(f'  first cycle ({window - 1} samples): stepping '
          f'{stepping_per_sample * 1e6:8.1f} us/sample, baseline '
          f'{baseline_per_sample * 1e6:8.1f} us/sample -> '
          f'{baseline_per_sample / stepping_per_sample:6.1f}x faster (goal >= 20x)')
    for label, values in (('stepping', measured), ('baseline', base)):
        errors = [abs(v / r - 1) * 100 if v is not None else math.nan
                  for v, r in zip(values, reference)]
        print(f'  {label:9s} t_R {values[0] * 1e3:9.3f} ms ({errors[0]:.3f} %), '
              f't_F {values[1] * 1e3:9.3f} ms ({errors[1]:.3f} %) vs reference '
              f'{reference[0] * 1e3:.3f} / {reference[1] * 1e3:.3f} ms (goal < 0.5 %)')


def bench_table(points_per_axis):
    """Print the table's time per query and worst error on a grid of points."""
    table = shipped_table()
    queries = 20000
    start = time.perf_counter()
    for k in range(queries):
        table.lookup(0.3 + 4.7 * (k % 97) / 97, 2.85e-3)
    per_query = (time.perf_counter() - start) / queries
    worst = (0.0, None)
    for phi in np.geomspace(0.3, 5.0, points_per_axis):
        for ratio in np.geomspace(1e-6, 1e-1, points_per_axis):
            # shift off the table's nodes so the check interpolates
            phi_q, damping = phi * 1.013, 2.85 * ratio * 1.07
            if not table.covers(phi_q, damping):
                continue
            direct = normalized_transition_times(phi_q, damping)
            looked_up = table.lookup(phi_q, damping)
            error = max(abs(a / b - 1) for a, b in zip(looked_up, direct))
            if error > worst[0]:
                worst = (error, (phi_q, damping / 2.85))
    print(f'prediction table: {per_query * 1e6:.1f} us per query (goal < 50 us); worst '
          f'error {worst[0] * 100:.3f} % at phi = {worst[1][0]:.3g}, tau_v/tau_i = '
          f'{worst[1][1]:.3g} over a {points_per_axis}x{points_per_axis} grid (goal < 1 %)')


def main():
    """Run both benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='2 cycles, coarse table check')
    args = parser.parse_args()
    cycles = 2 if args.quick else 10
    for preset in ('fig3_viscous', 'fig3_inertial'):
        bench_simulator(preset, cycles)
    bench_table(6 if args.quick else 14)
    return 0


if __name__ == '__main__':
    sys.exit(main())
