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
Benchmark of the physics core: the compiled integrator, the batch model, the sweep, the table.

    python bench/bench_core.py [--quick] [--controller | --guards]

Prints (ratios are against baselines measured in the same run):

- the stepping model (ActuatorSimulator.advance once per sample, and
  simulate() over the whole history) at 1 kHz for square, sine, chirp and a
  random voltage that changes every sample, 20 s each, on the Fig. 3
  actuators (0.96 Pa s, 4.6 mPa s) and the 9.5 Pa s oil, as real-time
  factors and against the LSODA stepper (rtol 1e-8, what the simulator used
  before; timed on the first 2 s);
- the sine at 10 kHz;
- accuracy against the tight reference (LSODA rtol 1e-10, event-located
  stops): t_R, t_F and ringing phase on the square wave, stroke RMS on all;
- 1000 random actuators over 1 s at 1 kHz: simulate_batch and
  BatchSimulator against 1000 single steppers;
- the sweep's 40 x 40 grid against a plain loop of solve_ivp calls
  (prediction.normalized_transition_times, timed on every 10th point);
- the first call (compile) with a cold and a warm cache, in fresh processes;
- the prediction table's time per query and worst error (issue 2);
- the strain controller's cost (StrainController.update, the plant's in-loop
  work per sample, issue 34): a recorded sequence of updates of the inertial
  Fig. 3 actuator (steps and a sine on the simulator) replayed in fresh
  processes on this tree and on the controller of a baseline commit
  (``--controller-baseline``, default CONTROLLER_BASELINE, from git), us per
  update at a steady hold, during a move, at a step's new setpoint (which
  plans the move) and at a sine's (each sample a new setpoint, a short move),
  and the largest difference of their voltages.  ``--controller``
  runs this part alone;
- the voltage guards' cost (hasel_ros.safety: the command node updates a
  VoltageGuard, the plant a GuardBank of up to 50 joints, at every 1 kHz
  sample): us per update() of a VoltageGuard and of a GuardBank of 1 and 50
  joints, every guard passing its target (alone and after a command each
  sample: command(), command_each()), before any command, under an
  emergency stop, with a self-sensing probe and ramping under the slew
  limit; on this tree and on the safety.py of a baseline commit
  (``--guard-baseline``, default GUARD_BASELINE), imported side by side and
  timed interleaved.  ``--guards`` runs this part alone.

Goals (issue 10): >= 200x real time at 1 kHz, >= 50x at 10 kHz, t_R and t_F
within 0.1 %, RMS < 0.1 % of e_eq l0, ringing in phase for 10 periods,
batch >= 100x the single steppers, sweep >= 20x the loop and within 1 %.
The guards, every guard passing: a GuardBank <= 1.1x the baseline's, a
VoltageGuard <= 1.5x.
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

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))

from lsoda_reference import LsodaSimulator, reference_strokes  # noqa: E402
from voltage_histories import history, NAMES, random_actuators  # noqa: E402

from hasel_ros.cli import sweep  # noqa: E402
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.model import ensemble, integrator, transitions  # noqa: E402
from hasel_ros.model.actuator import Actuator  # noqa: E402
from hasel_ros.model.prediction import normalized_transition_times, shipped_table  # noqa: E402
from hasel_ros.model.simulator import ActuatorSimulator, simulate  # noqa: E402

OILS = (('0.96 Pa s', 0.96), ('4.6 mPa s', 4.6e-3), ('9.5 Pa s', 9.5))

CONTROLLER_BASELINE = 'c3eb2ea'
"""The commit whose controller the controller's cost is measured against (numpy on scalars)."""


def fig3(viscosity):
    """Return the Fig. 3 actuator with an oil, Pa s."""
    return Actuator.from_mapping(load_parameters(preset_path('fig3_viscous'))).with_values(
        viscosity=viscosity)


def step_all(simulator, times, voltages):
    """Advance ``simulator`` once per sample; return the strokes, m."""
    dts, values = np.diff(times).tolist(), voltages.tolist()
    advance = simulator.advance
    return np.array([0.0] + [advance(dt, v).stroke for dt, v in zip(dts, values)])


def timed(function, *args):
    """Return (result, wall seconds) of one call."""
    start = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - start


