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
ROS 2 parameter files without ROS, and the presets shipped in config/.

A parameter file is the YAML that the nodes take::

    /**:
      ros__parameters:
        width: 0.12
        ...

The ``/**`` section applies to every node; sections named after a node add
to it or override it for that node.
"""

from pathlib import Path

import yaml

WILDCARD = '/**'


class ParameterFileError(ValueError):
    """A parameter file is missing, unreadable or not in the ROS 2 layout."""


def load_parameters(path, node_name=None):
    """
    Return the parameters of ``path`` that apply to ``node_name`` as a dict.

    The ``/**`` section comes first; a section keyed by the node's name (with
    or without a leading slash or namespace) overrides it.  Without a node
    name, only ``/**`` counts, or the file's only section.
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as error:
        raise ParameterFileError(f'cannot read parameter file {path}: {error.strerror}')
    except yaml.YAMLError as error:
        raise ParameterFileError(f'{path} is not valid YAML: {error}')
    if not isinstance(document, dict) or not document:
        raise ParameterFileError(
            f'{path} holds no parameter sections; expected "/**: ros__parameters: ..."')
    sections = {}
    for key, section in document.items():
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'),
                                                             dict):
            raise ParameterFileError(f'{path}: section {key!r} has no ros__parameters mapping')
        sections[str(key)] = section['ros__parameters']
    chosen = [WILDCARD] if WILDCARD in sections else []
    if node_name is not None:
        chosen += [key for key in sections
                   if key != WILDCARD and key.rsplit('/', 1)[-1] == node_name]
    elif not chosen and len(sections) == 1:
        chosen = list(sections)
    if not chosen:
        raise ParameterFileError(
            f'{path}: no "/**" section' + (f' and none for node {node_name!r}'
                                             if node_name else ''))
    parameters = {}
    for key in chosen:
        parameters.update(sections[key])
    return parameters


def config_directory():
    """
    Return the directory holding the shipped presets.

    That is config/ beside the package in a source tree, else
    share/hasel_ros/config of the install prefix the package lives in.
    """
    package = Path(__file__).resolve().parent
    candidates = [package.parent / 'config']
    candidates += [prefix / 'share' / 'hasel_ros' / 'config' for prefix in package.parents]
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise ParameterFileError('cannot find the presets (share/hasel_ros/config)')


def preset_names():
    """Names of the shipped presets, sorted."""
    return sorted(path.stem for path in config_directory().glob('*.yaml'))


def preset_path(name):
    """Return the parameter file of preset ``name``; ParameterFileError if unknown."""
    path = config_directory() / f'{name}.yaml'
    if not path.is_file():
        raise ParameterFileError(
            f'unknown preset {name!r}; shipped presets: {", ".join(preset_names())}')
    return path
