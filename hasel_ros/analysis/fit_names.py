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
What identify can fit: the fittable names, read off the model's terms, and which sets it refuses.

The names and their fit (log or linear, bounds, stack scaling) come from the
terms' Fit records (hasel_ros.model.terms); check_fit_names refuses sets the
model cannot tell apart (the rank of their dependence on the model's
invariants), and separating_recording names the recording that would
separate a pair the fit could not (SEPARATING, by the terms' groups).
"""

import numpy as np

from hasel_ros.model import terms
from hasel_ros.model.actuator import ACTUATOR_SETTINGS, TERMS

LINEAR = tuple(name for name in terms.fitted() if TERMS[name].fit.scale == 'linear')
"""Fitted parameters that take either sign: fitted linearly, in shares of the stroke range."""

CONTINUOUS = terms.fitted()
"""
Actuator parameters that can be fitted by least squares (their terms have a
Fit, hasel_ros.model.terms): positive ones in log space, LINEAR ones linearly.
"""

EXTENSION_BOUNDS = {name: TERMS[name].fit.bounds for name in CONTINUOUS
                    if TERMS[name].fit.bounds is not None}
"""
The fit's range of each model term that is off at 0 (SI units, the joint's):
their settings allow 0, which log space cannot take; a fit of one starts it within.
"""

STACK_SCALED = {name: term.stack_power for name, term in TERMS.items() if term.stack_power}
"""
Terms that PouchStack.model_pouch scales by units_in_series (to this power):
the fit's bound applies to the model pouch's value.
"""

CORRELATION_LIMIT = 0.99
"""|correlation| of two fitted parameters above which the recording cannot tell them apart."""

FITTABLE = CONTINUOUS + ('units_in_series',)
"""Everything --fit accepts."""

STATIC = tuple(name for name in CONTINUOUS if TERMS[name].fit.axis == 'strain')

TIMESCALE = tuple(name for name in CONTINUOUS if TERMS[name].fit.axis == 'time')

SEPARATING = (
    (('static',), ('elastic',), 'a pulse train over the static curve (steps to several '
     'voltages, each held to its plateau)'),
    (('static', 'elastic'), ('offset',), 'a recording that starts at rest before '
     'the first voltage-on'),
    (('timescale',), ('charging', 'chain'),
     'steps to several voltages (the viscous times scale with the voltage; the charging '
     "and the sensor's do not)"),
    (('chain',), ('chain',), 'a step sampled at 1 kHz or faster over its first 100 ms (the dead '
     "time, the lag's exponential and the average's ramp differ there)"),
    (('leakage',), None, 'a long hold at one voltage (the leakage drifts '
     'over its R C time)'),
    (('charging',), ('charging',),
     'steps to several voltages (the current limit acts only on large ones)'),
)
"""
For pairs of fitted names, one of each side's groups (the terms' Fit.group;
None: any): the recording that would separate them.
"""

OTHER_RECORDING = ('a recording that moves the two differently: other voltages, holds or '
                   'sample rates')
"""What separates a pair that SEPARATING does not name."""

DEFAULT_FIT = ('viscosity', 'relative_permittivity')
"""The time scale and the strain: what a recording identifies best."""


def _dependence(name):
    """
    Return the exponents of the model's invariants in continuous ``name`` (log-log), or None.

    The terms' Fit.dependence; a mechanical force term acts through its
    value / load_mass, so load_mass enters every such invariant too.
    """
    term = TERMS[name]
    row = dict(term.fit.dependence or {})
    if term.force_power is not None:
        row[name] = 1
    if name == 'load_mass':
        row.update({force: -1 for force, _ in terms.force_terms()})
    return row or None


def separating_recording(pair):
    """Return the recording that would tell the two names of ``pair`` apart, in words."""
    a, b = (TERMS[name].fit.group if name in TERMS else name for name in pair)
    for first, second, text in SEPARATING:
        if (a in first and (second is None or b in second)) or \
                (b in first and (second is None or a in second)):
            return text
    return OTHER_RECORDING


class IdentificationError(ValueError):
    """A recording or a choice of parameters that cannot be fitted (why, in the message)."""


def check_fit_names(names, actuator=None):
    """
    Return ``names`` as a tuple if they can be fitted together; else IdentificationError.

    Refused: names that are not parameters of the model, fixed ones, repeats,
    and sets the model cannot tell apart (it sees eps_r / M and eta mu / M,
    and stiffness / M where ``actuator`` has a stiffness or it is fitted).
    """
    names = tuple(names)
    if not names:
        raise IdentificationError('--fit needs at least one parameter; choose from '
                                  + ', '.join(FITTABLE))
    for name in names:
        if name not in FITTABLE:
            kind = ('is fixed in the fit (geometry, gravity, amplitude)'
                    if name in ACTUATOR_SETTINGS else 'is not a parameter of the model')
            raise IdentificationError(f'--fit {name}: {kind}; choose from '
                                      + ', '.join(FITTABLE))
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise IdentificationError('--fit names ' + ', '.join(repeated) + ' more than once')
    continuous = [name for name in names if name in CONTINUOUS and _dependence(name) is not None]
    rows = [_dependence(name) for name in continuous]
    # a force term that is off and not fitted: load_mass does not act through it
    columns = sorted({key for row in rows for key in row
                      if not (key in dict(terms.force_terms()) and key not in names
                              and not (actuator is not None and getattr(actuator, key) > 0.0))})
    matrix = np.array([[row.get(key, 0) for key in columns] for row in rows],
                      dtype=float).reshape(len(rows), len(columns))
    if 'liquid_layer' in names and 'relative_permittivity' in names:
        raise IdentificationError(
            'cannot fit relative_permittivity and liquid_layer together: the zipped films '
            'pull with eps_r / (h + d eps_r / (2 eps_liquid)) only, so their fits are not '
            "unique; fix relative_permittivity at the film's value and fit liquid_layer")
    if np.linalg.matrix_rank(matrix) < len(continuous):
        raise IdentificationError(
            'cannot fit ' + ', '.join(continuous) + ' together: the model depends on them '
            'only through eps_r / load_mass and eta * viscosity / load_mass, so their fits '
            'are not unique; fit at most one of viscosity and eta, and load_mass with at '
            'most one other of them')
    return names
