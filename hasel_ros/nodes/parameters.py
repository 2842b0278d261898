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
Declared, validated ROS 2 parameters for the nodes.

Each parameter is a Spec: default, description, unit and range.  Values are
checked by the node's on-set callback before rclpy stores them, so a bad
value is refused with a reason and the old value stays; an integer given for
a float parameter (6000 for 6000.0) is accepted and stored as a float.
"""

from dataclasses import dataclass
import math

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from hasel_ros.actuator import PARAMETER_BOUNDS, ParameterError


@dataclass(frozen=True)
class Spec:
    """One node parameter; its type is the type of ``default``."""

    name: str
    default: object
    description: str
    unit: str = ''
    low: float = None
    high: float = None
    choices: tuple = ()
    read_only: bool = False

    def check(self, value):
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        kind = type(self.default)
        wanted = {float: 'a number', int: 'a whole number', bool: 'true or false',
                  str: 'a string'}[kind]
        if self.low is not None:
            wanted += f' in [{self.low:g}, {self.high:g}]'
        if self.unit:
            wanted += f' {self.unit}'
        if self.choices:
            wanted = 'one of ' + ', '.join(self.choices)
        ok = not isinstance(value, bool) if kind in (float, int) else True
        if kind is float:
            ok = ok and isinstance(value, (int, float)) and math.isfinite(value)
        else:
            ok = ok and isinstance(value, kind)
        if ok and self.low is not None:
            ok = self.low <= value <= self.high
        if ok and self.choices:
            ok = value in self.choices
        if not ok:
            raise ParameterError(f'{self.name} ({self.description}) must be {wanted}, '
                                 f'got {value!r}')
        return kind(value)

    def descriptor(self):
        """Return the ParameterDescriptor that rclpy and `ros2 param describe` show."""
        text = self.description + (f' [{self.unit}]' if self.unit else '')
        descriptor = ParameterDescriptor(description=text, read_only=self.read_only)
        if isinstance(self.default, float):
            # Typed by our own check, so that integers are accepted for floats.
            descriptor.dynamic_typing = True
            descriptor.additional_constraints = 'finite'
            if self.low is not None:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif isinstance(self.default, int) and not isinstance(self.default, bool):
            descriptor.type = ParameterType.PARAMETER_INTEGER
            if self.low is not None:
                descriptor.integer_range = [IntegerRange(
                    from_value=int(self.low), to_value=int(self.high), step=1)]
        if self.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(self.choices)
        return descriptor


FIG3_VISCOUS = {'width': 0.12, 'length': 0.04, 'film_thickness': 20.3e-6,
                'relative_permittivity': 3.5, 'viscosity': 0.96, 'load_mass': 0.6,
                'eta': 2.85, 'gravity': 9.81, 'amplitude': 6000.0}
"""Defaults of the actuator parameters: the paper's Fig. 3 viscous actuator."""


def actuator_specs(names):
    """Specs of the named actuator parameters (DESIGN.md), with the Fig. 3 defaults."""
    specs = []
    for name in names:
        bounds = PARAMETER_BOUNDS[name]
        specs.append(Spec(name, FIG3_VISCOUS[name], bounds.description, bounds.unit,
                          bounds.low, bounds.high))
    return specs


JOINT_NAME = Spec('joint_name', 'hasel', 'name of the actuator in joint_states')
UNITS_IN_SERIES = Spec('units_in_series', 1, 'identical pouches stacked under one load',
                       low=1, high=100)


class NodeParameters:
    """Declares a node's parameters and keeps their validated values."""

    def __init__(self, node, specs, on_change=None, validate=None):
        """
        Declare ``specs`` on ``node``.

        ``validate(values)`` may raise ParameterError to refuse a combination;
        ``on_change(names)`` is called after accepted changes, with the new
        values already in ``self.values``.  A bad value in a parameter file
        makes the declaration raise, so the node does not start on it.
        """
        self._node = node
        self._specs = {spec.name: spec for spec in specs}
        self._validate = validate
        self.values = {}
        node.add_pre_set_parameters_callback(self._store_floats_as_floats)
        node.add_on_set_parameters_callback(self._check)
        for spec in specs:
            value = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value
            self.values[spec.name] = spec.check(value)
        if validate is not None:
            validate(dict(self.values))
        self._on_change = on_change
        node.add_post_set_parameters_callback(self._apply)

    def _store_floats_as_floats(self, parameters):
        converted = []
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if (spec is not None and isinstance(spec.default, float)
                    and parameter.type_ == Parameter.Type.INTEGER):
                parameter = Parameter(parameter.name, Parameter.Type.DOUBLE,
                                      float(parameter.value))
            converted.append(parameter)
        return converted

    def _check(self, parameters):
        candidate = dict(self.values)
        try:
            for parameter in parameters:
                spec = self._specs.get(parameter.name)
                if spec is not None:
                    candidate[parameter.name] = spec.check(parameter.value)
            if self._validate is not None and len(candidate) == len(self._specs):
                self._validate(candidate)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters):
        changed = []
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is not None:
                self.values[parameter.name] = spec.check(parameter.value)
                changed.append(parameter.name)
        if changed and self._on_change is not None:
            self._on_change(changed)
