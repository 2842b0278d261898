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
The parameters of every hasel_ros node, as Setting tables, without ROS.

PLANT, COMMAND and OBSERVER map each node's parameter names to Settings; the
nodes declare them (hasel_ros.nodes.parameters).  A parameter file is
checked by the nodes and by the tools alike.  In a section addressed to a
node by name (``plant:``, ``/gripper/plant:``) a name that no hasel_ros
node declares (KNOWN_NAMES) is a typo, and an error.  A wildcard section
(``/**``, ``/gripper/*``) is shared with other packages' nodes: a name
unknown to hasel_ros is theirs and ignored, unless it is one edit from a
name that the reader declares (ignored_names).

A node given ``joints`` drives several actuators (doc/multi.md): each joint
has its own copy of the node's PER_JOINT parameters, ``<joint>.<name>``
(a section ``<joint>:`` in the file), which defaults to the node's ``<name>``.
"""

from dataclasses import replace
import difflib

from hasel_ros.control import strain_control, waveforms
from hasel_ros.hardware.serial_settings import SERIAL_SETTINGS
from hasel_ros.model import geometry
from hasel_ros.model.actuator import (
    ACTUATOR_SETTINGS,
    ParameterError,
    STACK_REST_LENGTH,
    UNITS_IN_SERIES,
)
from hasel_ros.safety import MAX_COMMAND_TIMEOUT, VOLTAGE_CEILING
from hasel_ros.sensing.settings import SENSING_SETTINGS
from hasel_ros.settings import NAME, Setting

FIG3_VISCOUS = {'width': 0.12, 'length': 0.04, 'film_thickness': 20.3e-6,
                'relative_permittivity': 3.5, 'viscosity': 0.96, 'load_mass': 0.6, 'eta': 2.85,
                'gravity': 9.81, 'amplitude': 6000.0}
"""
Defaults of the actuator parameters: the paper's Fig. 3 viscous actuator
(Materials and Methods: a 12 x 4 cm L0WS shell, 0.96 Pa s oil, 0.6 kg, 6 kV),
as config/fig3_viscous.yaml gives it (test/test_parameter_files.py checks
that they agree).
"""

ACTUATOR = {name: replace(setting, default=FIG3_VISCOUS.get(name, setting.default))
            for name, setting in ACTUATOR_SETTINGS.items()}
"""
The actuator parameters (hasel_ros.model.actuator.ACTUATOR_SETTINGS), Fig. 3
defaults; the model's extensions off (0), as in the paper's model.
"""

SIGNAL_NAMES = tuple(name for name in waveforms.SIGNAL_SETTINGS if name != 'amplitude')
"""The command's waveform settings (its amplitude is the actuator's)."""

PLANT_CONTROL_NAMES = tuple(name for name in strain_control.CONTROL_SETTINGS
                            if name not in ('max_voltage', 'output_delay'))
"""
The plant's controller settings: its max_voltage is the plant's own, and in
its loop the output acts from the sample on.
"""

CALIBRATION_NAMES = ('capacitance_gain', 'capacitance_offset', 'sensing_electrode',
                     'sensing_electrode_share')
"""The map from the model's capacitance to the monitored electrodes' (doc/self_sensing.md)."""

PLANT_SENSING_NAMES = tuple(SENSING_SETTINGS)
"""The plant's self-sensing settings: the monitor, the calibration, the tolerance, feedback."""

JOINT_NAME = Setting('hasel', '', 'name of the actuator in joint_states', nonempty=True)
VOLTAGE_LIMIT = Setting(VOLTAGE_CEILING, 'V', 'hard limit on |V|, fixed at start-up; '
                        'max_voltage stays within (0, voltage_limit]',
                        low=0.0, high=VOLTAGE_CEILING, low_open=True, read_only=True)
JOINTS = Setting((), '', 'the joints of a node for several actuators, each with its own '
                 'parameters <joint>.<name> (doc/multi.md); [] = one actuator, joint_name',
                 names=True, read_only=True)
MAX_VOLTAGE = Setting(VOLTAGE_CEILING, 'V', 'largest |V| applied (plant) / published '
                      '(command); larger commands are clamped; at most voltage_limit',
                      low=0.0, high=VOLTAGE_CEILING, low_open=True)


def _command_timeout(description):
    return Setting(0.5, 's', description, low=2e-4, high=MAX_COMMAND_TIMEOUT, read_only=True)


PLANT = {
    **{name: ACTUATOR[name] for name in ACTUATOR_SETTINGS if name != 'amplitude'},
    'joint_name': JOINT_NAME,
    'joints': JOINTS,
    'units_in_series': UNITS_IN_SERIES,
    'sample_rate': Setting(1000.0, 'Hz', 'sample rate of joint_states', low=1.0,
                           high=10000.0, read_only=True),
    'voltage_limit': VOLTAGE_LIMIT,
    'max_voltage': MAX_VOLTAGE,
    'command_timeout': _command_timeout('watchdog: 0 V when no command came for this long; '
                                        'at least 2 sample periods, at most 2 s'),
    'slew_rate': Setting(0.0, 'V/s', 'largest |dV/dt| applied (0 = unlimited)',
                         low=0.0, high=1e9),
    'noise_stddev': Setting(0.0, 'm', 'standard deviation of the stroke sensor noise',
                            low=0.0, high=1e-2),
    'quantization': Setting(0.0, 'm', 'stroke sensor resolution (0 = exact)',
                            low=0.0, high=1e-3),
    'seed': Setting(0, '', 'seed of the sensor noise', low=0, high=2 ** 31 - 1),
    'simulated_time': Setting(False, '', 'own the clock: publish /clock and run on simulated '
                              'time', read_only=True),
    'time_scale': Setting(0.0, '', 'simulated seconds per real second (0 = as fast as '
                          'possible)', low=0.0, high=1000.0),
    'backend': Setting('simulated', '', 'the actuator: simulated, serial (a device on '
                       'doc/protocol.md) or a plug-in of the hasel_ros.backends entry points',
                       nonempty=True, read_only=True),
    'device': Setting('', '', "a hardware backend's device: the serial backend's serial "
                      'port, e.g. /dev/ttyACM0', read_only=True),
    'autostart': Setting(True, '', 'configure and activate once started, as a lifecycle manager '
                         'would (default: false for a hardware backend, true for others)',
                         read_only=True),
    'sampler_priority': Setting(0, '', 'SCHED_FIFO priority of the sampling thread alone, 1-99 '
                                '(0 = time-shared; refused without the permission, with a '
                                'WARN), as ros2_control thread_priority does', low=0, high=99,
                                read_only=True),
    'sampler_slice': Setting(1e-4, 's', "time slice the time-shared sampling thread asks of "
                             "Linux's fair scheduler (EEVDF, 6.12 and later; 1e-4 to 0.1 s), "
                             'so that its wake-ups preempt, without real-time priority or a '
                             "privilege (0 = the kernel's default)", low=0.0, high=0.1,
                             read_only=True),
    'loop_process': Setting(False, '', 'run the sample loop (backend, guards, controller) in a '
                            'process of its own, which no executor can hold up (doc/realtime.md); '
                            'real time only, without self-sensing', read_only=True),
    'control_mode': Setting('voltage', '', 'voltage: apply voltage commands; strain: run the '
                            'strain controller on each sample, towards strain setpoints, '
                            'trajectories and joint commands (changed only at 0 V)',
                            choices=('voltage', 'strain')),
    **{name: strain_control.CONTROL_SETTINGS[name] for name in PLANT_CONTROL_NAMES},
    **{name: SENSING_SETTINGS[name] for name in PLANT_SENSING_NAMES},
}
"""The plant's parameters (the amplitude is the command's)."""

COMMAND = {
    **ACTUATOR,
    **{name: waveforms.SIGNAL_SETTINGS[name] for name in SIGNAL_NAMES},
    'joint_name': JOINT_NAME,
    'joints': JOINTS,
    'units_in_series': UNITS_IN_SERIES,
    'mode': Setting('open_loop', '', "open_loop plays the waveform; closed_loop sends the "
                    "strain setpoint to the plant's strain controller (joint_commands, the "
                    'plant in control_mode strain)', choices=('open_loop', 'closed_loop')),
    'strain_setpoint': Setting(0.0, '', 'strain to send until one arrives on '
                               'strain_setpoint', low=0.0, high=geometry.MAX_STRAIN * 0.999),
    'publish_rate': Setting(100.0, 'Hz', 'publish rate of voltage_command (with every joint '
                            'in closed loop: joint_commands every 50 ms, and at once on a new '
                            'setpoint)', low=20.0, high=10000.0, read_only=True),
    'voltage_limit': VOLTAGE_LIMIT,
    'max_voltage': MAX_VOLTAGE,
    'command_timeout': _command_timeout(
        "the plant's watchdog: 0 V when no command came for this long; at least 2 publish "
        'periods, at most 2 s; a longer gap between two commands is reported'),
    'slew_rate': Setting(0.0, 'V/s', 'largest |dV/dt| published (0 = unlimited)',
                         low=0.0, high=1e9),
}
"""The command's parameters."""

OBSERVER = {
    **ACTUATOR,
    'joint_name': JOINT_NAME,
    'joints': JOINTS,
    'units_in_series': UNITS_IN_SERIES,
    'expected_rate': Setting(1000.0, 'Hz', 'expected rate of joint_states (sets the filter '
                             'length)', low=1.0, high=1e5),
    'rest_length': STACK_REST_LENGTH,
    'filter_window': Setting(0.0, 's', 'noise filter window, centred Savitzky-Golay '
                             '(0 = off); at most 1001 samples at expected_rate',
                             low=0.0, high=10.0),
    'voltage_threshold': Setting(0.0, 'V', '|V| at which the voltage counts as on (0 = 10 % '
                                 'of amplitude)', low=0.0, high=5e4),
    'statistics_cycles': Setting(10, '', 'cycles that the statistics look back over',
                                 low=2, high=1000),
    'input_timeout': Setting(1.0, 's', 'ERROR when no joint_states sample came for this long',
                             low=0.01, high=3600.0),
    'identify_output': Setting('', '', "parameter file that a good ~/identify fit writes "
                               "(doc/identify.md; '' = none)"),
    'self_sensing': Setting(False, '', 'estimate the strain from the capacitance '
                            '(electrical_states) too: strain_estimate, its cycles, contacts '
                            '(doc/self_sensing.md)', read_only=True),
    'stroke_sensor': Setting(True, '', 'joint_states position is a measured stroke; false: the '
                             'capacitance estimate is the strain (needs self_sensing)',
                             read_only=True),
    **{name: SENSING_SETTINGS[name] for name in CALIBRATION_NAMES},
}
"""The observer's parameters."""

BUILT_IN_PARAMETERS = {'simulated': {}, 'serial': SERIAL_SETTINGS}
"""The own parameters of the backends that come with hasel_ros, by name (their classes'
``parameters``: SimulatedBackend has none, SerialBackend's are SERIAL_SETTINGS)."""


def backend_section(name, parameters):
    """
    Return the plant's parameters of a backend registered as ``name``.

    ``parameters`` ({name: Setting}) are the backend's own, as its class
    declares them (Backend.parameters); the plant's are
    {``<name>.<parameter>``: its Setting}.  They reach the backend when the
    plant makes it, at configure: a change while configured applies at the
    next one.
    """
    return {f'{name}.{own}': setting for own, setting in parameters.items()}


BACKEND_NAMES = frozenset(name for backend, parameters in BUILT_IN_PARAMETERS.items()
                          for name in backend_section(backend, parameters))
"""The built-in backends' parameters, ``serial.baudrate`` etc.: known wherever they are given."""


PER_JOINT = {
    'plant': (*(name for name in ACTUATOR_SETTINGS if name != 'amplitude'), 'units_in_series',
              *PLANT_CONTROL_NAMES, *PLANT_SENSING_NAMES),
    'command': (*ACTUATOR_SETTINGS, *SIGNAL_NAMES, 'units_in_series', 'mode',
                'strain_setpoint'),
    'observer': (*ACTUATOR_SETTINGS, 'units_in_series', 'rest_length', 'voltage_threshold',
                 *CALIBRATION_NAMES),
}
"""The parameters that each joint of a node with ``joints`` has its own copy of."""

PER_JOINT_NAMES = frozenset(name for names in PER_JOINT.values() for name in names)

NODE_NAMES = ('plant', 'command', 'observer')
"""The hasel_ros nodes' names (bringup runs the three, in namespaces)."""

DEPRECATED = {'plant': {'rate': 'sample_rate', 'setpoint_transition_time': 'minimum_move_time'},
              'command': {'rate': 'publish_rate'},
              'observer': {'rate': 'expected_rate'}}
"""
Old parameter names that still work at start-up, per node: {old name: new name}.

A node given an old name logs a WARN and takes the value for the new one
(hasel_ros.nodes.parameters); giving both is an error.
"""

ROS_NAMES = frozenset({'use_sim_time', 'start_type_description_service'})
"""The parameters that rclpy itself declares on every node."""

ROS_PREFIX = 'qos_overrides.'
"""rclpy's QoS override parameters start with this."""

KNOWN_NAMES = (frozenset(PLANT) | frozenset(COMMAND) | frozenset(OBSERVER) | ROS_NAMES
               | BACKEND_NAMES
               | {old for aliases in DEPRECATED.values() for old in aliases})
"""Every name that a node or rclpy declares, besides ROS_PREFIX ones, and the DEPRECATED ones."""


def check_names(names, where=''):
    """
    Raise ParameterError if a name in ``names`` is not known to any hasel_ros node.

    The message starts with ``where`` and names each unknown name with the
    closest known one.
    """
    unknown = [name for name in names
               if name not in KNOWN_NAMES and not name.startswith(ROS_PREFIX)
               and not _is_joint_parameter(name)]
    if unknown:
        raise ParameterError(where + '; '.join(_unknown(name) for name in unknown))


def _is_joint_parameter(name):
    joint, _, own = name.partition('.')
    return own in PER_JOINT_NAMES and NAME.fullmatch(joint) is not None


def split_joint_parameter(name):
    """Return (joint, name) of a joint's own parameter ``<joint>.<name>``, else None."""
    return tuple(name.split('.', 1)) if _is_joint_parameter(name) else None


def _unknown(name):
    joint, dot, own = name.rpartition('.')
    if dot and any(known.startswith(joint + '.') for known in BACKEND_NAMES):
        close = difflib.get_close_matches(name, sorted(BACKEND_NAMES), n=1)
    elif dot and NAME.fullmatch(joint):
        close = [f'{joint}.{match}' for match in
                 difflib.get_close_matches(own, sorted(PER_JOINT_NAMES), n=1)]
    else:
        close = difflib.get_close_matches(name, sorted(KNOWN_NAMES), n=1)
    hint = f'; did you mean {close[0]}?' if close else ''
    return f'unknown parameter {name!r}: no hasel_ros node declares it{hint}'


def is_known(name):
    """Whether a hasel_ros node or rclpy declares ``name`` (or it is a joint's own one)."""
    return name in KNOWN_NAMES or name.startswith(ROS_PREFIX) or _is_joint_parameter(name)


def one_edit_apart(name, other):
    """
    Whether ``name`` is ``other`` with one edit: a character inserted, deleted or replaced.

    Or two neighbours swapped (``max_votlage``): the Damerau-Levenshtein
    distance 1 of the slips a hand makes.  One edit and no more, because a
    wildcard section holds other packages' names, and those must not be
    taken for typos of ours (``update_rate`` is 5 edits from ``sample_rate``).
    """
    if name == other or abs(len(name) - len(other)) > 1:
        return False
    shorter, longer = sorted((name, other), key=len)
    first = next((i for i, (a, b) in enumerate(zip(shorter, longer)) if a != b), len(shorter))
    if len(shorter) < len(longer):
        return shorter[first:] == longer[first + 1:]
    replaced = name[first + 1:] == other[first + 1:]
    swapped = (name[first:first + 2] == other[first:first + 2][::-1]
               and name[first + 2:] == other[first + 2:])
    return replaced or swapped


def ignored_names(names, declared, per_joint=(), where=''):
    """
    Return the ``names`` of a wildcard section that the reader ignores: those not ``declared``.

    A name that no hasel_ros node declares (is_known) but that is one edit
    from a ``declared`` one, or ``<joint>.<name>`` one edit from one of
    ``per_joint``, is a typo: ParameterError, starting with ``where``, with
    "did you mean".  rclpy's own names (ROS_NAMES, ROS_PREFIX) are rclpy's
    business, never ignored here.
    """
    ignored = [name for name in names if name not in declared and name not in ROS_NAMES
               and not name.startswith(ROS_PREFIX)]
    typos = {name: close for name in ignored if not is_known(name)
             and (close := _one_edit_from(name, declared, per_joint))}
    if typos:
        raise ParameterError(where + '; '.join(
            f'unknown parameter {name!r}: no hasel_ros node declares it; did you mean {close}?'
            for name, close in typos.items()))
    return ignored


def _one_edit_from(name, declared, per_joint):
    """Return the name of ``declared`` (or ``<joint>.<per_joint>``) one edit from ``name``."""
    close = [other for other in sorted(declared) if one_edit_apart(name, other)]
    joint, dot, own = name.rpartition('.')
    if dot and NAME.fullmatch(joint):
        close += [f'{joint}.{other}' for other in sorted(per_joint) if one_edit_apart(own, other)]
    return close[0] if close else None


def is_wildcard_section(key):
    """Whether a parameter file's section ``key`` names no node: its last part is * or **."""
    return key.rsplit('/', 1)[-1] in ('*', '**')


def check_sections(sections, where=''):
    """
    Check the sections of a parameter file that apply to a hasel_ros node, for a tool.

    ``sections`` maps a parameter file's section keys (``/**``,
    ``/gripper/plant``, ...) to their parameters; sections of other nodes
    are not ours to judge.  A section named after a hasel_ros node raises
    ParameterError for a name that no hasel_ros node declares; a wildcard
    section only for a typo of one (ignored_names).  Return {key: the names
    ignored} of the wildcard sections.
    """
    ignored = {}
    for key, parameters in sections.items():
        if is_wildcard_section(key):
            ignored[key] = ignored_names(
                [name for name in parameters if not is_known(name)], KNOWN_NAMES,
                PER_JOINT_NAMES, f'{where}section {key}: ')
        elif key.rsplit('/', 1)[-1] in NODE_NAMES:
            check_names(parameters, f'{where}section {key}: ')
    return ignored
