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
identify: fit the model to a recording and write the fitted parameter file, no ROS needed.

    identify run.csv --preset fig3_viscous [--fit viscosity relative_permittivity]
                     [--output fitted.yaml] [--validate other.csv] [--json] [--plot fit.png]
                     [--strict]
    identify step.csv train.csv --shared --params rig.yaml [--fit ...] [--output fitted.yaml]
    identify DIR ... --preset fig3_viscous [--output-dir FITS/] [--csv] [--workers N]

RECORDING is anything ``analyze`` reads (CSV, rosbag2 bag, bare .mcap); the
fit is hasel_ros.analysis.identification's, and where the recording has the
monitored current and the fitted actuator charges, self-sensing's capacitance
calibration follows (hasel_ros.sensing.calibration; skipped with the reason
otherwise).  A fit that converged writes --output also when it is poor (some
phase misfits), with the verdict and the misfit phases in the file's header
comment and in --json.  Exit status: 0 for a fit (good or poor), 1 for a
poor one under --strict or one that did not converge (nothing written) or
when --plot lacks matplotlib, 2 for bad input.  ``--shared`` fits one
parameter set to several recordings at once (identification.identify_shared);
otherwise several recordings, a directory of them, or --output-dir, --csv,
--workers or --scheduler make a campaign of one fit each
(hasel_ros.cli.identify_campaign).  See doc/identify.md.
The fit and numpy are imported once the options are parsed, so that
``--help`` answers at once.
"""

import json
import math
import sys

from hasel_ros.cli import arguments, identify_campaign
from hasel_ros.model import terms

EXIT_POOR_FIT = 1
"""Exit status of a poor fit under --strict (or when --plot cannot plot)."""

UNITS = {**{name: term.setting.unit.replace('-', '')
            for name, term in terms.TERMS.items() if term.fit is not None},
         'units_in_series': ''}
"""
The unit of each parameter that --fit takes (identification.FITTABLE), in its
order: the fitted terms' (hasel_ros.model.terms), '' for a pure number.
"""


def json_object(result):
    """Return the ``--json`` object: the Identification's as_dict(), non-finite as null."""
    return _clean(result.as_dict())


