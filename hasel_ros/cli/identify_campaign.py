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
identify over a campaign: several recordings, or a directory of them, in one run.

    identify DIR --preset fig3_viscous [--output-dir FITS/] [--json | --csv]
                 [--workers N | --scheduler ADDRESS]

The fits are hasel_ros.analysis.campaign.identify_many()'s, on the executor
that --workers or --scheduler give (hasel_ros.cli.executors).  Prints one
row per recording (its status, fitted values, RMS residual and, for a poor
or failed one, why) and the campaign's mean, SD and trend per hour of each
fitted parameter over the good fits.  --output-dir writes FITS/NAME.yaml for
each good fit.  Exit status: 0 when every fit is good, 1 when some are poor
or failed, 2 for bad input (before any fit).  See doc/identify.md.
"""

import csv
import json
from pathlib import Path
import sys

from hasel_ros.cli import arguments, executors

SECONDS_PER_HOUR = 3600.0


def add_arguments(parser):
    """Add a campaign's options to identify's ``parser``: --output-dir, --csv, the executor."""
    parser.add_argument('--output-dir', metavar='FITS',
                        help='a campaign: write FITS/NAME.yaml for each good fit')
    parser.add_argument('--csv', action='store_true', help='a campaign: print it as CSV')
    executors.add_executor_arguments(parser)


def is_campaign(args):
    """Return whether the parsed identify ``args`` ask for a campaign rather than one fit."""
    path = Path(args.recording[0])
    directory = path.is_dir() and not (path / 'metadata.yaml').is_file()
    return (len(args.recording) > 1 or directory or bool(args.output_dir) or args.csv
            or bool(args.workers) or bool(args.scheduler))


def recordings(paths):
    """Return the recordings that RECORDING ... name: files and bags, and directories' contents."""
    from hasel_ros.analysis import campaign
    found = []
    for path in map(Path, paths):
        is_bag = path.is_dir() and (path / 'metadata.yaml').is_file()
        found += campaign.recordings_in(path) if path.is_dir() and not is_bag else [str(path)]
    return found


def output_names(output_dir, paths):
    """Return {recording: FITS/NAME.yaml}; ValueError if two recordings share a NAME."""
    names = {path: Path(output_dir) / (Path(path).stem + '.yaml') for path in paths}
    seen = {}
    for path, target in names.items():
        if target in seen:
            raise ValueError(f'--output-dir: {seen[target]} and {path} would both be written '
                             f'to {target}')
        seen[target] = path
    return names


def _cell(value, digits=6):
    return '' if value is None else f'{value:.{digits}g}'


def _exact(value):
    """Return a number as CSV text that reads back to the same float ('' for None)."""
    return '' if value is None else repr(value)


def format_table(fits, names, summary):
    """Return the campaign's table: a row per recording, then mean, SD and trend per hour."""
    from hasel_ros.model.actuator import ACTUATOR_SETTINGS, UNITS_IN_SERIES
    settings = {**ACTUATOR_SETTINGS, 'units_in_series': UNITS_IN_SERIES}
    heads = [name + ('' if settings[name].unit in ('', '-') else f' ({settings[name].unit})')
             for name in names]
    widths = [max(len(head), 12) for head in heads]
    source = max([len('recording')] + [len(fit.recording) for fit in fits])
    counts = {status: sum(fit.status == status for fit in fits) for status in ('ok', 'poor',
                                                                                 'failed')}
    lines = [f'{len(fits)} recordings: {counts["ok"]} good fits, {counts["poor"]} poor, '
             f'{counts["failed"]} failed',
             f'  {"recording":<{source}}  {"status":<6}  {"start (s)":>12}  '
             + '  '.join(f'{head:>{width}}' for head, width in zip(heads, widths))
             + f'  {"rms (%)":>8}  reason']
    for fit in fits:
        fitted = fit.identification.fitted if fit.identification else {}
        rms = fit.identification.rms_residual * 1e2 if fit.identification else None
        lines.append(f'  {fit.recording:<{source}}  {fit.status:<6}  '
                     f'{_cell(fit.start_time, 10):>12}  '
                     + '  '.join(f'{_cell(fitted.get(name)):>{width}}'
                                 for name, width in zip(names, widths))
                     + f'  {_cell(rms, 3):>8}  {fit.reason}'.rstrip())
    for label, key, scale in (('mean', 'mean', 1.0), ('SD', 'sd', 1.0),
                              ('trend (/h)', 'trend', SECONDS_PER_HOUR)):
        values = [summary.get(name, {}).get(key) for name in names]
        lines.append(f'  {label:<{source}}  {"":<6}  {"":>12}  '
                     + '  '.join(f'{_cell(None if v is None else v * scale):>{width}}'
                                 for v, width in zip(values, widths)).rstrip())
    return '\n'.join(lines)


