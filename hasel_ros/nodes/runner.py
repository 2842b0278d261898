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
Running nodes with the Jazzy shutdown idiom, and 0 V on every exit path.

rclpy's own signal handlers would shut the context down before the nodes
could publish their last 0 V, so SIGINT (Ctrl-C) and SIGTERM only set a flag
here; the spin loop sees it within SPIN_TIMEOUT, each node's ``stop()`` runs
while the context is still valid, and ``rclpy.try_shutdown()`` ends it.  (A
handler that raised would surface inside an executor callback, as an error
rather than an interrupt.)

Two guards for nodes that run fast loops, at real-time priority too
(doc/realtime.md).  The objects made at start-up are frozen out of the
garbage collector: without that, the observer made a full pass over them
(26-64 ms, holding the GIL) about 7 s after it started.  The teardown after
the nodes' last 0 V is bounded by SHUTDOWN_TIMEOUT: rclpy's EventsExecutor
once kept a command node at SCHED_FIFO spinning a core in
``executor.shutdown()`` for good.
"""

import faulthandler
import gc
import re
import signal
import sys
import threading
import traceback
import weakref

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from hasel_ros.config.paramfile import ParameterFileError, read_sections
from hasel_ros.model.actuator import ParameterError
from hasel_ros.nodes.rclpy_private import rcl_error

SPIN_TIMEOUT = 0.1
"""s between checks for a signal while no callback is ready."""

SHUTDOWN_TIMEOUT = 5.0
"""s the teardown after the nodes' stop() may take; then the process dumps its stacks, exits 1."""


class StartupError(RuntimeError):
    """A node cannot start (e.g. its actuator failed to configure): exit 1 with the reason."""


LAST_MESSAGE_TIMEOUT = 0.5
"""s a node's stop() waits for its subscribers to acknowledge its last message."""


def deliver_last_message(publisher):
    """Wait until every subscriber acknowledged ``publisher``'s messages (LAST_MESSAGE_TIMEOUT)."""
    publisher.wait_for_all_acked(Duration(seconds=LAST_MESSAGE_TIMEOUT))


def run(factories, args=None, until=None):
    """
    Create nodes from ``factories`` (callables), spin them in one executor, stop them.

    Spins until Ctrl-C, SIGTERM, or ``until(nodes)`` returning true.  Returns
    the process exit status: 0 then, 1 when a node could not start (a
    parameter file that is missing, unreadable or empty, a refused or unknown
    parameter), with a one-line ``error: ...`` on stderr.  Every node that
    has a ``stop()`` method gets it called on every exit path.
    """
    try:
        # rcl takes an empty file for no parameters, and a missing one for an RCLError.
        paths = parameter_files(sys.argv if args is None else args)
        for path in paths:
            read_sections(path)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        _PARAMETER_FILES[rclpy.get_default_context()] = paths
    except ParameterFileError as error:
        print(f'error: {error}', file=sys.stderr)
        return 1
    except rcl_error() as error:
        print(f'error: {_rcl_reason(error)}', file=sys.stderr)
        return 1
    stopping = threading.Event()
    previous = {number: signal.signal(number, lambda *_: stopping.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
    executor = EventsExecutor()
    nodes = []
    status = 0
    try:
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        gc.collect()
        gc.freeze()     # the collector no longer passes over the start-up objects
        while rclpy.ok() and not stopping.is_set() and not (until is not None
                                                            and until(nodes)):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterTypeException, InvalidParameterValueException,
            ParameterError, StartupError) as error:
        print(f'error: {error}', file=sys.stderr)
        status = 1
    finally:
        # The signal handlers stay: a second Ctrl-C must not cut the way to 0 V short.
        for node in reversed(nodes):
            status = max(status, _stop(node, executor))
        # a watchdog thread of faulthandler's, which needs no GIL: the hang held it
        faulthandler.dump_traceback_later(SHUTDOWN_TIMEOUT, exit=True)
        try:
            executor.shutdown()
            rclpy.try_shutdown()
        finally:
            faulthandler.cancel_dump_traceback_later()
            gc.unfreeze()
        for number, handler in previous.items():
            signal.signal(number, handler)
    return status


_PARAMETER_FILES = weakref.WeakKeyDictionary()
"""The --params-file paths of each context that run() initialised."""


def parameter_files_of(context):
    """
    Return the ``--params-file`` paths of the command line that ``context`` started with.

    A context that run() initialised: its command line's; another: those of
    ``sys.argv``, the command line that rclpy.init takes without one.
    """
    try:
        return _PARAMETER_FILES[context]
    except KeyError:
        return parameter_files(sys.argv)


def parameter_files(args):
    """Return the paths that ``args`` (a command line) gives to ``--params-file``."""
    paths = []
    tokens = iter(args)
    ros_arguments = False
    for token in tokens:
        if token == '--ros-args':
            ros_arguments = True
        elif token == '--':
            ros_arguments = False
        elif ros_arguments and token == '--params-file':
            paths.append(next(tokens, ''))
    return paths


def _rcl_reason(error):
    """Return rcl's complaint about the command line in one line."""
    text = str(error)
    parameter_file = re.search(r"params file: '--params-file (.*?)'\. Error: (.*?)(?:, at /|$)",
                               text, re.DOTALL)
    if parameter_file:
        path, reason = parameter_file.groups()
        return f'cannot read parameter file {path}: {" ".join(reason.split())}'
    return 'cannot start ROS: ' + ' '.join(text.split(', at /')[0].split())


def _stop(node, executor):
    """Call the node's stop(), remove and destroy it; return 1 if that failed."""
    try:
        stop = getattr(node, 'stop', None)
        if stop is not None:
            stop()
        executor.remove_node(node)
        node.destroy_node()
    except Exception:  # keep stopping the other nodes, then report
        print(f'error: stopping {node.get_name()} failed:\n{traceback.format_exc()}',
              file=sys.stderr)
        return 1
    return 0
