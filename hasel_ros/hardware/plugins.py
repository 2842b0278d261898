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
Backends by name: the entry-point group ``hasel_ros.backends`` (doc/backends.md).

Each entry point names a callable ``create(parameters)``: it gets the plant's
parameter values (a dict, SI units: ``device``, the actuator's parameters,
``units_in_series``, ``noise_stddev``, ...) and returns a
hasel_ros.hardware.backend.Backend.  This package registers ``simulated`` and
``serial``; any installed distribution can add more without a change here.
"""

from importlib.metadata import entry_points
import math

from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor, StrokeSensor
from hasel_ros.model.actuator import PouchStack
from hasel_ros.sensing.electrode import electrode_of
from hasel_ros.settings import per_joint_values

GROUP = 'hasel_ros.backends'
"""The entry-point group of backend plug-ins."""


class PluginError(LookupError):
    """No backend of that name, or its plug-in failed to load."""


def available():
    """Return the names of the installed backends, sorted."""
    return sorted({point.name for point in entry_points(group=GROUP)})


def load(name):
    """Return the ``create(parameters)`` callable of the backend ``name``; PluginError if none."""
    points = [point for point in entry_points(group=GROUP) if point.name == name]
    if not points:
        known = ', '.join(available()) or 'none'
        raise PluginError(f'unknown backend {name!r}; the installed backends are: {known} '
                          f'(entry-point group {GROUP})')
    values = sorted({point.value for point in points})
    if len(values) > 1:
        raise PluginError(f'backend {name!r} is registered more than once, as '
                          f'{", ".join(values)}; uninstall all but one')
    point = points[0]
    try:
        factory = point.load()
    except Exception as error:   # a plug-in may fail in any way; say which one failed
        raise PluginError(f'backend plug-in {name!r} ({point.value}) failed to load: '
                          f'{type(error).__name__}: {error}') from error
    if not callable(factory):
        raise PluginError(f'backend plug-in {name!r} ({point.value}) is not callable')
    return factory


def create_simulated(parameters):
    """
    Return the simulated actuator (SimulatedBackend) for the plant's ``parameters``.

    With ``joints``, one actuator per joint, each with its own parameters
    (hasel_ros.settings.per_joint_values) and its own sensor noise (seed + its index),
    and its separate sensing electrode pair if it has one (sensing_electrode).
    The current monitors sample at ``sample_rate``, the plant's rate.
    """
    per_joint = per_joint_values(parameters)
    stacks = [PouchStack.from_mapping(values) for values in per_joint]
    rate = parameters.get('sample_rate')
    return SimulatedBackend([stack.pouch for stack in stacks],
                            [stack.units_in_series for stack in stacks],
                            simulated_sensors(parameters, len(per_joint)),
                            simulated_monitors(parameters),
                            sample_period=None if rate is None else 1.0 / rate,
                            electrodes=[electrode_of(values) for values in per_joint])


def simulated_monitors(parameters):
    """
    Return each joint's CurrentMonitor of the plant's ``parameters``.

    current_noise, current_offset, current_full_scale (0: none) and
    current_bandwidth (0: none) are the joint's own; the noise is seeded by
    (seed, the joint's index), apart from the stroke sensors'.
    """
    return [CurrentMonitor(values.get('current_noise', 0.0), values.get('current_offset', 0.0),
                           values.get('current_full_scale', 0.0) or math.inf,
                           (parameters.get('seed', 0), index),
                           values.get('current_bandwidth', 0.0))
            for index, values in enumerate(per_joint_values(parameters))]


def simulated_sensors(parameters, count):
    """Return ``count`` StrokeSensors of the plant's ``parameters``, seeded seed, seed + 1, ..."""
    return [StrokeSensor(parameters.get('noise_stddev', 0.0), parameters.get('quantization', 0.0),
                         parameters.get('seed', 0) + index) for index in range(count)]


