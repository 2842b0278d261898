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
sweep: t_R, t_F, e_eq and the regime over a grid of two parameters, no ROS needed.

    sweep --preset fig3_viscous --x viscosity:1e-3:10:40:log
          --y load_mass:0.05:2:40:log [--json] [--output FILE] [--plot FILE.png]
          [--workers N | --scheduler ADDRESS]

An axis is NAME:LOW:HIGH:COUNT[:log|lin]; NAME is an actuator parameter or
phi (sets the amplitude) or tau_ratio (sets the viscosity), applied after
the plain parameters.  The times come from the compiled model on all cores
(hasel_ros.model.ensemble.transition_times), the regime from the model's boundary
(hasel_ros.model.prediction.regime_boundary); with --workers or --scheduler
(hasel_ros.cli.executors) the grid goes out in pieces to other processes or
machines, with the same result to the bit.  A grid of more than MAX_POINTS
points or MAX_BOUNDARIES distinct (phi, eta), or a point outside the
model's range, exits with status 2.  The model and numpy are imported once
the options are parsed, so that ``--help`` answers at once.
"""

import csv
import json
import math
import sys

from hasel_ros.cli import arguments, executors
from hasel_ros.parallel import run_pieces, spans

MAX_POINTS = 40_000
"""Largest grid sweep accepts (200 x 200; 40 x 40 takes about 0.5 s on two cores)."""

MAX_BOUNDARIES = 2000
"""Most distinct (phi, eta) pairs, each a regime boundary of about 6 ms to compute."""

MAX_AXIS = 1000
"""Largest number of values along one axis."""

PIECE_POINTS = 1000
"""Grid points in one task of sweep() (about 0.1 s of work)."""

PIECE_BOUNDARIES = 20
"""Regime boundaries in one task of sweep() (about 0.1 s)."""

DERIVED = ('tau_ratio', 'phi')
"""Axes that are not actuator parameters, in the order they are applied."""

COLUMNS = ('phi', 'tau_ratio', 'regime_boundary', 'regime', 'e_eq', 't_rise', 't_fall',
           'stack_stroke_eq')
"""
Output columns after the two axes: -, -, -, text, -, s, s, m.  The strain
and the times are each pouch's and the stack's alike; ``stack_stroke_eq`` is
the equilibrium stroke of the stack of ``units_in_series`` pouches.
"""


def parse_axis(text):
    """Return (name, values) from NAME:LOW:HIGH:COUNT[:log|lin]."""
    import numpy as np

    from hasel_ros.model.actuator import ACTUATOR_SETTINGS
    parts = text.split(':')
    if len(parts) not in (4, 5):
        raise ValueError(f'an axis is NAME:LOW:HIGH:COUNT[:log|lin], got {text!r}')
    name, low, high, count = parts[:4]
    spacing = parts[4] if len(parts) == 5 else 'lin'
    if name not in ACTUATOR_SETTINGS and name not in DERIVED:
        raise ValueError(f'axis {name!r}: choose an actuator parameter '
                         f'({", ".join(ACTUATOR_SETTINGS)}) or {" or ".join(DERIVED)}')
    try:
        low, high, count = float(low), float(high), int(count)
    except ValueError:
        raise ValueError(f'axis {text!r}: LOW and HIGH must be numbers, COUNT a whole number')
    if not 1 <= count <= MAX_AXIS:
        raise ValueError(f'axis {name}: COUNT must be 1-{MAX_AXIS}, got {count}')
    if spacing not in ('log', 'lin'):
        raise ValueError(f'axis {name}: spacing must be log or lin, got {spacing!r}')
    if not (math.isfinite(low) and math.isfinite(high) and low < high or count == 1):
        raise ValueError(f'axis {name}: need finite LOW < HIGH, got {low:g}, {high:g}')
    if spacing == 'log':
        if low <= 0.0:
            raise ValueError(f'axis {name}: a log axis needs LOW > 0, got {low:g}')
        return name, spacing, np.geomspace(low, high, count)
    return name, spacing, np.linspace(low, high, count)


def _with(actuator, values):
    """Return ``actuator`` with the (name, value) pairs applied, derived ones last."""
    from hasel_ros.model.actuator import check_parameter
    plain = {n: check_parameter(n, v) for n, v in values if n not in DERIVED}
    actuator = actuator.with_values(**plain)
    derived = dict(values)
    if 'tau_ratio' in derived:
        viscosity = derived['tau_ratio'] * actuator.viscosity / actuator.tau_ratio
        actuator = actuator.with_values(viscosity=check_parameter('viscosity', viscosity))
    if 'phi' in derived:
        voltage = actuator.voltage_for_phi(derived['phi'])
        actuator = actuator.with_values(amplitude=check_parameter('amplitude', voltage))
    return actuator


def axis_value(actuator, name, units_in_series=1):
    """Return the value of axis ``name`` for ``actuator`` (a model pouch of that many units)."""
    if name == 'phi':
        return actuator.phi()
    if name == 'tau_ratio':
        return actuator.tau_ratio
    from hasel_ros.model.actuator import TERMS
    # the joint's value: the model pouch's over the stack's share (PouchStack.model_pouch)
    return getattr(actuator, name) * units_in_series ** -TERMS[name].stack_power


def sweep(actuator, x_name, x_values, y_name, y_values, units_in_series=1, executor=None,
          progress=None, piece_points=PIECE_POINTS):
    """
    Return one dict per grid point (y slowest), with the two axes and COLUMNS.

    ``actuator`` is one pouch of a stack of ``units_in_series``.  With a
    concurrent.futures.Executor the grid goes out in tasks of
    ``piece_points`` points and then of PIECE_BOUNDARIES regime boundaries
    (hasel_ros.parallel); the rows are the same to the bit as without one.
    ``progress``, if given, is called as progress(done, total) as the tasks
    finish (points, then boundaries).

    Raises ValueError for a grid over MAX_POINTS or MAX_BOUNDARIES, a
    parameter out of bounds or a point outside the model's range
    (prediction.OutsideModelRange).
    """
    count = len(x_values) * len(y_values)
    if count > MAX_POINTS:
        raise ValueError(f'the grid has {count} points, more than MAX_POINTS = {MAX_POINTS}')
    if x_name == y_name:
        raise ValueError(f'--x and --y are both {x_name}')
    tally = _Tally(progress, count)
    pieces = spans(count, piece_points)
    parts = run_pieces(_grid_rows, pieces, actuator,
                       ((x_name, list(x_values)), (y_name, list(y_values))), units_in_series,
                       executor=executor, done=lambda index: tally.add(len(pieces[index])))
    keys = list(dict.fromkeys(key for _, part_keys, _ in parts for key in part_keys))
    if len(keys) > MAX_BOUNDARIES:
        raise ValueError(f'the grid has {len(keys)} distinct (phi, eta), more than '
                         f'MAX_BOUNDARIES = {MAX_BOUNDARIES}')
    for _, _, error in parts:
        if error is not None:
            raise error
    tally.total += len(keys)
    groups = [keys[span.start:span.stop] for span in spans(len(keys), PIECE_BOUNDARIES)]
    found = run_pieces(_boundaries, groups, executor=executor,
                       done=lambda index: tally.add(len(groups[index])))
    boundaries = dict(zip(keys, (value for values in found for value in values)))
    rows = [row for part_rows, _, _ in parts for row in part_rows]
    for row in rows:
        boundary = boundaries[row.pop('key')]
        row['regime_boundary'] = boundary
        row['regime'] = ('unknown' if boundary is None else
                         'viscous' if row['tau_ratio'] > boundary else 'inertial')
    return rows


class _Tally:
    """Work done and to do, passed on to a progress(done, total) callback."""

    def __init__(self, progress, total):
        self.progress, self.total, self.done = progress, total, 0

    def add(self, count):
        """Count ``count`` more done and tell the callback."""
        self.done += count
        if self.progress is not None:
            self.progress(self.done, self.total)


def _grid_rows(actuator, axes, units_in_series, span):
    """
    Return (rows, keys, error) of the grid points at flat indices ``span`` (y slowest).

    A task of sweep(): ``axes`` is ((x name, x values), (y name, y values)).
    The rows lack the regime (each holds its (phi, eta) as 'key'); ``keys``
    are their distinct (phi, eta) in order; ``error`` is the first point
    outside the model's range or that cannot move (OutsideModelRange,
    CannotMove; the rows then empty) or None.
    """
    from hasel_ros.model import charging, ensemble, prediction
    from hasel_ros.model.actuator import PouchStack
    (x_name, x_values), (y_name, y_values) = axes
    points = [PouchStack(_with(actuator, ((x_name, x_values[index % len(x_values)]),
                                          (y_name, y_values[index // len(x_values)]))),
                         units_in_series).model_pouch for index in span]
    keys = list(dict.fromkeys((point.phi(), point.eta) for point in points))
    try:
        for point in points:
            prediction.check_model_range(point.phi(), point.eta * point.tau_ratio)
            charging.check_can_move(point)
            prediction.check_charging(point)
    except (prediction.OutsideModelRange, charging.CannotMove) as error:
        return [], keys, error
    rise, fall = ensemble.transition_times(points)
    rows = []
    for point, t_rise, t_fall in zip(points, rise, fall):
        e_eq = float(point.equilibrium_strain())
        rows.append({x_name: axis_value(point, x_name, units_in_series),
                     y_name: axis_value(point, y_name, units_in_series),
                     'phi': point.phi(), 'tau_ratio': point.tau_ratio,
                     'key': (point.phi(), point.eta), 'e_eq': e_eq, 'tau_i': point.tau_inertial,
                     'stack_stroke_eq': units_in_series * e_eq * point.rest_length,
                     't_rise': None if math.isnan(t_rise) else float(t_rise),
                     't_fall': None if math.isnan(t_fall) else float(t_fall)})
    return rows, keys, None


def _boundaries(keys):
    """Return the regime boundary of each (phi, eta) of ``keys`` (None below zipping); a task."""
    from hasel_ros.model import geometry, prediction
    return [prediction.regime_boundary(phi, eta) if phi > geometry.PHI_ZIPPING_THRESHOLD
            else None for phi, eta in keys]


def plot(rows, x, y, actuator, path):
    """Write a Fig. 5-style map: t_F / tau_i over the grid, the regime boundary, the actuator."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot
    from matplotlib.colors import LogNorm
    import numpy as np

    from hasel_ros.model.actuator import ACTUATOR_SETTINGS

    (x_name, x_spacing, x_values), (y_name, y_spacing, y_values) = x, y
    shape = (len(y_values), len(x_values))
    fall = np.array([math.nan if r['t_fall'] is None else r['t_fall'] / r['tau_i']
                     for r in rows]).reshape(shape)
    ratio = np.array([math.nan if r['regime_boundary'] is None
                      else r['tau_ratio'] / r['regime_boundary'] for r in rows]).reshape(shape)
    figure, axes = pyplot.subplots(figsize=(7.0, 5.5), layout='constrained')
    mesh = axes.pcolormesh(x_values, y_values, fall, shading='nearest', cmap='viridis',
                           norm=LogNorm() if np.nanmax(fall) > 0 else None)
    figure.colorbar(mesh, ax=axes, label='fall time $t_F / \\tau_i$')
    if len(x_values) > 1 and len(y_values) > 1 and np.nanmin(ratio) < 1.0 < np.nanmax(ratio):
        axes.contour(x_values, y_values, ratio, levels=[1.0], colors='white',
                     linewidths=2.0)
        axes.plot([], [], color='white', linewidth=2.0,
                  label='regime boundary (model): inertial | viscous')
    axes.plot(axis_value(actuator, x_name), axis_value(actuator, y_name), marker='*',
              markersize=16, color='red', markeredgecolor='black', linestyle='none',
              label='the actuator')
    axes.set_xscale('log' if x_spacing == 'log' else 'linear')
    axes.set_yscale('log' if y_spacing == 'log' else 'linear')
    units = {name: f' ({b.unit})' if b.unit != '-' else ''
             for name, b in ACTUATOR_SETTINGS.items()}
    labels = {'phi': 'dimensionless voltage $\\phi$', 'tau_ratio': '$\\tau_v / \\tau_i$'}
    axes.set_xlabel(labels.get(x_name, x_name + units.get(x_name, '')))
    axes.set_ylabel(labels.get(y_name, y_name + units.get(y_name, '')))
    axes.set_title(f'model fall time over {x_name} and {y_name}')
    legend = axes.legend(loc='best', framealpha=0.8)
    legend.get_frame().set_facecolor('lightgrey')
    figure.savefig(path, dpi=120)
    pyplot.close(figure)


