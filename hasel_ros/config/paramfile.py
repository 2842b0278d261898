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
to it or override it for that node.  A section's key matches node names as
rcl matches them (section_applies): ``*`` stands for one part of the name,
``**`` for any number of parts, and a key without a leading ``/`` is taken
from the root.  Numbers are read as rcl reads them: ``1e-3``, which YAML
1.1 (and so PyYAML) takes for a string, is a float.
"""

from pathlib import Path
import re

import yaml

from hasel_ros.config.node_settings import check_sections, is_wildcard_section

WILDCARD = '/**'


class ParameterFileError(ValueError):
    """A parameter file is missing, unreadable, empty or not in the ROS 2 layout."""


class _Loader(yaml.SafeLoader):
    """YAML 1.1 with rcl's floats: an exponent needs no decimal point or sign (1e-3, 1E3)."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def read_sections(path):
    """
    Return the sections of parameter file ``path``: {section key: parameters}.

    Nested mappings are dotted names, as in rcl (``qos_overrides./topic.depth``).
    Raises ParameterFileError when the file cannot be read, is not YAML, is
    not in the ROS 2 layout or holds no parameter at all.
    """
    path = Path(path)
    try:
        document = yaml.load(path.read_text(), Loader=_Loader)
    except OSError as error:
        raise ParameterFileError(f'cannot read parameter file {path}: {error.strerror}')
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ParameterFileError(f'cannot read parameter file {path}: not valid YAML: '
                                 f'{getattr(error, "problem", None) or error}{where}')
    if not isinstance(document, dict) or not document:
        raise ParameterFileError(
            f'{path} holds no parameter sections; expected "/**: ros__parameters: ..."')
    sections = {}
    for key, section in document.items():
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'),
                                                           dict):
            raise ParameterFileError(f'{path}: section {key!r} has no ros__parameters mapping')
        sections[str(key)] = _flatten(section['ros__parameters'])
    if not any(sections.values()):
        raise ParameterFileError(f'{path} holds no parameters')
    return sections


def section_applies(key, node_name):
    """
    Whether the section ``key`` of a parameter file applies to the node ``node_name``.

    ``node_name`` is fully qualified (``/gripper/plant``); ``key`` as rcl
    reads it: ``/**`` matches every node, ``/gripper/*`` every node in
    /gripper, ``/**/plant`` a plant in any namespace, and ``plant`` is
    ``/plant``.
    """
    pattern = ''.join('(?:/[^/]+)*' if part == '**' else '/[^/]+' if part == '*'
                      else '/' + re.escape(part) for part in key.strip('/').split('/'))
    return re.fullmatch(pattern, node_name) is not None


def wildcard_names(paths, node_name):
    """
    Return the names that only wildcard sections (``/**``, ``/gripper/*``) give ``node_name``.

    Of the parameter files ``paths``, the sections that apply to the node
    (section_applies); a name that a section naming the node gives as well
    is not among them.
    """
    wildcard, named = set(), set()
    for path in paths:
        for key, parameters in read_sections(path).items():
            if section_applies(key, node_name):
                (wildcard if is_wildcard_section(key) else named).update(parameters)
    return wildcard - named


def parse_value(text):
    """
    Return one parameter value written as in a file: a YAML scalar or list (``--set``).

    Raises ParameterFileError when ``text`` is not YAML or is a mapping.
    """
    try:
        value = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as error:
        raise ParameterFileError(f'{text!r} is not a YAML value: '
                                 f'{getattr(error, "problem", None) or error}') from None
    if isinstance(value, dict):
        raise ParameterFileError(f'{text!r} is a mapping, not a parameter value')
    return value


def _flatten(parameters, prefix=''):
    flat = {}
    for name, value in parameters.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f'{prefix}{name}.'))
        else:
            flat[f'{prefix}{name}'] = value
    return flat


def load_parameters(path):
    """
    Return the parameters that ``path`` gives every node, as a dict.

    Those are its ``/**`` section, or its only section; node sections are the
    nodes' business (rcl matches them against namespaced node names).  A
    name that no hasel_ros node declares raises ParameterError
    (hasel_ros.config.node_settings.check_sections) in a section named after
    a hasel_ros node; in a wildcard section, where other packages' nodes
    have their names, only when it is one edit from a hasel_ros name, and
    otherwise it is left out.
    """
    sections = read_sections(path)
    ignored = check_sections(sections, f'{path}: ')
    if WILDCARD in sections:
        key = WILDCARD
    elif len(sections) == 1:
        key, = sections
    else:
        raise ParameterFileError(f'{path}: no "/**" section')
    return {name: value for name, value in sections[key].items()
            if name not in ignored.get(key, ())}


def config_directory():
    """
    Return the directory holding the shipped presets.

    That is config/ beside the package in a source tree, else
    share/hasel_ros/config of the install prefix the package lives in.
    """
    package = Path(__file__).resolve().parents[1]     # hasel_ros/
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


def write_parameters(path, parameters, comment=''):
    """Write ``parameters`` as a ROS 2 parameter file ("/**: ros__parameters:"), with a comment."""
    plain = {name: value.item() if hasattr(value, 'item') else value  # numpy scalars
             for name, value in parameters.items()}
    header = ''.join(f'# {line}\n' for line in comment.splitlines())
    text = yaml.safe_dump({WILDCARD: {'ros__parameters': plain}}, sort_keys=False)
    with open(path, 'w') as stream:
        stream.write(header + text)