def bench_speed(duration, baseline_window):
    """Print the real-time factors of the stepper and simulate() at 1 kHz and 10 kHz."""
    print(f'stepping model, {duration:g} s histories (real-time factor; x = faster than '
          f'the LSODA stepper on the first {baseline_window:g} s)')
    print(f'  {"oil":10s} {"history":8s} {"rate":>6s} {"advance()":>10s} {"simulate()":>11s} '
          f'{"LSODA":>7s} {"ratio":>7s}')
    worst = math.inf
    for label, viscosity in OILS:
        actuator = fig3(viscosity)
        for name, rate in [(n, 1000.0) for n in NAMES] + [('sine', 10000.0)]:
            times, voltages = history(name, duration, rate)
            _, stepping = timed(step_all, ActuatorSimulator(actuator), times, voltages)
            _, whole = timed(simulate, actuator, times, voltages)
            window = int(baseline_window * rate) + 1
            _, base = timed(step_all, LsodaSimulator(actuator, rtol=1e-8), times[:window],
                            voltages[:window])
            base_factor = baseline_window / base
            factor = duration / stepping
            if rate == 1000.0:
                worst = min(worst, factor)
            print(f'  {label:10s} {name:8s} {rate / 1e3:4.0f}kHz {factor:9.0f}x '
                  f'{duration / whole:10.0f}x {base_factor:6.1f}x {factor / base_factor:6.0f}x')
    print(f'  slowest advance() at 1 kHz: {worst:.0f}x real time (goal >= 200x); '
          '10 kHz sine goal >= 50x')


def _ring(times, strain, level, periods=10):
    above = strain >= level
    k = np.flatnonzero(~above[:-1] & above[1:])[:periods + 1]
    return times[k] + (level - strain[k]) / (strain[k + 1] - strain[k]) * (times[k + 1] - times[k])


def bench_accuracy(duration):
    """Print the accuracy against the LSODA rtol 1e-10 reference."""
    print(f'accuracy against LSODA rtol 1e-10 with event-located stops ({duration:g} s '
          'histories; square: 3.4 s)')
    for label, viscosity in OILS:
        actuator = fig3(viscosity)
        scale = actuator.equilibrium_strain() * actuator.rest_length
        e_eq = actuator.equilibrium_strain()
        for name in NAMES:
            times, voltages = history(name, 3.4 if name == 'square' else duration, 1000.0)
            ours = simulate(actuator, times, voltages)
            reference, _ = reference_strokes(actuator, times, voltages)
            rms = np.sqrt(np.mean((ours.stroke - reference) ** 2)) / scale
            text = f'  {label:10s} {name:7s} stroke RMS {rms * 100:.2e} % of e_eq l0'
            if name == 'square':
                theirs = reference / actuator.rest_length
                for what, function, start in (('t_R', transitions.rise_time, 0.5),
                                              ('t_F', transitions.fall_time, 2.5)):
                    a, b = function(times, ours.strain, start, e_eq), function(
                        times, theirs, start, e_eq)
                    text += (f', {what} {abs(a / b - 1) * 100:.2e} %' if None not in (a, b)
                             else f', {what} n/a within 3.4 s')
                ring, ring_ref = _ring(times, ours.strain, e_eq), _ring(times, theirs, e_eq)
                if ring_ref.size == 11 and ring.size == 11:
                    period = np.mean(np.diff(ring_ref))
                    text += (f', ringing phase over 10 periods '
                             f'{np.max(np.abs(ring - ring_ref)) / period * 360:.1e} deg')
            print(text)
    print('  goals: t_R, t_F within 0.1 %; RMS < 0.1 %; ringing in phase for 10 periods')


def bench_batch(count):
    """Print the batch model's speed against single steppers, 1 s at 1 kHz."""
    actuators = random_actuators(count)
    times = np.arange(1001) * 1e-3
    rng = np.random.default_rng(2)
    # Each its own square wave of random frequency and phase, and a random
    # piecewise-constant voltage changing every sample.
    for label, voltages in (
            ('square waves', np.array([a.amplitude * (np.sin(2 * np.pi * f * times + p) > 0)
                                       for a, f, p in zip(actuators, rng.uniform(1, 20, count),
                                                          rng.uniform(0, 6, count))])),
            ('random every sample', rng.uniform(0.0, 1.0, (count, times.size))
             * [[a.amplitude] for a in actuators])):
        _, single = timed(lambda: [step_all(ActuatorSimulator(a), times, v)
                                   for a, v in zip(actuators, voltages)])
        few = 10
        _, lsoda = timed(lambda: [step_all(LsodaSimulator(a, rtol=1e-8), times, v)
                                  for a, v in zip(actuators[:few], voltages[:few])])
        lsoda *= count / few
        _, whole = timed(ensemble.simulate_batch, actuators, times, voltages)

        def stepping():
            stepper = ensemble.BatchSimulator(actuators)
            for k in range(times.size - 1):
                stepper.advance(1e-3, voltages[:, k])
        _, stepped = timed(stepping)
        print(f'batch of {count} random actuators, 1 s at 1 kHz, {label}:')
        print(f'  {count} single steppers (advance() per sample) {single:.2f} s; '
              f'{count} LSODA steppers {lsoda:.0f} s (from {few})')
        for what, seconds in (('simulate_batch', whole), ('BatchSimulator.advance', stepped)):
            print(f'  {what:22s} {seconds:.3f} s: {single / seconds:5.1f}x the single '
                  f'steppers (goal >= 100x), {lsoda / seconds:5.0f}x the LSODA steppers')


