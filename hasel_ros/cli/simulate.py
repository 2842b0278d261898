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
simulate: drive the model with any voltage history and write CSV, no ROS needed.

    simulate --preset fig3_viscous --cycles 3 --output run.csv --summary
    simulate --preset fig3_viscous --set waveform=sine --set offset=3000 --duration 20
    simulate --preset fig3_viscous --voltage-file monitor.csv

The voltage is the command node's signal (hasel_ros.control.waveforms.Signal: every
waveform, from the settings of the parameter file and ``--set``), or a
recorded ``time,voltage`` history replayed with hold between its points.
The CSV has the columns ``time,voltage,stroke,strain`` (s, V, m, -), one row
per sample; ``voltage`` is the value held from that sample to the next.
``stroke`` and ``strain`` are the joint's, as the plant publishes them: for
a stack (``units_in_series`` > 1, hasel_ros.model.actuator.PouchStack) the
stack's, and a column ``pouch_stroke`` (m) gives one pouch's.  With a
measurement chain (sensor_window, sensor_time_constant, sensor_delay,
stroke_offset; hasel_ros.model.sensor_chain) ``stroke`` and ``strain`` are
what the sensor reports and a column ``actuator_stroke`` (m) is the stack's
own stroke.  When the model
charges (series_resistance or current_limit > 0) a last column ``current``
(A) is the amplifier's current at each sample, before the sample's voltage
acts, as its monitor reads it (``current_noise``, ``current_offset``,
``current_full_scale`` and ``seed``, as the plant's simulated monitor).
Every option is checked before any work is done: a run longer than
MAX_SAMPLES samples, a signal that the rate does not resolve, an actuator
or a voltage outside the model's range or an output file that cannot be
written exits with status 2 and nothing written.  numpy and the model are
imported once the options are parsed, so that ``--help`` answers at once.
"""

import csv
import math
from pathlib import Path
import sys

from hasel_ros.cli import arguments

MAX_SAMPLES = 10_000_000
"""Most samples one run may have: about 0.8 GB while it runs, 2.8 h at 1 kHz."""

MIN_PHASE_SAMPLES = 2
"""Fewest samples that each phase of a square wave, or half cycle of a sine, must span."""

FOREVER_CYCLES = 3
"""Cycles simulated when the signal runs forever (cycles 0) and no --duration is given."""

SQUARE_LIKE = ('square', 'ramped_square')
"""Waveforms with an on and an off phase per cycle: the ones --summary tabulates."""

OSCILLATING = ('sine', 'triangle', 'chirp')
"""Waveforms whose half cycle, at their highest frequency, the rate must resolve."""

CSV_BLOCK = 10_000
"""Rows that write_csv() formats at once: fast, and little memory beside the table."""

SIGNAL_OPTIONS = ('voltage', 'frequency', 'duty_cycle', 'cycles', 'start_delay',
                  'no_polarity_reversal')
"""Options that shape the signal, so do not go with --voltage-file."""


def _positive(name, value):
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be finite and positive, got {value!r}')
    return value


def make_signal(args, parameters, amplitude):
    """
    Return the waveforms.Signal to play: the file's settings, then the options.

    ``amplitude`` (V) is the actuator's.  A signal that runs forever plays
    FOREVER_CYCLES cycles unless ``--duration`` is given.  ValueError if bad.
    """
    from hasel_ros.control import waveforms
    values = {name: parameters[name] for name in waveforms.SIGNAL_SETTINGS if name in parameters}
    values['amplitude'] = amplitude
    for name in ('frequency', 'duty_cycle', 'cycles', 'start_delay'):
        if getattr(args, name) is not None:
            values[name] = getattr(args, name)
    if args.no_polarity_reversal:
        values['polarity_reversal'] = False
    signal = waveforms.Signal(**values)
    if signal.end_time is None and args.duration is None:
        signal = signal.with_settings(cycles=FOREVER_CYCLES)
    return signal


def check_resolution(signal, rate):
    """ValueError unless ``rate`` (Hz) gives each phase of the signal MIN_PHASE_SAMPLES samples."""
    settings = signal.settings
    if signal.waveform in SQUARE_LIKE:
        duty = settings['duty_cycle']
        shortest = min(duty, 1.0 - duty) * signal.period * rate
        what = f'the shorter phase of the {settings["frequency"]:g} Hz {signal.waveform} wave'
    elif signal.waveform in OSCILLATING:
        highest = settings['frequency']
        if signal.waveform == 'chirp':
            highest = max(highest, settings['chirp_f1'])
        shortest = 0.5 / highest * rate
        what = f'half a cycle of the {signal.waveform} at {highest:g} Hz'
    else:
        return
    if shortest < MIN_PHASE_SAMPLES:
        raise ValueError(f'at {rate:g} Hz {what} spans {shortest:.3g} samples, fewer than '
                         f'{MIN_PHASE_SAMPLES}: raise --rate or lower the frequency')


def sample_count(duration, rate, what):
    """
    Return the number of samples at ``rate`` (Hz) over ``duration`` (s), both ends included.

    ``what`` says where the duration comes from; ValueError beyond MAX_SAMPLES.
    """
    samples = duration * rate
    if not samples < MAX_SAMPLES:
        raise ValueError(f'{what} at {rate:g} Hz are {samples:.3g} samples, more than the '
                         f'limit of {MAX_SAMPLES:g}: lower --rate or shorten the run')
    return int(math.floor(samples)) + 1


def read_voltage_file(path):
    """
    Return the (time s, voltage V) rows of a CSV voltage history as an (n, 2) array.

    A header row must name the columns ``time`` and ``voltage`` (others are
    ignored, so a simulate output replays); a UTF-8 byte order mark, blank
    lines and lines starting with ``#`` are skipped.  Times must be >= 0 and
    strictly increase.  ValueError naming the file and line if not.
    """
    import numpy as np
    where = f'--voltage-file {path}'
    try:
        text = Path(path).read_text(encoding='utf-8-sig')
    except UnicodeDecodeError:
        raise ValueError(f'{where}: not a text (CSV) file') from None
    rows = [(number, [cell.strip() for cell in row])
            for number, row in enumerate(csv.reader(text.splitlines()), start=1)
            if any(cell.strip() for cell in row) and not row[0].lstrip().startswith('#')]
    if not rows or 'time' not in rows[0][1] or 'voltage' not in rows[0][1]:
        raise ValueError(f'{where}: the first row must be a header naming the columns time '
                         'and voltage')
    header = rows[0][1]
    columns = (header.index('time'), header.index('voltage'))
    table = []
    for number, cells in rows[1:]:
        try:
            if len(cells) != len(header):
                raise ValueError
            table.append([float(cells[column]) for column in columns])
        except ValueError:
            raise ValueError(f'{where}, line {number}: expected {len(header)} values with a '
                             f'numeric time and voltage, got {",".join(cells)!r}') from None
    table = np.array(table).reshape(-1, 2)
    if not table.size:
        raise ValueError(f'{where}: a header but no rows')
    if not np.all(np.isfinite(table)):
        raise ValueError(f'{where}: a time or voltage is not finite')
    if table[0, 0] < 0.0 or np.any(np.diff(table[:, 0]) <= 0.0):
        raise ValueError(f'{where}: times must be >= 0 s and strictly increase')
    return table


def replay(table, times):
    """Voltage, V, at ``times`` (s) of the (time, voltage) ``table``: held, 0 V before it."""
    import numpy as np
    index = np.searchsorted(table[:, 0], times, side='right') - 1
    return np.where(index >= 0, table[np.maximum(index, 0), 1], 0.0)


def cycle_summary(trajectory, signal, equilibrium_strain):
    """
    Return one dict per cycle begun in ``trajectory`` of a square-like ``signal``.

    Each has t_on, t_off (s), t_rise, t_fall (s or None) and the peak strain.
    """
    from hasel_ros.model import transitions
    settings, period = signal.settings, signal.period
    begun = math.floor((trajectory.time[-1] - settings['start_delay']) / period) + 1
    count = max(0, min(begun, settings['cycles'] or begun))
    rows = []
    for cycle in range(count):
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


def write_csv(file, header, table):
    """
    Write the ``header`` line and the rows of ``table`` (2-D) to the text ``file``.

    Each value as ``%.9g``, comma-separated: numpy.savetxt's text, at three
    times its speed (one format operation per CSV_BLOCK rows).
    """
    file.write(header + '\n')
    row = ','.join(['%.9g'] * table.shape[1]) + '\n'
    for start in range(0, len(table), CSV_BLOCK):
        block = table[start:start + CSV_BLOCK]
        file.write(row * len(block) % tuple(block.ravel().tolist()))


def _ms(value):
    return '   n/a' if value is None else f'{value * 1e3:9.2f}'


def _model_line(name, model, drive):
    return (f'{name}: phi = {model.phi:.3g}, tau_v/tau_i = {model.tau_ratio:.3g} '
            f'-> {model.regime} (boundary {model.regime_boundary or float("nan"):.3g}), '
            f'e_eq = {model.e_eq * 100:.3f} %, {drive}')


def format_summary(name, model, signal, rows):
    """Return a readable table of the cycles beside ``model``, the actuator's Prediction."""
    e_eq = model.e_eq
    lines = [_model_line(name, model, f'{signal.waveform} wave '
                                      f'{signal.settings["frequency"]:g} Hz'),
             '  cycle   t_R (ms)   t_F (ms)   peak strain / e_eq',
             f'  model  {_ms(model.t_rise)}  {_ms(model.t_fall)}']
    for index, row in enumerate(rows, start=1):
        ratio = row['peak_strain'] / e_eq if e_eq > 0.0 else float('nan')
        lines.append(f'  {index:5d}  {_ms(row["t_rise"])}  {_ms(row["t_fall"])}   {ratio:10.3f}')
    return '\n'.join(lines)


def format_overall(name, model, drive, trajectory):
    """Return the summary of a run that is not square-like: strain extremes beside the model."""
    import numpy as np
    e_eq = model.e_eq
    peak = int(np.argmax(trajectory.strain))

    def share(strain):
        return f'{strain / e_eq:.3f}' if e_eq > 0.0 else 'n/a'
    return '\n'.join([
        _model_line(name, model, drive),
        f'  no per-cycle t_R and t_F: they need a step drive ({" or ".join(SQUARE_LIKE)})',
        f'  peak strain {trajectory.strain[peak] * 100:.3f} % ({share(trajectory.strain[peak])}'
        f' e_eq) at {trajectory.time[peak]:.4g} s, final strain '
        f'{trajectory.strain[-1] * 100:.3f} % ({share(trajectory.strain[-1])} e_eq), '
        f'|V| up to {np.max(np.abs(trajectory.voltage)):g} V'])


def _parser():
    """Return simulate's argument parser: the actuator's options and the run's."""
    parser = arguments.parser('Simulate a Peano-HASEL actuator under a voltage history: the '
                              "command node's signal (the waveform settings of the parameter "
                              'file and --set) or a recorded one (--voltage-file).')
    parser.epilog = (f'A run may have at most {MAX_SAMPLES:g} samples (duration x rate), each '
                     f'phase of a square wave and each half cycle of a sine, triangle or chirp '
                     f'at least {MIN_PHASE_SAMPLES}.')
    parser.add_argument('--voltage', type=float, metavar='V',
                        help='amplitude, V (default: the amplitude parameter)')
    parser.add_argument('--frequency', type=float, metavar='HZ')
    parser.add_argument('--duty-cycle', type=float, metavar='FRACTION')
    parser.add_argument('--cycles', type=int, metavar='N',
                        help="number of cycles, >= 0 (default: the file's; 0, which means "
                             f'forever, simulates {FOREVER_CYCLES} unless --duration is given)')
    parser.add_argument('--start-delay', type=float, metavar='S')
    parser.add_argument('--no-polarity-reversal', action='store_true',
                        help='keep the same polarity every cycle')
    parser.add_argument('--duration', type=float, metavar='S',
                        help="simulated time, s (default: the signal's end, or the voltage "
                             "file's last time)")
    parser.add_argument('--voltage-file', metavar='CSV',
                        help='replay a recorded voltage history instead of the signal: a CSV '
                             'with a header naming time (s, >= 0, increasing) and voltage (V), '
                             'held from each point to the next, 0 V before the first')
    parser.add_argument('--rate', type=float, default=1000.0, metavar='HZ',
                        help='output sample rate (default 1000 Hz)')
    parser.add_argument('--output', default='-', metavar='FILE',
                        help='CSV file to write (default: standard output)')
    parser.add_argument('--summary', action='store_true',
                        help='print a per-cycle table of rise and fall times (square and '
                             'ramped_square waves; otherwise the strain extremes)')
    return parser


def replayed_history(args, rate):
    """
    Return (times s, voltages V, drive) of the ``--voltage-file`` history at ``rate`` Hz.

    ``drive`` says what drives the actuator, for the summary.  ValueError if
    an option that shapes the signal goes with it, or if the file is bad.
    """
    import numpy as np
    given = [f'--{name.replace("_", "-")}' for name in SIGNAL_OPTIONS
             if getattr(args, name) not in (None, False)]
    if given:
        raise ValueError(f'{", ".join(given)} shape(s) the signal; --voltage-file replaces it')
    table = read_voltage_file(args.voltage_file)
    duration = table[-1, 0] if args.duration is None else args.duration
    count = sample_count(duration, rate, f'{duration:g} s of {args.voltage_file}')
    times = np.arange(count) / rate
    return times, replay(table, times), f'{args.voltage_file} replayed'


def signal_history(args, signal, rate):
    """
    Return (times s, voltages V, drive) of ``signal`` at ``rate`` Hz, until its end or --duration.

    ``drive`` says what drives the actuator, for the summary.  ValueError if
    the run is too long or the rate does not resolve the signal.
    """
    import numpy as np
    duration = signal.end_time if args.duration is None else args.duration
    count = sample_count(duration, rate, f'{duration:g} s of the {signal.waveform} signal')
    check_resolution(signal, rate)
    times = np.arange(count) / rate
    return times, signal.value(times), f'{signal.waveform} signal'


def monitored_current(stack, trajectory, parameters):
    """
    Return the amplifier's current, A, at each sample of ``trajectory`` as its monitor reads it.

    The stack's pouches are in parallel: units_in_series times the model
    pouch's current, through the CurrentMonitor of the parameters, seeded
    as the plant's first joint's (hasel_ros.hardware.backend.simulated_monitors).
    """
    import numpy as np

    from hasel_ros.hardware.sensor import CurrentMonitor
    monitor = CurrentMonitor(parameters.get('current_noise', 0.0),
                             parameters.get('current_offset', 0.0),
                             parameters.get('current_full_scale', 0.0) or np.inf,
                             (parameters.get('seed', 0), 0),
                             parameters.get('current_bandwidth', 0.0))
    current = stack.units_in_series * trajectory.current
    if monitor.ideal:
        return current
    return np.array([monitor.measure(value, time) for value, time
                     in zip(current.tolist(), trajectory.time.tolist())])


def _main(argv):
    args = _parser().parse_args(argv)
    import numpy as np

    from hasel_ros.model.actuator import MEASUREMENT_CHAIN
    from hasel_ros.model.charging import check_can_move
    from hasel_ros.model.prediction import check_model_range, predict
    from hasel_ros.model.simulator import simulate
    stack, parameters = arguments.load_settings(args)
    actuator = stack.model_pouch
    rate = _positive('rate', args.rate)
    if args.duration is not None:
        _positive('duration', args.duration)
    if args.voltage_file is not None:
        signal = None
        times, voltages, drive = replayed_history(args, rate)
    else:
        if args.voltage is not None:
            actuator = actuator.with_values(amplitude=abs(args.voltage))
        signal = make_signal(args, parameters, actuator.amplitude)
        times, voltages, drive = signal_history(args, signal, rate)
    check_model_range(actuator.phi(float(np.max(np.abs(voltages)))),
                      actuator.eta * actuator.tau_ratio)
    check_can_move(actuator, float(np.max(np.abs(voltages))))
    arguments.check_output('--output', args.output)
    model = predict(actuator, rest_length=stack.rest_length) if args.summary else None
    trajectory = simulate(actuator, times, voltages, current=actuator.charging)
    reported = stack.reported_stroke(trajectory.time, trajectory.stroke)
    columns = [trajectory.time, trajectory.voltage, reported, reported / stack.rest_length]
    header = 'time,voltage,stroke,strain'
    if any(getattr(stack.pouch, name) for name in MEASUREMENT_CHAIN):
        columns.append(stack.stroke(trajectory.stroke))
        header += ',actuator_stroke'
    if stack.units_in_series > 1:
        columns.append(trajectory.stroke)
        header += ',pouch_stroke'
    if actuator.charging:
        columns.append(monitored_current(stack, trajectory, parameters))
        header += ',current'
    table = np.column_stack(columns)
    if args.output == '-':
        write_csv(sys.stdout, header, table)
    else:
        with open(args.output, 'w') as output:
            write_csv(output, header, table)
    if args.summary:
        name = f'{args.preset or args.params} ({stack.describe()})'
        if signal is not None and signal.waveform in SQUARE_LIKE:
            rows = cycle_summary(trajectory, signal, actuator.equilibrium_strain())
            text = format_summary(name, model, signal, rows)
        else:
            text = format_overall(name, model, drive, trajectory)
        print(text, file=sys.stderr if args.output == '-' else sys.stdout)
    return 0


def main(argv=None):
    """Entry point of the simulate executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
