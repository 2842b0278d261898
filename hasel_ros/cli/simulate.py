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
simulate: drive the model with a square wave and write CSV, no ROS needed.

    simulate --preset fig3_viscous --cycles 3 --output run.csv --summary

The CSV has the columns ``time,voltage,stroke,strain`` (s, V, m, -), one row
per sample; ``voltage`` is the value held from that sample to the next.
Every option is checked before any work is done: a run longer than
MAX_SAMPLES samples, a square wave that the rate does not resolve, an
actuator outside the model's range or an output file that cannot be
written exits with status 2 and nothing written.
"""

import math
import sys

import numpy as np

from hasel_ros import transitions, waveforms
from hasel_ros.cli import arguments
from hasel_ros.prediction import check_model_range, predict
from hasel_ros.simulator import simulate

MAX_SAMPLES = 10_000_000
"""Most samples one run may have: about 0.8 GB while it runs, 2.8 h at 1 kHz."""

MIN_PHASE_SAMPLES = 2
"""Fewest samples that each on- and off-phase of the square wave must span."""

FOREVER_CYCLES = 3
"""Cycles simulated when the parameter file says 0 (forever), or --cycles 0."""


def _positive(name, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be finite and positive, got {value!r}')
    return value


def signal_settings(args, parameters):
    """Return the square-wave settings: options first, then the parameter file."""
    def setting(name, option, default):
        value = option if option is not None else parameters.get(name, default)
        if value is None:
            raise ValueError(f'no {name}: give --{name.replace("_", "-")} or a "{name}" '
                             'parameter')
        return waveforms.SIGNAL_SETTINGS[name].check(name, value)

    cycles = setting('cycles', args.cycles, 0)
    reversal = setting('polarity_reversal', None, True) and not args.no_polarity_reversal
    return {'frequency': setting('frequency', args.frequency, None),
            'duty_cycle': setting('duty_cycle', args.duty_cycle, 0.5),
            'cycles': cycles or FOREVER_CYCLES,
            'start_delay': setting('start_delay', args.start_delay, 0.0),
            'polarity_reversal': reversal}


def sample_count(settings, rate):
    """
    Return the number of samples at ``rate`` (Hz) over the whole square wave.

    ValueError when that exceeds MAX_SAMPLES or when a phase of the wave spans
    fewer than MIN_PHASE_SAMPLES samples.
    """
    period = 1.0 / settings['frequency']
    samples = (settings['start_delay'] + settings['cycles'] * period) * rate
    if not samples < MAX_SAMPLES:
        raise ValueError(f'{settings["cycles"]} cycles at {settings["frequency"]:g} Hz after '
                         f'{settings["start_delay"]:g} s at {rate:g} Hz are {samples:.3g} '
                         f'samples, more than the limit of {MAX_SAMPLES:g}: lower --rate, '
                         '--cycles or --start-delay, or raise --frequency')
    shortest = min(settings['duty_cycle'], 1.0 - settings['duty_cycle']) * period * rate
    if shortest < MIN_PHASE_SAMPLES:
        raise ValueError(f'at {rate:g} Hz the shorter phase of the {settings["frequency"]:g} '
                         f'Hz square wave spans {shortest:.3g} samples, fewer than '
                         f'{MIN_PHASE_SAMPLES}: raise --rate or lower --frequency')
    return int(math.floor(samples)) + 1


def cycle_summary(trajectory, settings, equilibrium_strain):
    """Return one dict per cycle: t_on, t_off (s), t_rise, t_fall (s or None), peak strain."""
    period = 1.0 / settings['frequency']
    rows = []
    for cycle in range(settings['cycles']):
        t_on = settings['start_delay'] + cycle * period
        t_off = t_on + settings['duty_cycle'] * period
        during = (trajectory.time >= t_on) & (trajectory.time < t_on + period)
        rows.append({
            't_on': t_on, 't_off': t_off,
            't_rise': transitions.rise_time(trajectory.time, trajectory.strain, t_on,
                                            equilibrium_strain),
            't_fall': transitions.fall_time(trajectory.time, trajectory.strain, t_off,
                                            equilibrium_strain),
            'peak_strain': float(trajectory.strain[during].max())})
    return rows


def format_summary(name, model, settings, rows):
    """Return a readable table of the cycles beside ``model``, the actuator's Prediction."""
    def ms(value):
        return '   n/a' if value is None else f'{value * 1e3:9.2f}'

    e_eq = model.e_eq
    lines = [f'{name}: phi = {model.phi:.3g}, tau_v/tau_i = {model.tau_ratio:.3g} '
             f'-> {model.regime} (boundary {model.regime_boundary or float("nan"):.3g}), '
             f'e_eq = {e_eq * 100:.3f} %, square wave {settings["frequency"]:g} Hz',
             '  cycle   t_R (ms)   t_F (ms)   peak strain / e_eq',
             f'  model  {ms(model.t_rise)}  {ms(model.t_fall)}']
    for index, row in enumerate(rows, start=1):
        ratio = row['peak_strain'] / e_eq if e_eq > 0.0 else float('nan')
        lines.append(f'  {index:5d}  {ms(row["t_rise"])}  {ms(row["t_fall"])}   {ratio:10.3f}')
    return '\n'.join(lines)


