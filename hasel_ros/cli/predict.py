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

Outside the model's range (phi up to hasel_ros.prediction.PHI_MAX, damping
up to DAMPING_MAX) it exits with status 2 and says which limit.
"""

import json
import math
import sys

from hasel_ros.cli import arguments
from hasel_ros.prediction import PHI_MAX, predict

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
)


def format_table(result):
    """Return the Prediction as aligned, human-readable lines."""
    lines = []
    for key, label, unit, scale in _ROWS:
        value = getattr(result, key)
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
                             f'must stay <= {PHI_MAX:g}')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    actuator, _ = arguments.load_settings(args)
    if args.voltage is not None and not math.isfinite(args.voltage):
        raise ValueError(f'--voltage must be finite, got {args.voltage!r}')
    result = predict(actuator, args.voltage)
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        print(format_table(result))
    return 0


def main(argv=None):
    """Entry point of the predict executable."""
    return arguments.run(_main, argv)


if __name__ == '__main__':
    sys.exit(main())
