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

Each entry point names a class, a subclass of hasel_ros.hardware.backend.Backend:
what it is and can do (``hardware``, ``can_reset``, ``live_parameters``)
and its own parameters (``parameters``, Settings) are its class
attributes, read before any backend is made, and ``from_settings(plant,
parameters)`` makes one.  This package registers ``simulated``
(SimulatedBackend) and ``serial`` (SerialBackend); any installed
distribution can add more without a change here.
"""

from importlib.metadata import entry_points

from hasel_ros.hardware.backend import Backend
from hasel_ros.settings import NAME

GROUP = 'hasel_ros.backends'
"""The entry-point group of backend plug-ins."""


class PluginError(LookupError):
    """No backend of that name, or its plug-in failed to load or is no Backend class."""


def available():
    """Return the names of the installed backends, sorted."""
    return sorted({point.name for point in entry_points(group=GROUP)})


def load(name):
    """Return the Backend class of the backend ``name``; PluginError if none."""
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
        backend = point.load()
    except Exception as error:   # a plug-in may fail in any way; say which one failed
        raise PluginError(f'backend plug-in {name!r} ({point.value}) failed to load: '
                          f'{type(error).__name__}: {error}') from error
    if not (isinstance(backend, type) and issubclass(backend, Backend)):
        raise PluginError(f'backend plug-in {name!r} ({point.value}) is not a subclass of '
                          'hasel_ros.hardware.backend.Backend')
    bad = [own for own in backend.parameters if not NAME.fullmatch(own)]
    if bad:
        raise PluginError(f'backend plug-in {name!r} ({point.value}) declares parameters '
                          f'that are no ROS name: {", ".join(map(repr, bad))}')
    return backend
