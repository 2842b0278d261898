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
"""

import math
import sys

import numpy as np

from hasel_ros import transitions, waveforms
from hasel_ros.cli import arguments
from hasel_ros.prediction import predict
from hasel_ros.simulator import simulate


def _positive(name, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be finite and positive, got {value!r}')
    return value


def signal_settings(args, parameters):
    """Return the square-wave settings: options first, then the parameter file."""
    frequency = args.frequency if args.frequency is not None else parameters.get('frequency')
    if frequency is None:
        raise ValueError('no frequency: give --frequency or a "frequency" parameter')
    duty = args.duty_cycle if args.duty_cycle is not None else parameters.get('duty_cycle', 0.5)
    cycles = args.cycles if args.cycles is not None else int(parameters.get('cycles', 0))
    if cycles <= 0:
        cycles = 3
    delay = args.start_delay if args.start_delay is not None else parameters.get(
        'start_delay', 0.0)
    reversal = parameters.get('polarity_reversal', True) and not args.no_polarity_reversal
    settings = {'frequency': _positive('frequency', float(frequency)),
                'duty_cycle': float(duty), 'cycles': cycles,
                'start_delay': float(delay), 'polarity_reversal': bool(reversal)}
    if not (math.isfinite(settings['start_delay']) and settings['start_delay'] >= 0.0):
        raise ValueError(f'start_delay must be finite and >= 0, got {delay!r}')
    return settings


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


def format_summary(name, actuator, settings, rows):
    """Return a readable table of the cycles beside the model's prediction."""
    model = predict(actuator)

    def ms(value):
        return '   n/a' if value is None else f'{value * 1e3:9.2f}'

    e_eq = model['e_eq']
    lines = [f'{name}: phi = {model["phi"]:.3g}, tau_v/tau_i = {model["tau_ratio"]:.3g} '
             f'-> {model["regime"]} (boundary {model["regime_boundary"] or float("nan"):.3g}), '
             f'e_eq = {e_eq * 100:.3f} %, square wave {settings["frequency"]:g} Hz',
             '  cycle   t_R (ms)   t_F (ms)   peak strain / e_eq',
             f'  model  {ms(model["t_rise"])}  {ms(model["t_fall"])}']
    for index, row in enumerate(rows, start=1):
        ratio = row['peak_strain'] / e_eq if e_eq > 0.0 else float('nan')
        lines.append(f'  {index:5d}  {ms(row["t_rise"])}  {ms(row["t_fall"])}   {ratio:10.3f}')
    return '\n'.join(lines)


def _main(argv):
    parser = arguments.parser('Simulate a Peano-HASEL actuator under a square wave.')
    parser.add_argument('--voltage', type=float, metavar='V',
                        help='square-wave amplitude, V (default: the amplitude parameter)')
    parser.add_argument('--frequency', type=float, metavar='HZ')
    parser.add_argument('--duty-cycle', type=float, metavar='FRACTION')
    parser.add_argument('--cycles', type=int, metavar='N',
                        help="number of cycles (default: the file's, or 3 if it says 0)")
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
    duration = settings['start_delay'] + settings['cycles'] / settings['frequency']
    times = np.arange(int(math.floor(duration * rate)) + 1) / rate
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
        print(format_summary(name, actuator, settings, rows),
              file=sys.stderr if args.output == '-' else sys.stdout)
    return 0


def main(argv=None):
    """Entry point of the simulate executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