def bench_sweep(points_per_axis, every):
    """Print the sweep's speed and agreement against a loop of solve_ivp calls."""
    actuator = fig3(0.96)
    x_values = np.geomspace(1e-3, 10.0, points_per_axis)
    y_values = np.geomspace(0.05, 2.0, points_per_axis)
    rows, seconds = timed(sweep.sweep, actuator, 'viscosity', x_values, 'load_mass', y_values)
    sample = rows[::every]
    start = time.perf_counter()
    worst = 0.0
    for row in sample:
        point = actuator.with_values(viscosity=row['viscosity'], load_mass=row['load_mass'])
        rise, fall = (t * point.tau_inertial for t in normalized_transition_times(
            point.phi(), point.eta * point.tau_ratio, rtol=1e-8))
        worst = max(worst, abs(row['t_rise'] / rise - 1), abs(row['t_fall'] / fall - 1))
    loop = (time.perf_counter() - start) / len(sample) * len(rows)
    print(f'sweep {points_per_axis}x{points_per_axis} (viscosity x load): {seconds:.2f} s; a '
          f'loop of solve_ivp calls {loop:.1f} s (from {len(sample)} points) -> '
          f'{loop / seconds:.0f}x (goal >= 20x); worst difference {worst * 100:.3f} % '
          '(goal < 1 %)')


_FIRST_CALL = """
import time
start = time.perf_counter()
from hasel_ros.model import integrator
imported = time.perf_counter()
integrator.warm_up()
stepper = time.perf_counter()
integrator.warm_up(batch=True)
print(imported - start, stepper - imported, time.perf_counter() - stepper)
"""


def bench_first_call():
    """Print import and warm-up times in fresh processes, cold and warm compiled-code cache."""
    with tempfile.TemporaryDirectory() as cache:
        environment = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(REPO))
        for label in ('cold', 'warm'):
            out = subprocess.run([sys.executable, '-c', _FIRST_CALL], env=environment,
                                 capture_output=True, text=True, check=True).stdout
            imported, stepper, rest = (float(v) for v in out.split())
            print(f'first call, {label} cache: import {imported:.2f} s, warm_up() (stepper) '
                  f'{stepper:.2f} s, warm_up(batch=True) {rest:.2f} s more')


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


def controller_setpoint(t):
    """Return the strain setpoint of the recorded sequence at ``t`` (s): steps, then a sine."""
    if t < 1.2:
        return (0.03, 0.01, 0.05)[int(t / 0.4)]
    return 0.03 + 0.01 * math.sin(2.0 * math.pi * 2.0 * (t - 1.2))


def record_updates(actuator, settings, duration=2.0, rate=1000.0):
    """Return the update arguments (t, strain, setpoint, rate, measured_at) of a closed loop."""
    from hasel_ros.control.strain_control import StrainController
    controller = StrainController(actuator, **settings)
    simulator = ActuatorSimulator(actuator)
    state, updates = simulator.state(), []
    for k in range(int(duration * rate)):
        t = k / rate
        setpoint = round(controller_setpoint(t), 6)     # a setpoint stream's values
        updates.append((t, state.strain, setpoint, state.velocity / actuator.rest_length, t))
        state = simulator.advance(1.0 / rate, controller.update(*updates[-1]))
    return updates


