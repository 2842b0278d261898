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
analyze: per-cycle analysis of a recording (CSV or rosbag2 bag), no ROS needed.

    analyze run.csv --preset fig3_viscous [--json] [--csv cycles.csv] [--plot run.png]
    analyze my_bag/ --params actuator.yaml --topic /gripper/joint_states

The analysis is the observer node's (hasel_ros.analysis.cycle_analysis), fed with the
recorded samples in order.  Exit status: 0 with at least one cycle, 1 when
there is none (or matplotlib is missing for --plot), 2 for bad input.  The
analysis and numpy are imported once the options are parsed, so that
``--help`` answers at once.
"""

import csv
import json
import sys

from hasel_ros.cli import arguments

EXIT_NO_CYCLES = 1
"""Exit status when the recording holds no cycle, or --plot cannot plot."""



def cycle_rows(cycles):
    """Return the cycles as JSON-ready dicts (SI units, None where not measurable)."""
    return [{key: arguments.finite_or_none(value) for key, value in cycle.as_dict().items()}
            for cycle in cycles]


def write_csv(path, cycles):
    """Write one row per cycle, the columns of Cycle.as_dict() (flags joined by ';')."""
    from hasel_ros.analysis.cycle import CYCLE_KEYS
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=CYCLE_KEYS)
        writer.writeheader()
        for row in cycle_rows(cycles):
            row['flags'] = ';'.join(row['flags'])
            writer.writerow({key: '' if value is None else value for key, value in row.items()})


def plot(path, recording, analyzer):
    """Draw strain and voltage against time, with e_eq, t_R and t_F marked, to ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot
    import numpy as np

    origin = float(np.nanmin(recording.time))
    time = recording.time - origin
    figure, strain_axis = pyplot.subplots(figsize=(10, 5))
    voltage_axis = strain_axis.twinx()
    voltage_axis.plot(time, recording.voltage * 1e-3, color='tab:gray', lw=0.8, label='voltage')
    strain_axis.plot(time, recording.stroke / analyzer.rest_length * 1e2, color='tab:blue',
                     lw=1.0, label='strain')
    for cycle in analyzer.cycles:
        if cycle.e_eq is None:
            continue
        end = cycle.t_off if cycle.t_off is not None else cycle.t_end
        strain_axis.hlines(cycle.e_eq * 1e2, cycle.t_on - origin, end - origin,
                           colors='tab:green', linestyles='dashed')
        if cycle.t_rise is not None:
            strain_axis.plot(cycle.t_on + cycle.t_rise - origin, 90.0 * cycle.e_eq, 'v',
                             color='tab:red')
        if cycle.t_fall is not None:
            strain_axis.plot(cycle.t_off + cycle.t_fall - origin, 10.0 * cycle.e_eq, '^',
                             color='tab:orange')
    strain_axis.plot([], [], ls='dashed', color='tab:green', label='e_eq')
    strain_axis.plot([], [], 'v', color='tab:red', label='t_R (0.9 e_eq)')
    strain_axis.plot([], [], '^', color='tab:orange', label='t_F (0.1 e_eq)')
    strain_axis.set_xlabel('time since the first sample (s)')
    strain_axis.set_ylabel('strain (%)')
    voltage_axis.set_ylabel('voltage (kV)')
    handles = [*strain_axis.get_legend_handles_labels()[0],
               *voltage_axis.get_legend_handles_labels()[0]]
    strain_axis.legend(handles=handles, loc='upper right')
    strain_axis.set_title(recording.source)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    pyplot.close(figure)


def _settings(args, recording):
    import numpy as np

    from hasel_ros.analysis import cycle_analysis
    intervals = np.diff(recording.time)
    intervals = intervals[np.isfinite(intervals) & (intervals > 0.0)]
    samples = 0
    if args.filter_window:
        if intervals.size == 0:
            raise ValueError('--filter-window needs at least two samples with increasing times')
        samples = cycle_analysis.filter_window_samples(args.filter_window,
                                                       float(np.median(intervals)))
    return cycle_analysis.AnalysisSettings(voltage_threshold=args.voltage_threshold,
                                           filter_samples=samples, statistics_window=args.window)


def _main(argv):
    parser = arguments.parser('Per-cycle analysis of a recorded actuator response: e_eq, '
                              't_R, t_F, overshoot and regime (SI units).')
    parser.add_argument('recording', help='CSV file (time,voltage,stroke columns), rosbag2 bag '
                                          'directory, or .mcap/.db3 file')
    parser.add_argument('--topic', help='JointState topic in a bag (default: joint_states)')
    parser.add_argument('--joint', metavar='NAME',
                        help="joint name in a bag (default: the parameter file's joint_name, "
                             'or the only joint)')
    parser.add_argument('--rest-length', type=float, metavar='M',
                        help='measured rest length l0, m (default: the rest_length parameter, '
                             "else units_in_series x the pouch's)")
    parser.add_argument('--voltage-threshold', type=float, metavar='V',
                        help='|V| at or above which the voltage is on (default: 10 %% of the '
                             'amplitude)')
    parser.add_argument('--filter-window', type=float, default=0.0, metavar='S',
                        help='noise filter window, s (centred Savitzky-Golay, at most 1001 '
                             'samples; default: none)')
    parser.add_argument('--window', type=int, default=10, metavar='N',
                        help='cycles the statistics look back over (default: %(default)s)')
    parser.add_argument('--json', action='store_true', help='print a JSON list of cycles')
    parser.add_argument('--csv', metavar='FILE', help='also write the cycles as CSV')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='also draw strain and voltage with e_eq, t_R and t_F marked')
    args = parser.parse_args(argv)
    from hasel_ros.analysis import cycle_analysis
    from hasel_ros.analysis.recording import DEFAULT_TOPIC, read_recording
    from hasel_ros.analysis.report import format_summary, format_table
    stack, parameters = arguments.load_settings(args)
    if args.plot and arguments.matplotlib_missing():
        return EXIT_NO_CYCLES
    for option, path in (('--csv', args.csv), ('--plot', args.plot)):
        if path:
            arguments.check_output(option, path)
    joint = args.joint or parameters.get('joint_name')
    recording = read_recording(args.recording, joint_name=joint,
                               topic=DEFAULT_TOPIC if args.topic is None else args.topic)
    rest_length = stack.rest_length if args.rest_length is None else args.rest_length
    analyzer = cycle_analysis.CycleAnalyzer(stack.model_pouch, settings=_settings(args, recording),
                                            rest_length=rest_length)
    analyzer.feed_all(recording.time, recording.voltage, recording.stroke)
    analyzer.finish()
    cycles = analyzer.cycles
    if args.json:
        print(json.dumps(cycle_rows(cycles), allow_nan=False))
    else:
        header, *summary = format_summary(analyzer, recording, stack.describe())
        print('\n'.join([header, format_table(cycles), *summary]))
    if args.csv:
        write_csv(args.csv, cycles)
    if args.plot:
        plot(args.plot, recording, analyzer)
    if not cycles:
        on, _ = analyzer.voltage_levels
        print(f'no cycle in {recording.source}: the voltage never turned on (|V| >= {on:g} V) '
              'and off again', file=sys.stderr)
        return EXIT_NO_CYCLES
    return 0


def main(argv=None):
    """Entry point of the analyze executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
