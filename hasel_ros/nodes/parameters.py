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
unit, meaning, allowed values, read-only) from the tables of
hasel_ros.config.node_settings, the same rule book as the core's.  Values are
checked before rclpy stores them, so a bad value is refused with a reason and
the old value stays.  An integer given for a float parameter (6000 for
6000.0), in a parameter file or set later, is stored as a float, and a list
of integers for a list of floats as a list of floats.  A list parameter with
no numbers (``sequence_points``' default) holds the empty DOUBLE_ARRAY; a
file gives it as ``[]``, which rcl reads as not set, and ``ros2 param set``
as ``[]`` of any type.

At start-up, every parameter that applies to the node (its parameter files'
``/**`` and node sections, ``-p`` and the constructor's overrides) must be
known to some hasel_ros node: the node ignores names that only other nodes
use, and refuses the others.  A wildcard section (``/**``, ``/gripper/*``)
is shared with other packages' nodes (one file for a whole launch): its
names that no hasel_ros node declares are ignored, with one INFO line naming
them, unless one is one edit from a name that this node declares: then it
is a typo, and refused with "did you mean" (hasel_ros.config.node_settings.
ignored_names).  Which names came from a wildcard section only, the node
reads off the parameter files of the command line (runner.parameter_files_of).
A deprecated name (hasel_ros.config.node_settings.
DEPRECATED, e.g. ``rate`` for the plant's ``sample_rate``) sets the new
one, with a WARN; giving both is an error.  Only the new name is declared.

A node with ``joints`` also declares, per joint, its own copy of each of
its per-joint parameters, ``<joint>.<name>``, defaulting to ``<name>``
(hasel_ros.config.node_settings.PER_JOINT).  Such a name for a joint that the node
does not have is an error; a node without ``joints`` ignores them.
"""

from dataclasses import dataclass, replace
import math

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from hasel_ros.config.node_settings import (
    check_names,
    DEPRECATED,
    ignored_names,
    is_known,
    split_joint_parameter,
)
from hasel_ros.config.paramfile import ParameterFileError, wildcard_names
from hasel_ros.model.actuator import ParameterError
from hasel_ros.nodes.rclpy_private import parameter_overrides
from hasel_ros.nodes.runner import parameter_files_of
from hasel_ros.settings import Setting

ARRAY_TYPES = (Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY,
               Parameter.Type.INTEGER_ARRAY, Parameter.Type.DOUBLE_ARRAY,
               Parameter.Type.STRING_ARRAY)


@dataclass(frozen=True)
class Spec:
    """One node parameter: its name and its Setting."""

    name: str
    setting: Setting

    @property
    def default(self):
        """The default value (its type is the parameter's)."""
        return self.setting.default

    def check(self, value):
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        if value is None and self.default == ():  # rcl reads [] in a file as not set
            return ()
        try:
            return self.setting.check(self.name, value)
        except ValueError as error:
            raise ParameterError(str(error))

    def parameter(self, value):
        """Return the rclpy Parameter that stores ``value``, which check() returned."""
        if self.setting.names:
            return Parameter(self.name, Parameter.Type.STRING_ARRAY, list(value))
        if isinstance(self.default, tuple):
            return Parameter(self.name, Parameter.Type.DOUBLE_ARRAY, list(value))
        return Parameter(self.name, value=value)

    def convert(self, parameter):
        """Return ``parameter`` (a value being set) retyped to this Spec's type where it fits."""
        kind = parameter.type_
        if isinstance(self.default, float) and kind == Parameter.Type.INTEGER:
            return Parameter(self.name, Parameter.Type.DOUBLE, float(parameter.value))
        if self.setting.names and kind in ARRAY_TYPES and not parameter.value:
            return Parameter(self.name, Parameter.Type.STRING_ARRAY, [])
        if isinstance(self.default, tuple) and (
                kind in (Parameter.Type.INTEGER_ARRAY, Parameter.Type.NOT_SET)
                or kind in ARRAY_TYPES and not parameter.value):
            return Parameter(self.name, Parameter.Type.DOUBLE_ARRAY,
                             [float(v) for v in parameter.value or ()])
        return parameter

    def declare(self, node, value):
        """Declare the parameter on ``node`` holding ``value``, which check() returned."""
        descriptor = self.descriptor()
        if value == ():
            # rclpy infers no type from an empty list: declare the type, set the value
            # (which a read-only parameter would refuse), then give the real descriptor.
            # Without the value it stays NOT_SET, and GetParameters for it answers nothing.
            kind = self.parameter(value).type_
            descriptor.type = kind.value
            node.declare_parameter(self.name, kind, ParameterDescriptor(
                description=descriptor.description), ignore_override=True)
            result, = node.set_parameters([self.parameter(value)])
            if not result.successful:
                raise ParameterError(f'{self.name}: {result.reason}')
            node.set_descriptor(self.name, descriptor)
        else:
            node.declare_parameter(self.name, self.parameter(value).value, descriptor,
                                   ignore_override=True)

    def descriptor(self):
        """Return the ParameterDescriptor that rclpy and `ros2 param describe` show."""
        setting = self.setting
        unit = setting.unit if setting.unit not in ('', '-') else ''
        descriptor = ParameterDescriptor(
            description=setting.description + (f' [{unit}]' if unit else ''),
            additional_constraints=setting.allowed, read_only=setting.read_only)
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


def specs_from(settings):
    """Specs for a table of Settings (hasel_ros.config.node_settings), in its order."""
    return [Spec(name, setting) for name, setting in settings.items()]


def _foreign_names(node, given, specs, per_joint):
    """
    Check the names ``given`` to ``node`` ({name: value}); return those to ignore.

    Those are the names that only a wildcard section of the parameter files
    gives, and that no hasel_ros node declares: one INFO line names them.
    ParameterError for an unknown name from anywhere else, and for one from
    a wildcard section one edit from a name in ``specs`` or its DEPRECATED
    old names (or ``<joint>.`` one of ``per_joint``).
    """
    where = f'{node.get_fully_qualified_name()}: '
    undeclared = [name for name in given if name not in specs]
    try:
        shared = wildcard_names(parameter_files_of(node.context),
                                node.get_fully_qualified_name())
    except ParameterFileError:      # rcl read the files; no longer readable: no leniency
        shared = set()
    check_names([name for name in undeclared if name not in shared], where)
    old_names = {old for renames in DEPRECATED.values() for old, new in renames.items()
                 if new in specs}
    foreign = [name for name in ignored_names([name for name in undeclared if name in shared],
                                              {*specs, *old_names}, per_joint, where)
               if not is_known(name)]
    if foreign:
        node.get_logger().info("ignoring what the parameter file's wildcard section gives "
                               f'and no hasel_ros node declares: {", ".join(foreign)}')
    return foreign


def _renamed(node, given, specs):
    """
    Return ``given`` ({name: value}) with each DEPRECATED name of ``specs`` under its new one.

    Logs a WARN on ``node`` per old name; ParameterError if both names are given.
    """
    aliases = {old: new for renames in DEPRECATED.values() for old, new in renames.items()
               if new in specs}
    for old, new in aliases.items():
        if old in given:
            if new in given:
                raise ParameterError(f'{node.get_fully_qualified_name()}: {old} is the '
                                     f'deprecated name of {new}; set only {new}')
            node.get_logger().warning(f'parameter {old!r} is deprecated: use {new!r} '
                                      f'(taken as {new} = {given[old]!r})')
            given[new] = given.pop(old)
    return given


class NodeParameters:
    """Declares a node's parameters and keeps their validated values."""

    def __init__(self, node, specs, on_change=None, validate=None, per_joint=(), defaults=None,
                 build=None, sections=None):
        """
        Declare ``specs`` on ``node``, and ``<joint>.<name>`` for each name in ``per_joint``.

        ``sections(given)`` may return more Specs that depend on the values
        given ({name: value}, e.g. the plant's backend's own parameters);
        ``defaults(given)`` may return defaults that depend on them (e.g. the
        plant's autostart on its backend); ``validate(values)`` may raise
        ParameterError to refuse a combination; ``build(values)`` returns
        the node's typed settings of the values, or raises ParameterError to
        refuse them: ``self.settings``, built once per accepted change (None
        without ``build``); ``on_change(names)`` is called after accepted
        changes, with the new values in ``self.values`` and their settings in
        ``self.settings``.  An unknown name or a bad value given to the node
        raises ParameterError, so the node does not start.
        """
        self._node = node
        self._validate = validate
        self._build = build
        self._candidate = None          # (values, settings) that _check built
        self.values = {}
        self.settings = None
        # rclpy keeps what applies to this node from the parameter files (after
        # /** and node-name matching), -p and the constructor, and declares none of it.
        overrides = {name: parameter.value for name, parameter in
                     parameter_overrides(node).items()}
        if sections is not None:
            specs = [*specs, *sections(overrides)]
        self._specs = {spec.name: spec for spec in specs}
        where = f'{node.get_fully_qualified_name()}: '
        foreign = _foreign_names(node, overrides, self._specs, per_joint)
        given = _renamed(node, {name: value for name, value in overrides.items()
                                if name not in foreign}, self._specs)
        own_defaults = defaults(given) if defaults is not None else {}
        for spec in specs:
            self.values[spec.name] = spec.check(
                given.get(spec.name, own_defaults.get(spec.name, spec.default)))
        specs = [*specs, *self._joint_specs(given, per_joint, where)]
        if validate is not None:
            validate(dict(self.values))
        if build is not None:
            self.settings = build(dict(self.values))
        for spec in specs:
            spec.declare(node, self.values[spec.name])
        self._on_change = on_change
        node.add_pre_set_parameters_callback(self._convert)
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._apply)

    def _joint_specs(self, given, per_joint, where):
        """Add and return the Specs ``<joint>.<name>`` of each joint, valued from ``given``."""
        joints = self.values.get('joints', ())
        strays = [name for name in given
                  if joints and (split := split_joint_parameter(name)) and split[0] not in joints]
        if strays:
            raise ParameterError(where + '; '.join(
                f'{name}: no joint {name.split(".")[0]!r} among joints {list(joints)}'
                for name in strays))
        specs = []
        for joint in joints:
            for name in per_joint:
                spec = Spec(f'{joint}.{name}',
                            replace(self._specs[name].setting, default=self.values[name]))
                self._specs[spec.name] = spec
                specs.append(spec)
                self.values[spec.name] = spec.check(given.get(spec.name, spec.default))
        return specs

    def _convert(self, parameters):
        return [self._specs[parameter.name].convert(parameter)
                if parameter.name in self._specs else parameter
                for parameter in parameters]

    def _check(self, parameters):
        candidate = dict(self.values)
        try:
            for parameter in parameters:
                spec = self._specs.get(parameter.name)
                if spec is not None:
                    candidate[parameter.name] = spec.check(parameter.value)
            if self._validate is not None:
                self._validate(candidate)
            if self._build is not None:
                self._candidate = (candidate, self._build(dict(candidate)))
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
        if changed and self._build is not None:
            candidate, self._candidate = self._candidate or (None, None), None
            self.settings = (candidate[1] if candidate[0] == self.values
                             else self._build(dict(self.values)))
        if changed and self._on_change is not None:
            self._on_change(changed)
