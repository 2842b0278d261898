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
Named settings with a default, a unit, a meaning and the values allowed.

The one validation rule book of the core (waveforms, controller) and of the
nodes' parameters, which are declared from the same Settings; and the rule
of a node with several joints: joint_values() gives one joint's values, its
own ``<joint>.<name>`` winning over ``<name>`` (doc/multi.md).  The lowest
layer of hasel_ros (doc/architecture.md): it imports nothing of the package.
"""

from dataclasses import dataclass
import math
import numbers
import re

NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')
"""A name in a ``names`` setting: one ROS name token, usable in topic and parameter names."""


@dataclass(frozen=True)
class Setting:
    """
    Default, unit, meaning and allowed values of one setting.

    The type is the default's: bool, int, float, str (one of ``choices`` if
    given, not empty if ``nonempty``) or tuple (a list of numbers, or with
    ``names`` a list of distinct names: letters, digits and _); a default
    of None makes an optional float: None (whose meaning the description
    gives) or a number.  Numbers must be finite and lie between ``low`` and
    ``high``, which are excluded when ``low_open`` or ``high_open`` is set.  A
    ``read_only`` setting is fixed when a node starts.
    """

    default: object
    unit: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    nonempty: bool = False
    read_only: bool = False
    names: bool = False

    @property
    def allowed(self):
        """Describe the allowed values in words, with the unit."""
        if isinstance(self.default, bool):
            return 'true or false'
        if isinstance(self.default, str):
            if self.choices:
                return 'one of ' + ', '.join(repr(c) for c in self.choices)
            return 'a non-empty string' if self.nonempty else 'a string'
        if isinstance(self.default, tuple):
            if self.names:
                return 'a list of distinct names (a letter, then letters, digits or _)'
            return 'a list of finite numbers'
        kind = 'an integer' if isinstance(self.default, int) else 'a finite number'
        if self.default is None:
            kind = 'None or ' + kind
        unit = '' if self.unit in ('', '-') else ' ' + self.unit
        if self.low == -math.inf and self.high == math.inf:
            return kind + unit
        if self.high == math.inf:
            return f'{kind} {">" if self.low_open else ">="} {self.low:g}{unit}'
        return (f'{kind} in {"(" if self.low_open else "["}{self.low:g}, {self.high:g}'
                f'{")" if self.high_open else "]"}{unit}')

    def check(self, name, value):
        """Return ``value`` converted to the setting's type; ValueError naming ``name`` if bad."""
        # numpy here, not at import: the tools' --help reads Settings without it
        import numpy as np

        def refuse():
            return ValueError(f'{name} must be {self.allowed}, got {value!r} '
                              f'({name}: {self.description})')

        if self.default is None and value is None:
            return None
        if isinstance(self.default, bool):
            if not isinstance(value, (bool, np.bool_)):
                raise refuse()
            return bool(value)
        if isinstance(self.default, str):
            if (not isinstance(value, str) or (self.choices and value not in self.choices)
                    or (self.nonempty and not value)):
                raise refuse()
            return value
        if isinstance(self.default, tuple):
            if isinstance(value, (str, bytes)):
                raise refuse()
            if self.names:
                names_given = tuple(value)
                if (not all(isinstance(v, str) and NAME.fullmatch(v) for v in names_given)
                        or len(set(names_given)) < len(names_given)):
                    raise refuse()
                return names_given
            try:
                numbers_given = np.asarray(list(value), dtype=float).ravel()
            except (TypeError, ValueError):
                raise refuse() from None
            if not np.all(np.isfinite(numbers_given)):
                raise refuse()
            return tuple(float(v) for v in numbers_given)
        wanted = numbers.Integral if isinstance(self.default, int) else numbers.Real
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, wanted):
            raise refuse()
        converted = int(value) if wanted is numbers.Integral else float(value)
        if not math.isfinite(converted):
            raise refuse()
        too_low = converted <= self.low if self.low_open else converted < self.low
        too_high = converted >= self.high if self.high_open else converted > self.high
        if too_low or too_high:
            raise refuse()
        return converted


def check_settings(table, values):
    """
    Return every setting of ``table`` validated, defaults filled in, as a dict.

    ``values`` maps names to values; an unknown name or a bad value raises
    ValueError naming it, and nothing is returned.
    """
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ValueError(f'unknown setting(s) {", ".join(unknown)}; '
                         f'known: {", ".join(sorted(table))}')
    return {name: spec.check(name, values.get(name, spec.default))
            for name, spec in table.items()}


def joint_values(values, joint):
    """Return a node's ``values`` as they apply to ``joint``: its own ``<joint>.<name>`` win."""
    prefix = joint + '.'
    own = {name[len(prefix):]: value for name, value in values.items()
           if name.startswith(prefix)}
    return {**values, **own, 'joint_name': joint}


def per_joint_values(values):
    """Return each joint's values (joint_values), in order; a node without joints: its own."""
    return [joint_values(values, joint) for joint in values.get('joints') or ()] or [values]