def _main(argv):
    parser = arguments.parser('Rise and fall times and regime of the model over a grid of '
                              'two parameters (SI units).')
    for flag in ('--x', '--y'):
        parser.add_argument(flag, required=True, metavar='NAME:LOW:HIGH:COUNT[:log|lin]',
                            help='a grid axis: an actuator parameter, phi or tau_ratio')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object instead of CSV')
    parser.add_argument('--output', metavar='FILE', help='write the CSV or JSON here')
    parser.add_argument('--plot', metavar='FILE.png', help='write a Fig. 5-style map')
    executors.add_executor_arguments(parser)
    args = parser.parse_args(argv)
    stack, _ = arguments.load_settings(args)
    actuator = stack.pouch
    x, y = parse_axis(args.x), parse_axis(args.y)
    for path in (args.output, args.plot):
        if path is not None:
            open(path, 'a').close()     # an unwritable output fails before the work
    count = len(x[2]) * len(y[2])
    with executors.executor(args) as pool, executors.progress_bar('sweep', count) as progress:
        rows = sweep(actuator, x[0], x[2], y[0], y[2], stack.units_in_series, executor=pool,
                     progress=progress)
    out = open(args.output, 'w', newline='') if args.output else sys.stdout
    try:
        fields = (x[0], y[0]) + COLUMNS
        if args.json:
            json.dump({'x': x[0], 'y': y[0], 'units': 'SI',
                       'units_in_series': stack.units_in_series,
                       'points': [{k: r[k] for k in fields} for r in rows]}, out)
            out.write('\n')
        else:
            writer = csv.writer(out, lineterminator='\n')
            writer.writerow(fields)
            for row in rows:
                writer.writerow(['' if row[k] is None else row[k] for k in fields])
    finally:
        if out is not sys.stdout:
            out.close()
    if args.plot:
        plot(rows, x, y, actuator, args.plot)
    return 0


def main(argv=None):
    """Entry point of the sweep executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
