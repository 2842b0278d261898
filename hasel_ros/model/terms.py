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
The model's terms, each declared once: one Term per actuator parameter.

A Term holds its Setting (default, unit, meaning, range), its kind (what
part of the model it belongs to: KINDS), how a stack of N pouches shares it
out to the one pouch the model simulates (``stack_power``: the model pouch's
value is N ** stack_power times the joint's), whether changing it rebuilds
the plant's self-sensing, and how identify fits it (a Fit).  A mechanical
term with a ``force_power`` n adds value * x ** n to the restoring force
(N, x the stack's stroke in m) that the compiled kernels take through one
generalized force (hasel_ros.model.kernels.generalized_force); its stack
power is n.

The actuator (hasel_ros.model.actuator.Actuator: one field per term),
identification, sweep, the identify tool's units and the plant's reset set
read TERMS.  register() adds a term; it must run before
hasel_ros.model.actuator is imported, which freezes the registry.
"""

from dataclasses import dataclass, field
import math

from hasel_ros.settings import Setting

KINDS = ('geometry', 'film', 'liquid', 'load', 'drive', 'mechanical', 'electrical',
         'dielectric', 'measurement')
"""
What a term is part of: the shell's geometry, its film, the liquid, the load,
the drive; then the model's terms, each off at 0 (doc/model.md): a mechanical
force on the stroke, the amplifier's circuit, the liquid's layer between the
zipped films, and the stroke sensor's measurement chain.
"""

EXTENSION_KINDS = ('mechanical', 'electrical')
"""The kinds of the dynamics' extensions, which PouchStack.model_pouch shares out."""

RESTORING_POWERS = 3
"""Highest power of the stroke a mechanical term's force may have (the kernels' slots)."""


class TermError(ValueError):
    """A term record that cannot be registered (why, in the message)."""


@dataclass(frozen=True)
class Fit:
    """How identify fits a term (hasel_ros.analysis.identification)."""

    scale: str = 'log'
    """'log' (positive, fitted in log space) or 'linear' (either sign, shares of the range)."""

    bounds: tuple = None
    """The fit's (low, high), SI units, of a term off at 0 (None: the setting's range)."""

    axis: str = 'own'
    """
    The start grid's axis: 'strain' or 'time' (the grids over the strain and
    the time scale), 'own' (a grid over this term alone), 'offset' (steps of
    the stroke range).
    """

    start: tuple = None
    """
    (rule, share) of a term off at 0: where its fit starts
    (identification.START_RULES); None: from its given value.
    """

    group: str = ''
    """Its group in identification.SEPARATING: what it is degenerate with, what separates it."""

    dependence: dict = None
    """
    Exponents of the model's invariants in this parameter (log-log), for the
    rank test of a set of fitted names; None: not part of that test.  A
    mechanical force term's own invariant (value / load_mass) is implied.
    """


@dataclass(frozen=True)
class Term:
    """One actuator parameter of the model: declared here, read by every layer that needs it."""

    name: str
    setting: Setting
    kind: str
    stack_power: int = 0
    force_power: int = None
    sensing: bool = False
    fit: Fit = None
    """None: not fitted (geometry, gravity, amplitude)."""

    doc: str = field(default='', compare=False)
    """Where the term's physics is written down (a doc/ file)."""

    def __post_init__(self):
        """Check the record's own consistency (TermError)."""
        if self.kind not in KINDS:
            raise TermError(f'term {self.name}: kind {self.kind!r} is not one of {KINDS}')
        if self.force_power is not None:
            if self.kind != 'mechanical' or not 1 <= self.force_power <= RESTORING_POWERS:
                raise TermError(f'term {self.name}: a force power needs a mechanical term '
                                f'and 1 <= power <= {RESTORING_POWERS}')
            object.__setattr__(self, 'stack_power', self.force_power)
        if self.kind in (*EXTENSION_KINDS, 'dielectric', 'measurement') and \
                self.setting.default != 0.0:
            raise TermError(f'term {self.name}: a model term is off at 0, its default')


def _setting(unit, meaning, low, high, default=0.0):
    """Return the Setting of a term (default 0: off)."""
    return Setting(default, unit, meaning, low=low, high=high)


_NAN = math.nan
_CHAIN_BOUNDS = (1e-4, 10.0)
_STRAIN = {'eps_r / M': 1}

TERMS = {term.name: term for term in (
    Term('width', _setting('m', 'shell width w', 1e-3, 1.0, _NAN), 'geometry', sensing=True),
    Term('length', _setting('m', 'shell length L', 1e-3, 1.0, _NAN), 'geometry', sensing=True),
    Term('film_thickness', _setting('m', 'shell film thickness h', 1e-6, 1e-3, _NAN), 'film',
         sensing=True),
    Term('relative_permittivity', _setting('-', 'film relative permittivity eps_r', 1.0, 100.0,
                                           _NAN), 'film', sensing=True,
         fit=Fit(axis='strain', group='static', dependence=_STRAIN)),
    Term('viscosity', _setting('Pa s', 'dynamic viscosity mu of the liquid dielectric', 1e-5,
                               1e3, _NAN), 'liquid',
         fit=Fit(axis='time', group='timescale', dependence={'eta mu / M': 1})),
    Term('load_mass', _setting('kg', 'suspended load mass M', 1e-3, 100.0, _NAN), 'load',
         fit=Fit(axis='strain', group='static', dependence={'eps_r / M': -1,
                                                            'eta mu / M': -1})),
    Term('eta', _setting('-', 'fitting factor eta of the viscous dissipation (eq. 8)', 1e-3,
                         1e3, 2.85), 'liquid',
         fit=Fit(axis='time', group='timescale', dependence={'eta mu / M': 1})),
    Term('gravity', _setting('m/s^2', 'gravitational acceleration g', 0.1, 100.0, 9.81), 'load'),
    Term('amplitude', _setting('V', 'drive voltage amplitude Phi', 1.0, 5e4, 6000.0), 'drive'),
    Term('series_resistance', _setting(
        'Ohm', "resistance R between the amplifier and the actuator, the amplifier's output "
        'resistance included (0 = an ideal voltage source)', 0.0, 1e12), 'electrical',
        stack_power=1, sensing=True,
        fit=Fit(bounds=(1e3, 1e12), start=('charging resistance', 0.3), group='charging',
                dependence={'series_resistance': 1})),
    Term('current_limit', _setting('A', "the amplifier's current limit (0 = none)", 0.0, 1.0),
         'electrical', stack_power=-1, sensing=True,
         fit=Fit(bounds=(1e-8, 1.0), start=('charging current', 0.3), group='charging',
                 dependence={'current_limit': 1})),
    Term('stiffness', _setting('N/m', 'linear restoring force on the stroke, rest at zero '
                               'stroke: shell, frame, tendon or bias spring (0 = none)', 0.0,
                               1e6), 'mechanical', force_power=1,
         fit=Fit(bounds=(1e-3, 1e6), start=('load', 0.2), group='elastic')),
    Term('leakage_resistance', _setting('Ohm', "the actuator's leakage resistance across its "
                                        'terminals (0 = none)', 0.0, 1e16), 'electrical',
         stack_power=1, sensing=True,
         fit=Fit(bounds=(1e5, 1e16), start=('retention', 30.0), group='leakage',
                 dependence={'leakage_resistance': 1})),
    Term('liquid_layer', _setting('m', 'thickness of the liquid dielectric left between the '
                                  'zipped films, in series with them (0 = none)', 0.0, 1e-3),
         'dielectric', fit=Fit(bounds=(1e-8, 1e-3), axis='strain', start=('film', 1.0),
                               group='static')),
    Term('sensor_window', _setting('s', 'length of the moving average over which the stroke '
                                   'sensor reports the stroke (0 = none)', 0.0, 10.0),
         'measurement', fit=Fit(bounds=_CHAIN_BOUNDS, start=('rise', 1.0), group='chain')),
    Term('sensor_time_constant', _setting('s', "time constant of the stroke sensor's "
                                          'first-order lag (0 = none)', 0.0, 10.0),
         'measurement', fit=Fit(bounds=_CHAIN_BOUNDS, start=('rise', 0.2), group='chain')),
    Term('sensor_delay', _setting('s', "the stroke sensor's delay (0 = none)", 0.0, 10.0),
         'measurement', fit=Fit(bounds=(1e-5, 10.0), start=('rise', 0.05), group='chain')),
    Term('stroke_offset', _setting('m', 'constant the stroke sensor adds to the stack stroke '
                                   '(0 = none)', -1.0, 1.0), 'measurement',
         fit=Fit(scale='linear', axis='offset', group='offset')),
)}
"""Every term of the model, in the Actuator's field order: name -> Term."""

_frozen = []


def register(term):
    """
    Add ``term`` (a Term) to TERMS: a new actuator parameter, everywhere at once.

    TermError if its name is taken, if the actuator module already read the
    registry (register before importing hasel_ros.model.actuator), or if it
    has no default (a required parameter would break every parameter file).
    """
    if _frozen:
        raise TermError(f'term {term.name}: register terms before hasel_ros.model.actuator '
                        'is imported (the Actuator has its fields then)')
    if term.name in TERMS:
        raise TermError(f'term {term.name} is already registered')
    if math.isnan(term.setting.default):
        raise TermError(f'term {term.name}: a registered term needs a default')
    TERMS[term.name] = term


def frozen_terms():
    """Return TERMS, from now on closed to register(): what the Actuator is built from."""
    _frozen.append(True)
    return TERMS


def names(*kinds):
    """Return the names of the terms of ``kinds`` (KINDS), in their order."""
    return tuple(name for name, term in TERMS.items() if term.kind in kinds)


def force_terms():
    """Return the mechanical terms with a force on the stroke: (name, force power) pairs."""
    return tuple((name, term.force_power) for name, term in TERMS.items()
                 if term.force_power is not None)


def fitted():
    """Return the names identify can fit by least squares, in their order."""
    return tuple(name for name, term in TERMS.items() if term.fit is not None)


def sensing_names():
    """Return the names whose change rebuilds the plant's self-sensing."""
    return frozenset(name for name, term in TERMS.items() if term.sensing)