def json_object(fits, summary):
    """Return the --json object: every recording's row and fit, and the campaign's summary."""
    def clean(value):
        if isinstance(value, dict):
            return {key: clean(item) for key, item in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(item) for item in value]
        return arguments.finite_or_none(value)

    return clean({'units': 'SI', 'trend_unit': 'per s',
                  'recordings': [{'recording': fit.recording, 'status': fit.status,
                                  'reason': fit.reason, 'start_time': fit.start_time,
                                  'samples': fit.samples,
                                  'fit': fit.identification.as_dict() if fit.identification
                                  else None} for fit in fits],
                  'campaign': summary})


def write_csv(file, fits, names, summary):
    """Write the --csv table: a row per recording, then mean, sd and trend_per_s rows."""
    writer = csv.writer(file, lineterminator='\n')
    writer.writerow(['recording', 'status', 'start_time', 'samples', *names,
                     *(f'{name}_std_error' for name in names), 'rms_residual', 'reason'])
    for fit in fits:
        result = fit.identification
        fitted = result.fitted if result else {}
        errors = result.standard_error if result else {}
        writer.writerow([fit.recording, fit.status, _exact(fit.start_time), fit.samples,
                         *(_exact(fitted.get(name)) for name in names),
                         *(_exact(arguments.finite_or_none(errors.get(name))) for name in names),
                         _exact(result.rms_residual) if result else '', fit.reason])
    for label, key in (('mean', 'mean'), ('sd', 'sd'), ('trend_per_s', 'trend')):
        writer.writerow([label, 'campaign', '', '',
                         *(_exact(summary.get(name, {}).get(key)) for name in names),
                         *([''] * len(names)), '', ''])


def write_fits(fits, targets, parameters):
    """Write the parameter file of each good fit to its target."""
    from hasel_ros.analysis import identification
    from hasel_ros.config import paramfile
    for fit in fits:
        if fit.status != 'ok':
            continue
        result = fit.identification
        fitted = ', '.join(f'{name} {value:.6g}' for name, value in result.fitted.items())
        paramfile.write_parameters(
            targets[fit.recording], identification.fitted_parameters(parameters, result),
            comment=f'Fitted by identify to {fit.recording}: {fitted} '
                    f'(rms residual {result.rms_residual * 1e2:.3g} % of the stroke range)')


def run(args, names, stack, parameters):
    """Fit the campaign that the parsed ``args`` name; print it; return the exit status."""
    from hasel_ros.analysis import campaign
    for option in ('output', 'plot'):
        if getattr(args, option):
            raise ValueError(f'--{option} takes one recording; for several, --output-dir')
    if args.json and args.csv:
        raise ValueError('--json and --csv: choose one')
    paths = recordings(args.recording)
    targets = output_names(args.output_dir, paths) if args.output_dir else {}
    joint = args.joint or parameters.get('joint_name')
    with executors.executor(args) as pool, \
            executors.progress_bar('identify', len(paths)) as progress:
        if targets:
            Path(args.output_dir).mkdir(exist_ok=True)
            for target in targets.values():
                arguments.check_output('--output-dir', target)
        fits = campaign.identify_many(
            paths, stack.pouch, fit=names, units_in_series=stack.units_in_series,
            rest_length=stack.measured_rest_length, joint_name=joint,
            topic=campaign.DEFAULT_TOPIC if args.topic is None else args.topic, executor=pool,
            done=None if progress is None else _counter(progress, len(paths)))
    summary = campaign.summary(fits)
    if args.json:
        print(json.dumps(json_object(fits, summary), allow_nan=False))
    elif args.csv:
        write_csv(sys.stdout, fits, names, summary)
    else:
        print(format_table(fits, names, summary))
    if targets:
        write_fits(fits, targets, parameters)
    return 0 if all(fit.status == 'ok' for fit in fits) else 1


def _counter(progress, total):
    """Return a done(index) callback that counts finished fits into progress(done, total)."""
    count = [0]

    def done(_index):
        count[0] += 1
        progress(count[0], total)
    return done
