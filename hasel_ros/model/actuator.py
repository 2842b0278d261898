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
Actuator parameters, their validation and the numbers derived from them.

Parameter names are the ones of the interface contract (doc/interface.md),
all in SI units.  The films, shells and oils of the paper's Materials and
Methods are in FILMS, SHELLS and OILS; whole actuators ship as parameter
files in config/ (see hasel_ros.config.paramfile).
"""

from dataclasses import dataclass, fields, MISSING, replace
import functools
import math

import numpy as np

from hasel_ros.model import dynamics, geometry, sensor_chain, terms
from hasel_ros.settings import Setting

TERMS = terms.frozen_terms()
"""The model's terms (hasel_ros.model.terms), the Actuator's fields; closed to registering now."""

ACTUATOR_SETTINGS = {name: term.setting for name, term in TERMS.items()}
"""
The actuator parameters as Settings: unit, meaning, allowed closed range.

Defaults are the Actuator's; NaN where it has none (the value must be given).
From series_resistance on, the model's terms (doc/model.md), each off at 0:
EXTENSIONS, the liquid layer and the MEASUREMENT_CHAIN.
"""

EXTENSIONS = terms.names(*terms.EXTENSION_KINDS)
"""
The model's extensions of the dynamics, off at 0 (doc/model.md): the joint's
values, which PouchStack.model_pouch shares out among its pouches.
"""

MEASUREMENT_CHAIN = terms.names('measurement')
"""
What the stroke sensor does to the stack's stroke, off at 0 (hasel_ros.model.sensor_chain,
doc/model.md): they change what it reports, never the actuator's state.
"""

ELECTRICAL = terms.names('electrical')
"""The extensions of the amplifier's circuit: with any of them the pouch's charge is a state."""

LIQUID_PERMITTIVITY = 2.7
"""
Relative permittivity of the liquid dielectric (silicone and FR3 oils: 2.2-3.2), which
only the unzipped part's capacitance uses (doc/model.md).
"""

REGULATION_BAND = 10.0
"""
V: with a current limit and no series resistance, the amplifier regulates its output
within this band (0.1-0.2 % of a 5-10 kV amplifier's range), as a resistance
REGULATION_BAND / current_limit.
"""


class ParameterError(ValueError):
    """A parameter value is missing, of the wrong type, non-finite or out of range."""


def check_parameter(name, value):
    """
    Return ``value`` as a float if it is valid for parameter ``name``.

    Raises ParameterError naming the parameter, its range and unit and the
    value.  Integers are accepted for floats (6000 for 6000.0); booleans are not.
    """
    try:
        return ACTUATOR_SETTINGS[name].check(name, value)
    except ValueError as error:
        raise ParameterError(str(error)) from None


def _term_fields(cls):
    """Give ``cls`` a float field per term of TERMS, in order; the term's default if it has one."""
    for name, setting in ACTUATOR_SETTINGS.items():
        cls.__annotations__[name] = float
        if not math.isnan(setting.default):
            setattr(cls, name, setting.default)
    return cls


@dataclass(frozen=True)
@_term_fields
class Actuator:
    """
    A Peano-HASEL actuator under a hanging load; SI units, validated on creation.

    Its fields are the terms of hasel_ros.model.terms (ACTUATOR_SETTINGS), in
    their order: width, length, film_thickness, relative_permittivity,
    viscosity and load_mass without a default, then the rest, each at its own.
    """

    __annotations__ = {}

    def __post_init__(self):
        """Validate every field (ParameterError on the first bad one)."""
        for field in fields(self):
            object.__setattr__(self, field.name,
                               check_parameter(field.name, getattr(self, field.name)))

    @classmethod
    def from_mapping(cls, values):
        """
        Build an actuator from a mapping of parameter names to values.

        Keys that are not actuator parameters are ignored (a shared parameter
        file also holds node settings); a missing required key is an error.
        """
        known = {f.name for f in fields(cls)}
        required = [f.name for f in fields(cls) if f.default is MISSING]
        missing = [name for name in required if name not in values]
        if missing:
            raise ParameterError('missing actuator parameter(s): ' + ', '.join(missing))
        return cls(**{k: v for k, v in values.items() if k in known})

    def with_values(self, **changes):
        """Return a validated copy with some parameters changed."""
        return replace(self, **changes)

    def as_dict(self):
        """Return the parameters as a plain dict (SI units)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def rest_length(self):
        """Unzipped rest length l0 along the load, m."""
        return geometry.REST_LENGTH * self.length

    @property
    def tau_inertial(self):
        """Inertial timescale tau_i = sqrt(L / g), s."""
        return math.sqrt(self.length / self.gravity)

    @property
    def tau_viscous(self):
        """Viscous timescale tau_v = mu w L / (M g), s."""
        return self.viscosity * self.width * self.length / (self.load_mass * self.gravity)

    @property
    def tau_ratio(self):
        """Timescale ratio tau_v / tau_i = mu w L^0.5 / (M g^0.5), dimensionless."""
        return self.tau_viscous / self.tau_inertial

    def phi(self, voltage=None):
        """Return the dimensionless voltage Phi^2 eps0 eps_r w / (M g h) (eq. 1).

        ``voltage`` (V) defaults to the amplitude.
        """
        voltage = self.amplitude if voltage is None else voltage
        return (voltage * voltage * dynamics.VACUUM_PERMITTIVITY * self.relative_permittivity
                * self.width / (self.load_mass * self.gravity * self.effective_thickness))

    def voltage_for_phi(self, phi):
        """Inverse of phi(): the voltage magnitude, V, giving dimensionless voltage ``phi``."""
        return math.sqrt(phi * self.load_mass * self.gravity * self.effective_thickness
                         / (dynamics.VACUUM_PERMITTIVITY * self.relative_permittivity
                            * self.width))

    @property
    def effective_thickness(self):
        """
        Film thickness h, m, that the zipped films' force and capacitance act through.

        With a liquid layer d between the zipped films (permittivity
        LIQUID_PERMITTIVITY, in series with the two films): h + d eps_r / (2 eps_liquid).
        """
        return self.film_thickness + (self.liquid_layer * self.relative_permittivity
                                      / (2.0 * LIQUID_PERMITTIVITY))

    def describe_extensions(self):
        """Return the dynamics' terms that are on, in words ('the paper's model': none)."""
        on = [f'{name} {getattr(self, name):g} {ACTUATOR_SETTINGS[name].unit}'
              for name in terms.names(*terms.EXTENSION_KINDS, 'dielectric')
              if getattr(self, name)]
        return 'the model with ' + ', '.join(on) if on else "the paper's model"

    @property
    def charging(self):
        """Whether the charge is a state: a series resistance or a current limit."""
        return self.series_resistance > 0.0 or self.current_limit > 0.0

    @property
    def source_resistance(self):
        """Resistance of the charging, Ohm: series_resistance, else REGULATION_BAND / limit."""
        if self.series_resistance > 0.0 or self.current_limit == 0.0:
            return self.series_resistance
        return REGULATION_BAND / self.current_limit

    @functools.cached_property
    def elastic_ratio(self):
        """
        The mechanical terms' force against the load: (kappa_1, ..., kappa_n), dimensionless.

        kappa_n = a_n L^n / (M g), a_n the coefficient of x^n of the restoring
        force (hasel_ros.model.terms: force_power n; stiffness: n = 1), so that
        the force is M g sum kappa_n (x / L)^n.  What hasel_ros.model.geometry
        takes as ``kappa``; computed once per actuator (the controller's holding_phi
        needs it every sample).
        """
        ratios = [0.0] * terms.RESTORING_POWERS
        for name, power in terms.force_terms():
            ratios[power - 1] += getattr(self, name) * self.length ** power / (
                self.load_mass * self.gravity)
        return tuple(ratios)

    @property
    def zipped_capacitance(self):
        """Capacitance of the fully zipped pouch, F (two films in series over w L / 2)."""
        return (dynamics.VACUUM_PERMITTIVITY * self.relative_permittivity * self.width
                * self.length / (4.0 * self.effective_thickness))

    def settled_voltage(self, voltage=None):
        """
        Return the pouch's voltage, V, once settled under ``voltage`` (default: amplitude).

        The leakage divides it against the series resistance and, with a current
        limit, caps it at current_limit x leakage_resistance.
        """
        voltage = self.amplitude if voltage is None else voltage
        if not self.charging or self.leakage_resistance == 0.0:
            return voltage
        settled = voltage * self.leakage_resistance / (
            self.leakage_resistance + self.source_resistance)
        if self.current_limit > 0.0:
            cap = self.current_limit * self.leakage_resistance
            settled = min(max(settled, -cap), cap)
        return settled

    def equilibrium_strain(self, voltage=None):
        """Equilibrium strain at ``voltage`` (default: amplitude): settled voltage, stiffness."""
        return geometry.equilibrium_strain(self.phi(self.settled_voltage(voltage)),
                                           self.elastic_ratio)

    def holding_phi(self, alpha):
        """
        Return the phi of the amplifier's voltage (phi()) holding the shell at rest at ``alpha``.

        ``alpha`` in rad, a float or a numpy array.  Every static term: the
        load and the stiffness (geometry.elastic_phi), and the leakage, which
        divides the settled voltage against the source resistance
        (settled_voltage); the inverse of equilibrium_strain in phi.
        """
        phi = geometry.elastic_phi(alpha, self.elastic_ratio)
        if self.charging and self.leakage_resistance > 0.0:
            phi = phi * ((self.leakage_resistance + self.source_resistance)
                         / self.leakage_resistance) ** 2
        return phi

    def voltage_for_strain(self, strain):
        """
        Return the amplifier's voltage magnitude, V, whose equilibrium is ``strain``.

        The inverse of equilibrium_strain, with stiffness and leakage; ValueError
        if unreachable.
        """
        voltage = self.voltage_for_phi(geometry.phi_for_strain(strain, self.elastic_ratio))
        if self.charging and self.leakage_resistance > 0.0:
            if self.current_limit > 0.0 and voltage > self.current_limit * self.leakage_resistance:
                raise ValueError(f'strain {strain:g} needs {voltage:.4g} V on the pouch, above '
                                 'what the current limit holds through the leakage')
            voltage *= (self.leakage_resistance + self.source_resistance) / self.leakage_resistance
        return voltage

    def coefficients(self, voltage):
        """Rate constants of the equation of motion under ``voltage`` (V, either sign)."""
        return dynamics.Coefficients(
            gravity=self.gravity / self.length,
            electrostatic=self.gravity / self.length * self.phi(voltage) / 4.0,
            viscous=24.0 * self.eta * self.viscosity * self.width / self.load_mass)


def stack_scaled(value, power, units):
    """Return the model pouch's value of a joint's ``value``: stack power ``power``, ``units``."""
    return value * units ** power if power >= 0 else value / units ** -power


UNITS_IN_SERIES = Setting(1, '', 'identical pouches stacked under one load', low=1, high=100)
"""Pouches of one joint (a stack); one rule for the nodes, the backends and the tools."""

STACK_REST_LENGTH = Setting(0.0, 'm', 'measured rest length l0 of the stack (0 = from the '
                            'parameters)', low=0.0, high=10.0)
"""A stack's measured rest length, which the strain divides by (0: units x the pouch's l0)."""


@dataclass(frozen=True)
class PouchStack:
    """
    ``units_in_series`` identical pouches (each ``pouch``) under one load: one joint.

    The plant's rule: every pouch moves as the model's one pouch does, so the
    stack's stroke is ``units_in_series`` times the pouch's and its strain is
    the stack's stroke over its rest length, ``measured_rest_length`` if given
    (m; 0: ``units_in_series`` times the pouch's l0, where the strain equals
    the pouch's).  Times, e_eq and the regime are the pouch's.
    """

    pouch: Actuator
    units_in_series: int = 1
    measured_rest_length: float = 0.0

    def __post_init__(self):
        """Validate the counts (ParameterError)."""
        for name, setting, value in (
                ('units_in_series', UNITS_IN_SERIES, self.units_in_series),
                ('rest_length', STACK_REST_LENGTH, self.measured_rest_length)):
            try:
                checked = setting.check(name, value)
            except ValueError as error:
                raise ParameterError(str(error)) from None
            object.__setattr__(self, 'measured_rest_length' if name == 'rest_length' else name,
                               checked)

    @classmethod
    def from_mapping(cls, values):
        """
        Build the stack from a parameter file's names and values (nodes and tools alike).

        The pouch from the actuator parameters; ``units_in_series`` (default 1)
        and ``rest_length`` (m, default 0 = from the pouch) from the file.
        """
        return cls(Actuator.from_mapping(values), values.get('units_in_series', 1),
                   values.get('rest_length', 0.0))

    @property
    def rest_length(self):
        """Rest length of the stack along the load, m."""
        return self.measured_rest_length or self.units_in_series * self.pouch.rest_length

    def stroke(self, pouch_stroke):
        """Return the stack's stroke, m, for one pouch's ``pouch_stroke`` (m; arrays too)."""
        return self.units_in_series * pouch_stroke

    def strain(self, pouch_stroke):
        """Return the stack's strain for one pouch's ``pouch_stroke`` (m; arrays too)."""
        return self.stroke(pouch_stroke) / self.rest_length

    @property
    def model_pouch(self):
        """
        The one pouch the model simulates, every pouch of the stack moving as it does.

        The pouches are in series mechanically and in parallel electrically: each
        carries the load and the whole restoring force, stiffness x the stack's
        stroke = (units x stiffness) x its own, and takes 1/units of the
        amplifier's current, through units x series_resistance, with
        current_limit / units and units x leakage_resistance: each term times
        units ** its stack_power (hasel_ros.model.terms).  For one pouch, the
        pouch itself.
        """
        units = self.units_in_series
        pouch = self.pouch
        if units == 1 or not any(getattr(pouch, name) for name in EXTENSIONS):
            return pouch
        return pouch.with_values(**{name: stack_scaled(getattr(pouch, name), term.stack_power,
                                                       units)
                                    for name, term in TERMS.items() if term.stack_power})

    def reported_stroke(self, times, pouch_strokes):
        """
        Return the stack's stroke as its sensor reports it, m, at ``times`` (s).

        ``pouch_strokes``: one pouch's (m; one history per row too), through the
        pouch's MEASUREMENT_CHAIN (hasel_ros.model.sensor_chain).
        """
        return sensor_chain.reported(sensor_chain.ChainTerms.of(self.pouch), times,
                                     self.stroke(np.asarray(pouch_strokes, dtype=float)))

    def describe(self):
        """Return 'one pouch' or 'a stack of N pouches', for the tools' output."""
        count = self.units_in_series
        return 'one pouch' if count == 1 else f'a stack of {count} pouches'


FILMS = {
    'L0WS': {'film_thickness': 20.3e-6, 'relative_permittivity': 3.5},
    'Mylar850H': {'film_thickness': 12.0e-6, 'relative_permittivity': 3.7},
}
"""The paper's shell films (Materials and Methods)."""

SHELLS = {
    '12x4cm': {'width': 0.12, 'length': 0.04},
    '6x2cm': {'width': 0.06, 'length': 0.02},
    '6x1.5cm': {'width': 0.06, 'length': 0.015},
}
"""The paper's shell geometries w x L (Materials and Methods)."""

OILS = {
    '4.6mPas': {'viscosity': 4.6e-3},
    '0.96Pas': {'viscosity': 0.96},
    '9.5Pas': {'viscosity': 9.5},
}
"""The silicone oils named in the paper: the range's two ends and the Fig. 3 oil."""


def compose(film, shell, oil, load_mass, amplitude=6000.0):
    """Build an actuator from the names of a film, a shell and an oil of the paper."""
    values = {'load_mass': load_mass, 'amplitude': amplitude}
    for table, key in ((FILMS, film), (SHELLS, shell), (OILS, oil)):
        if key not in table:
            raise ParameterError(f'unknown {key!r}; choose one of {", ".join(table)}')
        values.update(table[key])
    return Actuator(**values)