def _clean(value):
    """Return ``value`` (nested dicts too) with every non-finite float as None."""
    if isinstance(value, dict):
        return {key: _clean(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_clean(item) for item in value]
    return arguments.finite_or_none(value)


def _number(value, scale=1.0, digits=5):
    return 'n/a' if value is None else f'{value * scale:.{digits}g}'


def format_report(source, samples, start, result):
    """Return the table: fitted values with standard errors, residuals, measured vs model."""
    from hasel_ros.analysis import identification
    lines = [f'{source}: {samples} samples, {result.evaluations} model runs',
             f'  {"parameter":<28}{"start":>12}{"fitted":>14}{"std. error":>14}']
    for name, value in result.fitted.items():
        unit = f' ({UNITS[name]})' if UNITS[name] else ''
        error = result.standard_error[name]
        share = '' if error is None or not value else f'  ({error / value * 1e2:.2g} %)'
        lines.append(f'  {name + unit:<28}{_number(start[name]):>12}{_number(value, digits=6):>14}'
                     f'{_number(error, digits=3):>14}{share}')
    lines += [f'  correlation {a} / {b}: {value:+.3f}' + (
        '  (cannot be told apart: fix one of them, or add '
        f'{identification.separating_recording((a, b))})'
        if (a, b) in result.unidentifiable else '')
        for (a, b), value in result.correlation.items()]
    phases = ', '.join(f'{phase} {_number(rms, 1e2, 3)} %'
                       for phase, rms in result.phase_rms.items())
    lines += [f'  rms residual {result.rms_residual * 1e2:.3g} % of the stroke range '
              f'(noise {result.noise * 1e2:.3g} %); {phases}',
              f'  {"":<12}{"measured":>12}{"model":>12}']
    notes = []
    for key, label, scale in (('t_rise', 't_R (ms)', 1e3), ('t_fall', 't_F (ms)', 1e3),
                              ('e_eq', 'e_eq (%)', 1e2)):
        basis = result.model_basis[key]
        mark = ''
        if basis != identification.UNDER_RECORDING:
            if basis not in notes:
                notes.append(basis)
            mark = '*' * (notes.index(basis) + 1)
        lines.append(f'  {label:<12}{_number(result.measured[key], scale):>12}'
                     f'{_number(result.model[key], scale):>12}{mark}')
    lines += [f'  {"*" * number} model: {note}' for number, note in enumerate(notes, start=1)]
    for fit in result.recordings:
        phases = ', '.join(f'{phase} {_number(rms, 1e2, 3)} %'
                           for phase, rms in fit.phase_rms.items())
        lines.append(f'  {fit.file}: rms residual {fit.rms_residual * 1e2:.3g} % of its '
                     f'stroke range; {phases}; t_R {_number(fit.measured["t_rise"], 1e3)} / '
                     f'{_number(fit.model["t_rise"], 1e3)} ms, t_F '
                     f'{_number(fit.measured["t_fall"], 1e3)} / '
                     f'{_number(fit.model["t_fall"], 1e3)} ms (measured / model)'
                     + (f'; misfits the {", ".join(fit.misfit_phases)}'
                        if fit.misfit_phases else ''))
    if result.poor:
        threshold = identification.MISFIT_THRESHOLD * 1e2
        lines.append('  poor fit: the model cannot follow the ' + ', '.join(result.misfit_phases)
                     + f' (systematic residual above {threshold:g} % of the stroke range)')
    return '\n'.join(lines)


def format_validation(source, validation):
    """Return the lines of ``--validate``: the fitted model's residual on another recording."""
    lines = [f'validation on {source} (the fitted model, unfitted there): rms residual '
             f'{validation.rms_residual * 1e2:.3g} % of its stroke range '
             f'(noise {validation.noise * 1e2:.3g} %)',
             f'  {"":<12}{"measured":>12}{"model":>12}']
    for key, label, scale in (('t_rise', 't_R (ms)', 1e3), ('t_fall', 't_F (ms)', 1e3),
                              ('e_eq', 'e_eq (%)', 1e2)):
        lines.append(f'  {label:<12}{_number(validation.measured[key], scale):>12}'
                     f'{_number(validation.model[key], scale):>12}')
    return '\n'.join(lines)


def calibrate(recording, result, stack, parameters):
    """
    Return (CalibrationFit or None, why not) of self-sensing on the fitted actuator.

    The capacitance map's gain and offset (hasel_ros.sensing.calibration) from
    the recording's current, where it has one and the fitted actuator charges.
    """
    import numpy as np

    from hasel_ros.model.actuator import PouchStack
    from hasel_ros.sensing.calibration import fit_calibration
    if recording.current is None or not np.any(np.isfinite(recording.current)):
        return None, ("the recording has no current (a CSV current column, a bag's "
                      'electrical_states)')
    if not result.actuator.charging:
        return None, ('the actuator is an ideal source (series_resistance and current_limit '
                      '0): its current does not tell the capacitance')
    fitted = PouchStack(result.actuator, result.units_in_series, stack.measured_rest_length)
    try:
        return fit_calibration(fitted, recording.time, recording.voltage, recording.current,
                               recording.stroke,
                               parameters.get('current_full_scale', 0.0) or math.inf), ''
    except ValueError as error:
        return None, str(error)


def format_calibration(calibration, reason):
    """Return the lines of the capacitance calibration, or of why it was skipped."""
    if calibration is None:
        return f'capacitance calibration skipped: {reason}'
    rows = (('capacitance_gain', calibration.gain, calibration.gain_error),
            ('capacitance_offset (F)', calibration.offset, calibration.offset_error))
    return '\n'.join([f'capacitance calibration of self-sensing, from '
                      f'{calibration.samples.size} settled holds:']
                     + [f'  {name:<28}{"":>12}{_number(value, digits=6):>14}'
                        f'{_number(error, digits=3):>14}' for name, value, error in rows]
                     + [f'  rms residual {calibration.rms_strain * 1e2:.3g} % strain'])


def calibration_object(calibration, reason):
    """Return the ``--json`` object of the calibration: values and errors, or why skipped."""
    if calibration is None:
        return {'skipped': reason}
    return {'capacitance_gain': calibration.gain, 'capacitance_offset': calibration.offset,
            'standard_error': {'capacitance_gain': calibration.gain_error,
                               'capacitance_offset': calibration.offset_error},
            'holds': int(calibration.samples.size), 'rms_strain': calibration.rms_strain}


def plot(path, recording, result):
    """Draw the measured stroke, the fitted model and the model before the fit, to ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    time = recording.time - recording.time[0]
    figure, axis = pyplot.subplots(figsize=(10, 5))
    axis.plot(time, recording.stroke * 1e3, color='tab:gray', lw=0.8, label='measured')
    axis.plot(time, result.initial_stroke * 1e3, color='tab:orange', ls='dashed', lw=1.2,
              label='model before the fit')
    axis.plot(time, result.fitted_stroke * 1e3, color='tab:blue', lw=1.5, label='fitted model')
    fitted = ', '.join(f'{name} = {value:.4g}' for name, value in result.fitted.items())
    axis.set_title(f'{recording.source}: {fitted}', fontsize=10)
    axis.set_xlabel('time since the first sample (s)')
    axis.set_ylabel('stroke (mm)')
    axis.legend(loc='upper right')
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    pyplot.close(figure)


def _parser():
    parser = arguments.parser('Fit actuator parameters to a recording: the model driven by '
                              "the recording's voltage against its stroke (SI units).")
    parser.add_argument('recording', nargs='+',
                        help='CSV file (time,voltage,stroke columns, and current to calibrate '
                             'self-sensing), rosbag2 bag directory, '
                             'or .mcap/.db3 file; several, or a directory of them, for a '
                             'campaign (doc/identify.md)')
    parser.add_argument('--fit', metavar='NAME', nargs='+', action='extend',
                        help=f'parameters to fit, from {", ".join(UNITS)} (default: '
                             'viscosity relative_permittivity)')
    parser.add_argument('--topic', help='JointState topic in a bag (default: joint_states)')
    parser.add_argument('--joint', metavar='NAME',
                        help="joint name in a bag (default: the parameter file's joint_name, "
                             'or the only joint)')
    parser.add_argument('--output', metavar='FITTED.yaml',
                        help='write the parameter file with the fitted values (a poor fit too, '
                             'its verdict in the header, unless --strict)')
    parser.add_argument('--shared', action='store_true',
                        help='fit one parameter set to all the recordings given (each with its '
                             'own voltage history and rate) instead of one fit each')
    parser.add_argument('--strict', action='store_true',
                        help='a poor fit exits 1 and writes nothing')
    parser.add_argument('--validate', metavar='OTHER_RECORDING',
                        help='run the fitted model, unfitted, on a second recording of the same '
                             'actuator and report its residual there')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='draw measured, fitted and unfitted stroke against time')
    identify_campaign.add_arguments(parser)
    return parser


def _print(args, source, samples, start, result, calibration, other, validation):
    """Print the table (or --json) of the fit, the calibration, and --validate's if given."""
    if args.json:
        document = json_object(result)
        document['calibration'] = _clean(calibration_object(*calibration))
        if validation is not None:
            document['validation'] = json_object(validation)
        print(json.dumps(document, allow_nan=False))
        return
    print(format_report(source, samples, start, result))
    print(format_calibration(*calibration))
    if validation is not None:
        print(format_validation(other.source, validation))


def _write(path, parameters, source, result, calibration):
    """Write the fitted parameter file: the fitted values, the calibration, the verdict."""
    from hasel_ros.analysis import identification
    from hasel_ros.config import paramfile
    values = identification.fitted_parameters(parameters, result)
    fitted = ', '.join(f'{name} {value:.6g}' for name, value in result.fitted.items())
    if calibration is not None:
        values.update(capacitance_gain=calibration.gain, capacitance_offset=calibration.offset)
        fitted += (f'; capacitance_gain {calibration.gain:.6g}, capacitance_offset '
                   f'{calibration.offset:.6g} F')
    misfits = ', '.join(result.misfit_phases) or 'none'
    paramfile.write_parameters(
        path, values, comment=f'Fitted by identify to {source}: {fitted} '
                              f'(rms residual {result.rms_residual * 1e2:.3g} % of the stroke '
                              f'range). Verdict: {result.verdict}; misfit phases: {misfits}')


def _fit(args, names, stack, where):
    """
    Read the recordings and fit them: (recordings, their name, the Identification).

    One recording, or with --shared all of them (directories' contents too) at once.
    """
    from hasel_ros.analysis import identification
    from hasel_ros.analysis.recording import read_recording
    paths = identify_campaign.recordings(args.recording) if args.shared else args.recording[:1]
    if args.shared and len(paths) < 2:
        raise ValueError(f'--shared needs two recordings or more, got {len(paths)}')
    recordings = [read_recording(path, **where) for path in paths]
    options = {'fit': names, 'units_in_series': stack.units_in_series,
               'rest_length': stack.measured_rest_length}
    if args.shared:
        return recordings, ' + '.join(r.source for r in recordings), \
            identification.identify_shared(
                stack.pouch, [(r.source, r.time, r.voltage, r.stroke) for r in recordings],
                **options)
    (recording,) = recordings
    return recordings, recording.source, identification.identify(
        stack.pouch, recording.time, recording.voltage, recording.stroke, **options)


def _main(argv):
    args = _parser().parse_args(argv)
    from hasel_ros.analysis import identification
    from hasel_ros.analysis.recording import DEFAULT_TOPIC, read_recording
    names = identification.check_fit_names(args.fit or identification.DEFAULT_FIT)
    stack, parameters = arguments.load_settings(args)
    if args.plot and arguments.matplotlib_missing():
        return EXIT_POOR_FIT
    for option, path in (('--output', args.output), ('--plot', args.plot)):
        if path:
            if path == '-':
                raise ValueError(f'{option} takes a file name, not -')
            arguments.check_output(option, path)
    if args.shared:
        for option, given in (('--output-dir', args.output_dir), ('--csv', args.csv),
                              ('--workers', args.workers), ('--scheduler', args.scheduler)):
            if given:
                raise ValueError(f'{option} belongs to a campaign (one fit each); --shared '
                                 'makes one fit of all the recordings')
    elif identify_campaign.is_campaign(args):
        if args.validate:
            raise ValueError('--validate runs the fit of one recording on another; a '
                             'campaign fits each of its recordings')
        return identify_campaign.run(args, names, stack, parameters)
    where = {'joint_name': args.joint or parameters.get('joint_name'),
             'topic': DEFAULT_TOPIC if args.topic is None else args.topic}
    recordings, source, result = _fit(args, names, stack, where)
    recording = recordings[0]
    other = None if args.validate is None else read_recording(args.validate, **where)
    start = {**stack.pouch.as_dict(), 'units_in_series': stack.units_in_series}
    validation = None if other is None else identification.validate(
        result.actuator, other.time, other.voltage, other.stroke,
        units_in_series=result.units_in_series, rest_length=stack.measured_rest_length)
    calibration = calibrate(recording, result, stack, parameters)
    _print(args, source, sum(len(r) for r in recordings), start, result, calibration, other,
           validation)
    if args.plot:
        plot(args.plot, recording, result)
    if not result.converged:
        print('the fit did not converge (its model evaluations ran out): fix a parameter or '
              'give a better start' + (f'; --output {args.output} not written'
                                       if args.output else ''), file=sys.stderr)
        return EXIT_POOR_FIT
    if result.poor and args.strict:
        if args.output:
            print(f'--output {args.output} not written: the fit is poor (--strict)',
                  file=sys.stderr)
        return EXIT_POOR_FIT
    if args.output:
        _write(args.output, parameters, source, result, calibration[0])
    return 0


def main(argv=None):
    """Entry point of the identify executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
