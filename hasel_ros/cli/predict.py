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
predict: the model's numbers for one actuator, no ROS needed.

    predict --preset fig3_viscous [--voltage 5000] [--json]

Outside the model's range (phi up to hasel_ros.model.prediction.PHI_MAX, damping
up to DAMPING_MAX) it exits with status 2 and says which limit.
"""

import json
import math
import sys

from hasel_ros.cli import arguments

_ROWS = (
    ('phi', 'dimensionless voltage phi', '', 1.0),
    ('tau_i', 'inertial timescale tau_i', 'ms', 1e3),
    ('tau_v', 'viscous timescale tau_v', 'ms', 1e3),
    ('tau_ratio', 'tau_v / tau_i', '', 1.0),
    ('regime_boundary', 'regime boundary (tau_v / tau_i)', '', 1.0),
    ('regime', 'regime', '', None),
    ('e_eq', 'equilibrium strain e_eq', '%', 1e2),
    ('t_rise', 'rise time t_R', 'ms', 1e3),
    ('t_fall', 'fall time t_F', 'ms', 1e3),
    ('units_in_series', 'pouches in series', '', None),
    ('rest_length', 'rest length l0, per stack', 'mm', 1e3),
    ('stroke_eq', 'equilibrium stroke, per stack', 'mm', 1e3),
)
"""
Key, label, unit and scale (None: printed as it is) of each line.  e_eq and
the times are each pouch's, and the stack's too unless a measured
rest_length differs from the pouches' (hasel_ros.model.actuator.PouchStack).
"""


def prediction_of(stack, voltage=None):
    """Return the ``--json`` object: predict()'s numbers, with the stack's length and stroke."""
    from hasel_ros.model.prediction import predict
    result = predict(stack.model_pouch, voltage, stack.rest_length).as_dict()
    result.update(units_in_series=stack.units_in_series, rest_length=stack.rest_length,
                  stroke_eq=stack.stroke(result['e_eq'] * stack.pouch.rest_length))
    return result


def format_table(result):
    """Return prediction_of()'s object as aligned, human-readable lines."""
    lines = []
    for key, label, unit, scale in _ROWS:
        value = result[key]
        if value is None:
            text = 'n/a'
        elif scale is None:
            text = str(value)
        else:
            text = f'{value * scale:.4g} {unit}'.rstrip()
        lines.append(f'  {label:<34} {text}')
    return '\n'.join(lines)


def _main(argv):
    parser = arguments.parser('Model predictions for a Peano-HASEL actuator (SI units).')
    parser.add_argument('--voltage', type=float, metavar='V',
                        help='applied voltage, V (default: the amplitude parameter); phi '
                             "must stay within the model's range (prediction.PHI_MAX)")
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    stack, _ = arguments.load_settings(args)
    if args.voltage is not None and not math.isfinite(args.voltage):
        raise ValueError(f'--voltage must be finite, got {args.voltage!r}')
    result = prediction_of(stack, args.voltage)
    if args.json:
        print(json.dumps(result))
    else:
        print(format_table(result))
    return 0


def main(argv=None):
    """Entry point of the predict executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
