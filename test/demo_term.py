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
Two model terms added through the public registry alone, then what every layer makes of them.

    python test/demo_term.py      (prints a JSON object; test/test_terms.py runs it)

In a fresh interpreter: hasel_ros.model.terms.register() of a linear
``bias_spring`` (N/m) and a cubic ``hardening`` spring (N/m^3) before
anything else of hasel_ros is imported, then the actuator's settings,
identify's parameter table and units, sweep, the plant's reset set, and
simulations and a fit with them.  No file of hasel_ros is changed.
"""

import json
import math
import sys

import numpy as np

from hasel_ros.model import terms
from hasel_ros.settings import Setting

BIAS = terms.Term(
    'bias_spring', Setting(0.0, 'N/m', 'a bias spring on the stroke (0 = none)', low=0.0,
                           high=1e6),
    'mechanical', force_power=1, sensing=True,
    fit=terms.Fit(bounds=(1e-3, 1e6), start=('load', 0.2), group='elastic'))
"""A second linear spring, which the model must treat as the stiffness; sensing, for the plant."""

HARDENING = terms.Term(
    'hardening', Setting(0.0, 'N/m^3', 'a hardening spring a x^3 on the stroke (0 = none)',
                         low=0.0, high=1e15),
    'mechanical', force_power=3,
    fit=terms.Fit(bounds=(1.0, 1e15), start=('load', 0.2), group='elastic'))
"""A cubic spring: a force the built-in terms do not have."""

for _term in (BIAS, HARDENING):
    terms.register(_term)


def _late_register():
    """Return the message of registering once the actuator has its fields, or None."""
    try:
        terms.register(terms.Term('too_late', Setting(0.0, 'N/m', 'x', low=0.0, high=1.0),
                                  'mechanical', force_power=1))
    except terms.TermError as error:
        return str(error)
    return None


def _settled_stroke(actuator, volts=6000.0):
    """Return the stroke (m) after 8 s at ``volts`` (V) from rest: settled."""
    from hasel_ros.model.simulator import simulate
    times = np.linspace(0.0, 8.0, 801)
    return float(simulate(actuator, times, np.full(times.size, volts)).stroke[-1])


def _stack_strokes(pouch, units, times, volts):
    """Return the stroke (m) of a stack of ``units`` ``pouch`` es under ``volts`` at ``times``."""
    from hasel_ros.model.actuator import PouchStack
    from hasel_ros.model.simulator import simulate
    stack = PouchStack(pouch, units)
    return stack.stroke(simulate(stack.model_pouch, times, volts).stroke)


def _physics(fig3):
    """Return the trajectories: the bias spring as the stiffness, the cubic spring's balance."""
    times = np.arange(1001) * 2e-3
    volts = np.where((times >= 0.1) & (times < 1.1), 6000.0, 0.0)
    spring = {units: float(np.max(np.abs(
        _stack_strokes(fig3.with_values(bias_spring=300.0), units, times, volts)
        - _stack_strokes(fig3.with_values(stiffness=300.0), units, times, volts))))
        for units in (1, 3)}
    hard = fig3.with_values(hardening=2e9)
    settled = _settled_stroke(hard)
    # a linear spring with the cubic's force at that stroke must settle there too
    linear = _settled_stroke(fig3.with_values(stiffness=2e9 * settled ** 2))
    return {'bias_vs_stiffness': spring, 'free_stroke': _settled_stroke(fig3),
            'hardening_stroke': settled, 'equivalent_linear_stroke': linear,
            'hardening_equilibrium': hard.equilibrium_strain() * hard.rest_length}


def _fit(fig3):
    """Fit ``hardening`` to a recording made with it, from a start 5x off."""
    from hasel_ros.analysis import identification
    from hasel_ros.model.simulator import simulate
    times = np.arange(1501) * 2e-3
    volts = np.where((times >= 0.1) & (times < 1.6), 6000.0, 0.0)
    truth = fig3.with_values(hardening=2e9)
    strokes = simulate(truth, times, volts).stroke
    result = identification.identify(fig3.with_values(hardening=4e8), times, volts, strokes,
                                      fit=('hardening',))
    return {'fitted': result.fitted['hardening'], 'rms': result.rms_residual}


def main():
    """Print what each layer makes of the registered terms, as JSON."""
    from hasel_ros.analysis import identification
    from hasel_ros.cli import identify as identify_cli
    from hasel_ros.cli import sweep
    from hasel_ros.config.paramfile import load_parameters, preset_path
    from hasel_ros.model.actuator import Actuator, ACTUATOR_SETTINGS, EXTENSIONS, PouchStack
    from hasel_ros.nodes import plant

    fig3 = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
    stack = PouchStack(fig3.with_values(bias_spring=100.0, hardening=1e9), 3)
    name, _, values = sweep.parse_axis('hardening:1e8:1e10:3:log')
    rows = sweep.sweep(fig3, 'hardening', values, 'viscosity', [0.96], units_in_series=1)
    result = {
        'settings': {n: ACTUATOR_SETTINGS[n].unit for n in ('bias_spring', 'hardening')},
        'extensions': [n for n in EXTENSIONS if n in ('bias_spring', 'hardening')],
        'model_pouch': [stack.model_pouch.bias_spring, stack.model_pouch.hardening],
        'fittable': [n for n in identification.FITTABLE if n in ('bias_spring', 'hardening')],
        'units': {n: identify_cli.UNITS[n] for n in ('bias_spring', 'hardening')},
        'axis': name, 'sweep_e_eq': [row['e_eq'] for row in rows],
        'sweep_values': [row['hardening'] for row in rows],
        'stack_axis': sweep.axis_value(stack.model_pouch, 'hardening', 3),
        'reset': sorted(n for n in ('bias_spring', 'hardening') if n in plant.SENSING_CHANGES),
        'late_register': _late_register(),
        'described': fig3.with_values(hardening=1e9).describe_extensions(),
    }
    result.update(_physics(fig3))
    result.update(_fit(fig3))
    json.dump(result, sys.stdout, default=lambda v: None if math.isnan(v) else v)


if __name__ == '__main__':
    main()
