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
The options that every command-line tool shares: which actuator, and errors.

Nothing of the model is imported before the options are parsed (the
functions here import what they use), so that ``--help`` and a bad option
answer at once.
"""

import argparse
import math
import os
from pathlib import Path
import sys

EXIT_USAGE = 2
"""Exit status for a bad parameter file, value or option."""

EXIT_BROKEN_PIPE = 128 + 13
"""Exit status when standard output is a closed pipe: the shell's for death by SIGPIPE."""


def add_actuator_arguments(parser):
    """Add --preset, --params and --set to ``parser``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--preset', metavar='NAME',
                        help="one of the paper's actuators shipped in config/ "
                             '(fig3_viscous, fig3_inertial)')
    source.add_argument('--params', metavar='FILE',
                        help='a ROS 2 parameter YAML file ("/**: ros__parameters: ...")')
    parser.add_argument('--set', metavar='NAME=VALUE', action='append', default=[],
                        help='override one parameter of the file (SI units; a YAML value '
                             'as in the file: 6000, true, sine, [0, 0, 1, 3000]); repeatable')


def load_settings(args):
    """
    Return (stack, parameters) from the parsed --preset/--params/--set options.

    ``stack`` is the joint's hasel_ros.model.actuator.PouchStack (its ``pouch``,
    ``units_in_series`` and ``rest_length``), built by the plant's rule.
    ``parameters`` is the whole ``/**`` section with the overrides applied, so
    tools can also read signal settings (frequency, ...) from it; for a
    ``--joint`` among the file's ``joints``, with that joint's own
    ``<joint>.<name>`` values (doc/multi.md).  A name that no hasel_ros node
    declares, or an empty ``joint_name``, is refused.
    """
    from hasel_ros.config import node_settings
    from hasel_ros.config.paramfile import load_parameters, preset_path
    from hasel_ros.model.actuator import PouchStack
    from hasel_ros.settings import joint_values
    path = preset_path(args.preset) if args.preset else args.params
    parameters = load_parameters(path)
    if 'joint_name' in parameters:
        parameters['joint_name'] = node_settings.JOINT_NAME.check('joint_name',
                                                                  parameters['joint_name'])
    for assignment in args.set:
        name, value = parse_assignment(assignment)
        parameters[name] = value
    joint = getattr(args, 'joint', None)
    if joint and joint in (parameters.get('joints') or ()):
        parameters = joint_values(parameters, joint)
    return PouchStack.from_mapping(parameters), parameters


def parse_assignment(assignment):
    """
    Return (name, value) of one ``--set NAME=VALUE``; ParameterError if it is bad.

    NAME is any parameter that a hasel_ros node declares
    (node_settings.KNOWN_NAMES); VALUE is read as the parameter file reads it
    and checked by that parameter's Setting (the plant's where nodes share a name).
    """
    from hasel_ros.config import node_settings
    from hasel_ros.config.paramfile import ParameterFileError, parse_value
    from hasel_ros.model.actuator import ParameterError
    settings = {**node_settings.OBSERVER, **node_settings.COMMAND, **node_settings.PLANT}
    name, separator, text = assignment.partition('=')
    if not separator:
        raise ParameterError(f'--set takes NAME=VALUE; got {assignment!r}')
    node_settings.check_names([name], '--set takes NAME=VALUE with NAME a node parameter: ')
    try:
        value = parse_value(text)
    except ParameterFileError as error:
        raise ParameterError(f'--set {name}: {error}') from None
    if name in settings:
        try:
            value = settings[name].check(name, value)
        except ValueError as error:
            raise ParameterError(str(error)) from None
    return name, value


def finite_or_none(value):
    """Return ``value``, or None for a non-finite float (JSON has no NaN or infinity)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def check_output(option, path):
    """
    Raise ValueError unless ``path`` can be written as a file ('-' is standard output).

    ``option`` names it in the message.  For checking before any work is done.
    """
    if path == '-':
        return
    target = Path(path)
    if target.is_dir():
        raise ValueError(f'{option} {path}: is a directory, not a file')
    directory = target.parent
    if not directory.is_dir():
        raise ValueError(f'{option} {path}: the directory {directory} does not exist')
    if not os.access(target if target.exists() else directory, os.W_OK):
        raise ValueError(f'{option} {path}: permission denied')


def run(main, argv=None):
    """
    Call ``main(argv)``; report bad input on stderr and exit with status 2.

    When the reader of standard output goes away (``analyze ... | head``),
    exit quietly with EXIT_BROKEN_PIPE, as a Unix tool killed by SIGPIPE does.
    An OSError (a file that cannot be written) is reported as bad input.
    """
    try:
        status = main(argv)
        sys.stdout.flush()      # a closed pipe fails here, not at interpreter exit
        return status
    except BrokenPipeError:
        # Python's recipe: point stdout at devnull so the flush at exit is quiet.
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):   # stdout without a file descriptor (captured)
            pass
        return EXIT_BROKEN_PIPE
    except (ValueError, OSError) as error:  # ParameterError, ParameterFileError too
        print(f'error: {error}', file=sys.stderr)
        return EXIT_USAGE


def parser(description):
    """Return an ArgumentParser with the shared actuator options."""
    result = argparse.ArgumentParser(description=description)
    add_actuator_arguments(result)
    return result


def matplotlib_missing():
    """Return whether --plot cannot draw (no matplotlib), having said so on stderr."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print('error: --plot needs matplotlib, which is not installed '
              '(pip install matplotlib)', file=sys.stderr)
        return True
    return False
