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

Each parameter is a Spec: a name and a hasel_ros.settings.Setting (default,
unit, meaning, allowed values), the same rule book as the core's.  Values are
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
from hasel_ros.settings import Setting


@dataclass(frozen=True)
class Spec:
    """One node parameter: its name, its Setting, and whether it is read-only."""

    name: str
    setting: Setting
    read_only: bool = False

    @property
    def default(self):
        """The default value (its type is the parameter's)."""
        return self.setting.default

    def check(self, value):
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        if value is None and self.default == ():
            return ()
        try:
            return self.setting.check(self.name, value)
        except ValueError as error:
            raise ParameterError(str(error))

    def declare(self, node):
        """Declare the parameter on ``node``; return its value (default or override)."""
        if self.default == ():
            return node.declare_parameter(self.name, Parameter.Type.DOUBLE_ARRAY,
                                          self.descriptor()).value
        default = list(self.default) if isinstance(self.default, tuple) else self.default
        return node.declare_parameter(self.name, default, self.descriptor()).value

    def descriptor(self):
        """Return the ParameterDescriptor that rclpy and `ros2 param describe` show."""
        setting = self.setting
        unit = setting.unit if setting.unit not in ('', '-') else ''
        descriptor = ParameterDescriptor(
            description=setting.description + (f' [{unit}]' if unit else ''),
            additional_constraints=setting.allowed, read_only=self.read_only)
        bounded = math.isfinite(setting.low) and math.isfinite(setting.high)
        if isinstance(setting.default, float):
            # Typed by our own check, so that integers are accepted for floats.
            descriptor.dynamic_typing = True
            if bounded:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(setting.low), to_value=float(setting.high), step=0.0)]
        elif isinstance(setting.default, int) and not isinstance(setting.default, bool):
            descriptor.type = ParameterType.PARAMETER_INTEGER
            if bounded:
                descriptor.integer_range = [IntegerRange(
                    from_value=int(setting.low), to_value=int(setting.high), step=1)]
        return descriptor


def spec(name, default, description, unit='', low=-math.inf, high=math.inf, choices=(),
         read_only=False):
    """Return the Spec of a parameter with a closed range [low, high]."""
    return Spec(name, Setting(default, unit, description, low=low, high=high, choices=choices),
                read_only)


def specs_from(settings, names=None):
    """Specs for the Settings of a core table (hasel_ros.waveforms, hasel_ros.control)."""
    return [Spec(name, settings[name]) for name in (names or settings)]


FIG3_VISCOUS = {'width': 0.12, 'length': 0.04, 'film_thickness': 20.3e-6,
                'relative_permittivity': 3.5, 'viscosity': 0.96, 'load_mass': 0.6,
                'eta': 2.85, 'gravity': 9.81, 'amplitude': 6000.0}
"""Defaults of the actuator parameters: the paper's Fig. 3 viscous actuator."""


def actuator_specs(names=tuple(PARAMETER_BOUNDS)):
    """Specs of the named actuator parameters (default: all of DESIGN.md), Fig. 3 defaults."""
    return [spec(name, FIG3_VISCOUS[name], PARAMETER_BOUNDS[name].description,
                 PARAMETER_BOUNDS[name].unit, PARAMETER_BOUNDS[name].low,
                 PARAMETER_BOUNDS[name].high) for name in names]


JOINT_NAME = spec('joint_name', 'hasel', 'name of the actuator in joint_states')
UNITS_IN_SERIES = spec('units_in_series', 1, 'identical pouches stacked under one load',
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
        for parameter in specs:
            self.values[parameter.name] = parameter.check(parameter.declare(node))
        if validate is not None:
            validate(dict(self.values))
        self._on_change = on_change
        node.add_post_set_parameters_callback(self._apply)

    def _store_floats_as_floats(self, parameters):
        converted = []
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if (spec is not None and isinstance(spec.default, float)
                    and not isinstance(spec.default, bool)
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
