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
bringup: plant, command and observer of one or several actuators in one process.

    bringup --preset fig3_viscous [--actuators finger1 finger2] [--namespace hand]
            [--simulated-time] [--time-scale 10] [--cycles 3 --summary] [--ros-args ...]

rclpy has no component container, so composition is nodes added to one
executor.  ``--actuators`` names the joints of one plant, one command and
one observer for all of them (their ``joints`` parameter, doc/multi.md:
one JointState, one voltage_commands array); without it the three drive
one actuator, ``joint_name``.  Every node takes the same parameter file
(``--preset`` or ``--params`` adds it as ``--params-file``; sections named
after a node or a namespaced node override ``/**``, a joint's section
``<joint>:`` sets its own parameters, and ``--ros-args -p name:=value``
overrides the file).  With ``--simulated-time`` the plant owns /clock and
the command and observer follow it.  With ``--cycles N --summary`` the
command plays N cycles, and when they are done the process prints the
observer's cycle table, one per joint, with the samples it took, dropped
and lost, and exits: with status 1 if a joint measured another number of
cycles than N (the reason is on standard error).  rclpy, the nodes and
the model are imported once the options are parsed, so that ``--help``
answers at once.
"""

import argparse
import sys

from hasel_ros.nodes.executables import single_threaded_blas, user_arguments


def parse(argv):
    """Return (our options, the ROS arguments for rclpy.init)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--preset', metavar='NAME', help='one of the presets in config/')
    source.add_argument('--params', metavar='FILE', help='a ROS 2 parameter file')
    parser.add_argument('--actuators', nargs='+', metavar='JOINT',
                        help="the joints of several actuators (default: one, the file's "
                             'joint_name)')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='the namespace of the three nodes (default: the root one)')
    parser.add_argument('--simulated-time', action='store_true',
                        help='the plant owns /clock; command and observer follow it')
    parser.add_argument('--time-scale', type=float, default=1.0, metavar='X',
                        help='on simulated time: simulated s per real s, 0 = as fast as it '
                             'can (default: 1)')
    parser.add_argument('--cycles', type=int, metavar='N',
                        help="play N cycles (overrides the file's 'cycles')")
    parser.add_argument('--summary', action='store_true',
                        help='after the N cycles, print the cycle table and exit')
    argv = sys.argv if argv is None else argv
    options = parser.parse_args(user_arguments(argv)[1:])
    from hasel_ros.config.paramfile import ParameterFileError, preset_path
    from hasel_ros.settings import NAME
    if options.summary and not options.cycles:
        parser.error('--summary needs --cycles N')
    if options.cycles is not None and options.cycles < 1:
        parser.error('--cycles must be at least 1')
    joints = options.actuators or []
    bad = [joint for joint in joints if not NAME.fullmatch(joint)]
    if bad:
        parser.error(f'--actuators: {", ".join(map(repr, bad))} is not a joint name (a letter, '
                     'then letters, digits or _)')
    repeated = sorted({joint for joint in joints if joints.count(joint) > 1})
    if repeated:
        parser.error(f'--actuators names {", ".join(repr(n) for n in repeated)} more than once: '
                     'two actuators for one joint')
    ros_arguments = list(argv)
    if options.preset or options.params:
        try:
            path = preset_path(options.preset) if options.preset else options.params
        except ParameterFileError as error:
            parser.error(str(error))
        # The file goes first: the last value given wins, and the user's own
        # --ros-args -p name:=value must override the file.
        ros_arguments[1:1] = ['--ros-args', '--params-file', str(path), '--']
    return options, ros_arguments


def node_factories(options):
    """Return the callables that create the plant, the observer and the command."""
    from rclpy.parameter import Parameter

    from hasel_ros.nodes.command import CommandNode
    from hasel_ros.nodes.observer import ObserverNode
    from hasel_ros.nodes.plant import PlantNode
    simulated = options.simulated_time
    shared = [Parameter('joints', value=options.actuators)] if options.actuators else []
    plant_overrides = [*shared, Parameter('simulated_time', value=simulated)]
    if simulated:
        plant_overrides.append(Parameter('time_scale', value=float(options.time_scale)))
    follower_overrides = [*shared, Parameter('use_sim_time', value=simulated)]
    command_overrides = list(follower_overrides)
    if options.cycles:
        command_overrides.append(Parameter('cycles', value=options.cycles))
    return [lambda node_class=node_class, overrides=overrides: node_class(
        namespace=options.namespace, parameter_overrides=overrides)
        for node_class, overrides in ((PlantNode, plant_overrides),
                                      (ObserverNode, follower_overrides),
                                      (CommandNode, command_overrides))]


def summary_of(observer):
    """Return the observer's cycle tables, one block per joint, each with its sample counts."""
    from hasel_ros.analysis.report import format_model, format_table
    blocks = []
    for joint, analyzer in observer.analyzers.items():
        analyzer.finish()
        model = format_model(analyzer.actuator, rest_length=analyzer.rest_length)
        counts = analyzer.counts
        dropped = counts['nan'] + counts['duplicate'] + counts['out_of_order']
        blocks.append(f'{joint}: measured regime {analyzer.regime}; model: {model}\n'
                      + format_table(analyzer.cycles)
                      + f'\n  samples: {counts["accepted"]} taken, {dropped} dropped, '
                      f'{counts["lost"]} lost, {counts["gaps"]} gaps')
    return '\n'.join(blocks)


def miscounted(observer, cycles):
    """Return why a joint of ``observer`` did not measure ``cycles`` cycles ('' if all did)."""
    wrong = {joint: len(analyzer.cycles) for joint, analyzer in observer.analyzers.items()
             if len(analyzer.cycles) != cycles}
    if not wrong:
        return ''
    measured = ', '.join(f'{joint}: {count}' for joint, count in wrong.items())
    return (f'bringup: {cycles} cycles commanded, but measured {measured} (see the status '
            'and flags of each cycle)')


def main(argv=None):
    """Entry point of the bringup executable."""
    options, ros_arguments = parse(argv)
    single_threaded_blas()
    from hasel_ros.nodes import runner
    from hasel_ros.nodes.command import CommandNode
    from hasel_ros.nodes.observer import ObserverNode
    factories = node_factories(options)
    if not options.summary:
        return runner.run(factories, args=ros_arguments)

    running = []

    def finished(nodes):
        running[:] = nodes
        commands = [node for node in nodes if isinstance(node, CommandNode)]
        return len(nodes) == len(factories) and all(node.finished for node in commands)

    status = runner.run(factories, args=ros_arguments, until=finished)
    if status == 0:
        observer = next(node for node in running if isinstance(node, ObserverNode))
        print(summary_of(observer))
        wrong = miscounted(observer, options.cycles)
        if wrong:
            print(wrong, file=sys.stderr)
            return 1
    return status


if __name__ == '__main__':
    sys.exit(main())