_REPLAY = """
import json, sys, time
from hasel_ros.control.strain_control import StrainController
from hasel_ros.model.actuator import Actuator
case = json.load(open(sys.argv[1]))
actuator = Actuator(**case['actuator'])
costs, voltages, kinds = [], [], []
for repeat in range(case['repeats']):
    controller = StrainController(actuator, **case['settings'])
    previous, changed_at, kinds, voltages, times = None, 0.0, [], [], []
    for update in case['updates']:
        start = time.perf_counter()
        voltages.append(controller.update(*update))
        times.append(time.perf_counter() - start)
        if update[2] != previous:
            step = previous is None or abs(update[2] - previous) > 0.005
            kinds.append('new step' if step else 'sine sample')
            previous, changed_at = update[2], update[0]
        elif update[0] < changed_at + controller.status.move_duration:
            kinds.append('move')
        else:
            kinds.append('hold')
    costs.append(times)
print(json.dumps({'costs': costs, 'voltages': voltages, 'kinds': kinds}))
"""


def replay_updates(tree, case_path):
    """Replay the recorded updates with the controller of ``tree``; return its costs, voltages."""
    # single-threaded BLAS, as in the nodes (executables.single_threaded_blas)
    environment = dict(os.environ, PYTHONPATH=str(tree), OPENBLAS_NUM_THREADS='1',
                       OMP_NUM_THREADS='1')
    out = subprocess.run([sys.executable, '-c', _REPLAY, case_path], env=environment,
                         capture_output=True, text=True, check=True, cwd=tree).stdout
    return json.loads(out)


def baseline_tree(commit, directory):
    """Write ``commit``'s hasel_ros/ into ``directory`` (git archive); return the directory."""
    archive = subprocess.run(['git', '-C', str(REPO), 'archive', commit, 'hasel_ros'],
                             capture_output=True, check=True).stdout
    subprocess.run(['tar', '-x', '-C', directory], input=archive, check=True)
    return Path(directory)


def bench_controller(baseline, repeats):
    """Print the controller's us per update, baseline commit and this tree; their difference."""
    values = load_parameters(preset_path('fig3_inertial'))
    actuator = Actuator.from_mapping(values)
    settings = {name: values[name] for name in ('proportional_gain', 'integral_gain',
                                                'derivative_gain', 'minimum_move_time',
                                                'feedback_delay_limit')}
    settings['output_delay'] = 0.5e-3       # the simulator applies each voltage for one sample
    case = {'actuator': actuator.as_dict(), 'settings': settings, 'repeats': repeats,
            'updates': record_updates(actuator, settings)}
    with tempfile.TemporaryDirectory() as directory:
        case_path = os.path.join(directory, 'case.json')
        with open(case_path, 'w') as file:
            json.dump(case, file)
        before = replay_updates(baseline_tree(baseline, directory), case_path)
        after = replay_updates(REPO, case_path)
    kinds = np.array(after['kinds'])
    difference = np.max(np.abs(np.subtract(before['voltages'], after['voltages'])))
    print(f'strain controller, inertial Fig. 3, {len(kinds)} updates replayed x {repeats} '
          f'(median us per update; load {os.getloadavg()[0]:.1f}):')
    print(f'  {"update":14s} {"count":>5s} {baseline:>10s} {"this tree":>10s} {"ratio":>6s}')
    for kind in ('hold', 'move', 'new step', 'sine sample'):
        chosen = kinds == kind
        then, now = (np.median(np.array(result['costs'])[:, chosen]) * 1e6
                     for result in (before, after))
        print(f'  {kind:14s} {np.count_nonzero(chosen):5d} {then:10.1f} {now:10.1f} '
              f'{then / now:5.1f}x')
    print(f'  largest voltage difference {difference:.3g} V (same inputs; goal: '
          'floating-point noise)')


GUARD_BASELINE = 'd46fb48'
"""The commit whose safety.py the guards' cost is measured against (three forms of the rules)."""

GUARD_CASES = ('passing', 'commanded', 'fresh', 'held', 'probe', 'slewing')
"""The guards' states timed: every guard passing its target, the same with a
command before each update (a VoltageGuard's command(), a bank's command_each(),
as the plant's controllers offer theirs), no command yet, an emergency stop, a
self-sensing probe on every guard, a ramp under the slew limit."""