def _main(argv):
    parser = arguments.parser('Simulate a Peano-HASEL actuator under a square wave.')
    parser.epilog = (f'A run may have at most {MAX_SAMPLES:g} samples ((start delay + cycles '
                     f'/ frequency) x rate), and each on- and off-phase at least '
                     f'{MIN_PHASE_SAMPLES}.')
    parser.add_argument('--voltage', type=float, metavar='V',
                        help='square-wave amplitude, V (default: the amplitude parameter)')
    parser.add_argument('--frequency', type=float, metavar='HZ')
    parser.add_argument('--duty-cycle', type=float, metavar='FRACTION')
    parser.add_argument('--cycles', type=int, metavar='N',
                        help="number of cycles, >= 0 (default: the file's; 0, which means "
                             f'forever in the file, simulates {FOREVER_CYCLES})')
    parser.add_argument('--start-delay', type=float, metavar='S')
    parser.add_argument('--no-polarity-reversal', action='store_true',
                        help='keep the same polarity every cycle')
    parser.add_argument('--rate', type=float, default=1000.0, metavar='HZ',
                        help='output sample rate (default 1000 Hz)')
    parser.add_argument('--output', default='-', metavar='FILE',
                        help='CSV file to write (default: standard output)')
    parser.add_argument('--summary', action='store_true',
                        help='print a per-cycle table of rise and fall times')
    args = parser.parse_args(argv)
    actuator, parameters = arguments.load_settings(args)
    if args.voltage is not None:
        actuator = actuator.with_values(amplitude=abs(args.voltage))
    settings = signal_settings(args, parameters)
    rate = _positive('rate', args.rate)
    count = sample_count(settings, rate)
    check_model_range(actuator.phi(), actuator.eta * actuator.tau_ratio)
    arguments.check_output('--output', args.output)
    model = predict(actuator) if args.summary else None
    times = np.arange(count) / rate
    voltages = waveforms.square(times, actuator.amplitude, **settings)
    trajectory = simulate(actuator, times, voltages)
    table = np.column_stack((trajectory.time, trajectory.voltage, trajectory.stroke,
                             trajectory.strain))
    header = 'time,voltage,stroke,strain'
    if args.output == '-':
        np.savetxt(sys.stdout, table, fmt='%.9g', delimiter=',', header=header, comments='')
    else:
        np.savetxt(args.output, table, fmt='%.9g', delimiter=',', header=header, comments='')
    if args.summary:
        rows = cycle_summary(trajectory, settings, actuator.equilibrium_strain())
        name = args.preset or args.params
        print(format_summary(name, model, settings, rows),
              file=sys.stderr if args.output == '-' else sys.stdout)
    return 0


def main(argv=None):
    """Entry point of the simulate executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