def baseline_safety(commit, directory):
    """Import ``commit``'s hasel_ros/safety.py (it imports nothing of hasel_ros) as a module."""
    import importlib.util
    path = Path(directory) / f'safety_{commit}.py'
    path.write_bytes(subprocess.run(['git', '-C', str(REPO), 'show',
                                     f'{commit}:hasel_ros/safety.py'],
                                    capture_output=True, check=True).stdout)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def guard_subject(safety, case, count):
    """Return a VoltageGuard (``count`` None) or a GuardBank of ``safety`` in ``case`` at t = 0."""
    limits = safety.GuardLimits(5000.0, 2.0, 1e4 if case == 'slewing' else 0.0)
    subject = safety.VoltageGuard(limits) if count is None else safety.GuardBank(limits, count)

    def command(voltage):
        return subject.command(voltage if count is None else [voltage] * count, 0.0)

    if case != 'fresh':
        command(3000.0)
        subject.update(0.0)
    if case == 'slewing':
        command(-3000.0)        # 6 kV away at 10 kV/s: a ramp through every sample timed
    if case == 'held':
        subject.hold(safety.EMERGENCY_STOP)
    return subject


def time_guard(safety, case, count, samples=200):
    """Return the us per sample (update(), after a command if ``case`` is commanded)."""
    subject = guard_subject(safety, case, count)
    update = subject.update
    probe = 100.0 if case == 'probe' else 0.0
    probes = probe if count is None else ([probe] * count if probe else None)
    if case == 'commanded':
        start = time.perf_counter()
        if count is None:
            for k in range(1, samples + 1):
                subject.command(3000.0, k * 1e-3)
                update(k * 1e-3, probes)
        else:
            voltages = [3000.0] * count
            for k in range(1, samples + 1):
                subject.command_each(voltages, [k * 1e-3] * count)
                update(k * 1e-3, probes)
    else:
        start = time.perf_counter()
        for k in range(1, samples + 1):
            update(k * 1e-3, probes)
    return (time.perf_counter() - start) / samples * 1e6


def bench_guards(baseline, repeats):
    """Print the guards' us per update, baseline commit and this tree, timed interleaved."""
    from hasel_ros import safety
    with tempfile.TemporaryDirectory() as directory:
        before = baseline_safety(baseline, directory)
    print(f'voltage guards, us per 1 kHz sample: update(), after a command when commanded '
          f'(median of {repeats} runs of 200 samples, the two trees interleaved; load '
          f'{os.getloadavg()[0]:.1f}):')
    print(f'  {"guards":16s} {"state":9s} {baseline:>9s} {"this tree":>10s} {"ratio":>6s}')
    goals = {(None, 'passing'): 1.5, (1, 'passing'): 1.1, (50, 'passing'): 1.1}
    for count in (None, 1, 50):
        for case in GUARD_CASES:
            costs = [[time_guard(module, case, count) for module in (before, safety)]
                     for _ in range(repeats)]
            then, now = np.median(costs, axis=0)
            goal = goals.get((count, case))
            label = 'VoltageGuard' if count is None else f'GuardBank({count})'
            print(f'  {label:16s} {case:9s} {then:9.2f} {now:10.2f} {now / then:5.2f}x'
                  + ('' if goal is None else f'  (goal <= {goal:g}x)'))


def main():
    """Run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true',
                        help='shorter histories, a smaller batch and grid')
    parser.add_argument('--controller', action='store_true',
                        help="only the strain controller's cost against the baseline commit")
    parser.add_argument('--guards', action='store_true',
                        help="only the voltage guards' cost against the baseline commit")
    parser.add_argument('--guard-baseline', default=GUARD_BASELINE, metavar='COMMIT',
                        help=f'the commit whose safety.py is the baseline (default '
                        f'{GUARD_BASELINE})')
    parser.add_argument('--controller-baseline', default=CONTROLLER_BASELINE, metavar='COMMIT',
                        help='the commit whose controller is the baseline (default '
                        f'{CONTROLLER_BASELINE})')
    args = parser.parse_args()
    if args.controller:
        bench_controller(args.controller_baseline, 3)
        return 0
    if args.guards:
        bench_guards(args.guard_baseline, 201)
        return 0
    bench_first_call()
    integrator.warm_up(batch=True)
    bench_speed(4.0 if args.quick else 20.0, 1.0 if args.quick else 2.0)
    bench_accuracy(1.0 if args.quick else 2.0)
    bench_batch(100 if args.quick else 1000)
    bench_sweep(20 if args.quick else 40, 10)
    bench_table(6 if args.quick else 14)
    bench_controller(args.controller_baseline, 1 if args.quick else 3)
    bench_guards(args.guard_baseline, 21 if args.quick else 201)
    return 0


if __name__ == '__main__':
    sys.exit(main())
