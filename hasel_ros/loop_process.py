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
A plant's loop in a process of its own, where no executor of the host can hold it up.

LoopProcess starts hasel_ros.plant_loop's PlantLoop and real-time Sampler in a
child process (multiprocessing's spawn: the host's threads are not copied;
it imports LoopSpec.modules before it reports started) and talks to it
through shared memory, without locks on the sample path:

- samples: a hasel_ros.loop_transport.SampleRing that the loop writes and
  the host drains (take_samples());
- commands: a CommandBox, the latest voltages per joint and the emergency
  stop, which the loop reads after each sample, so that either applies from
  the next sample on;
- the rest over a pipe (LoopProcess.request): configure, activate,
  deactivate, set_limits, parts (the JointControl and JointSensing to
  run), goal (a strain goal for the JointControl), offer (a command that is
  not one voltage per joint: a joint command, or one to refuse), raise_fault,
  take_fault, call (a function of the PlantLoop, picklable, run under its
  lock), window (close the timing window of a diagnostics period), status
  and stop.

The backend, the guards and their limits live in the child: the host sends
them once (LoopSpec) and may change only the runtime limits (set_limits()),
within the read-only ones the child checks itself.  Safety across the split:
the host gone (its pipe closes, or the child's parent changes) or a SIGTERM
to the child brings every output to 0 V at the next sample, closes the
backend and ends the child (Ctrl-C, which reaches the whole process group,
is left to the host, which stops the child in order); a
host that stalls sends no commands, and the guards' watchdog holds 0 V after
command_timeout; the child gone is ``failure`` on the host.  The host creates
and removes the shared memory; if it is killed, multiprocessing's resource
tracker, which the child shares, removes it once the child ends.
"""

from dataclasses import dataclass
import importlib
import multiprocessing
from multiprocessing import shared_memory
import os
import signal
import sys
import threading
import time

import numpy as np

from hasel_ros.loop_transport import SampleRing
from hasel_ros.plant_loop import PlantLoop
from hasel_ros.sampler import Sampler

HOST_LOST = 'host lost'
"""The hold of a loop whose host is gone."""

START_TIMEOUT = 30.0
"""s the host waits for the child to start (imports, the backend's kernels)."""

STOP_TIMEOUT = 5.0
"""s the host waits for the child to bring its outputs to 0 V and end, before killing it."""

_SEQUENCE, _ESTOP, _VOLTAGES = 0, 1, 2      # CommandBox layout (float64 words)


@dataclass(frozen=True)
class LoopSpec:
    """What the child builds its PlantLoop from (picklable)."""

    joints: tuple
    """The joints' names, in the backend's order."""

    limits: object
    """hasel_ros.safety.GuardLimits at start."""

    voltage_limit: float
    """Read-only ceiling of limits.max_voltage, V: set_limits() above it is refused."""

    period_ns: int
    """The sample period, ns."""

    backend: object
    """A picklable callable returning the hasel_ros.hardware.backend.Backend to open."""

    hardware: bool = False
    """Whether the watchdog and the emergency stop are faults (PlantLoop's hardware)."""

    stamp_origin_ns: int = 0
    """The stamp of a sample due at ``monotonic_ns`` (e.g. ROS time then), ns."""

    monotonic_ns: int = 0
    """The monotonic clock when ``stamp_origin_ns`` was taken, ns."""

    priority: int = 0
    """SCHED_FIFO priority of the child's sampling thread (0: time-shared)."""

    slice_ns: int = 0
    """Time-shared, the slice its sampling thread asks for (hasel_ros.sampler.Sampler), ns."""

    modules: tuple = ()
    """Modules the child imports before it reports started: those of the functions and values
    the host will send (imported at the first request instead, they would delay it)."""


class CommandBox:
    """The host's latest voltages per joint and emergency stop, in shared memory (a seqlock)."""

    def __init__(self, memory, joints):
        """Use the segment ``memory`` for ``joints`` joints."""
        self._memory = memory
        self._words = np.ndarray(_VOLTAGES + joints, np.float64, memory.buf)
        self._taken = 0.0
        self._lock = threading.Lock()   # one writer at a time among the host's threads

    @classmethod
    def create(cls, joints):
        """Create an empty box for ``joints`` joints."""
        memory = shared_memory.SharedMemory(create=True, size=8 * (_VOLTAGES + joints))
        box = cls(memory, joints)
        box._words[:] = 0.0
        return box

    @classmethod
    def attach(cls, name, joints):
        """Attach the box named ``name``."""
        return cls(shared_memory.SharedMemory(name=name), joints)

    @property
    def name(self):
        """The segment's name, for attach()."""
        return self._memory.name

    def put(self, voltages):
        """Hand the loop one voltage per joint (V), for its next sample."""
        with self._lock:
            words = self._words
            words[_SEQUENCE] += 1.0         # odd: being written
            words[_VOLTAGES:] = voltages
            words[_SEQUENCE] += 1.0

    def set_emergency_stop(self, stop):
        """Latch (True) or release (False) the emergency stop from the loop's next sample on."""
        self._words[_ESTOP] = 1.0 if stop else 0.0

    @property
    def emergency_stop(self):
        """Whether the host latches the emergency stop."""
        return bool(self._words[_ESTOP])

    def take(self):
        """Return the voltages put since the last take (an array), or None (the loop's side)."""
        words = self._words
        sequence = words[_SEQUENCE]
        if sequence == self._taken or sequence % 2.0:
            return None
        voltages = words[_VOLTAGES:].copy()
        if words[_SEQUENCE] != sequence:
            return None                     # written meanwhile: the next sample takes it
        self._taken = sequence
        return voltages

    def close(self):
        """Detach from the segment."""
        self._words = None
        self._memory.close()

    def unlink(self):
        """Remove the segment (the host, once the loop is gone)."""
        self._memory.unlink()


class _StderrLog:
    """PlantLoop's log in the child: lines on standard error, which it shares with the host."""

    def __init__(self):
        self._last = {}

    def _write(self, level, message, throttle):
        now = time.monotonic()
        if throttle and now - self._last.get(level, -1.0) < 1.0:
            return
        self._last[level] = now
        print(f'[{level}] [plant loop {os.getpid()}]: {message}', file=sys.stderr, flush=True)

    def info(self, message, throttle=False):
        self._write('INFO', message, throttle)

    def warning(self, message, throttle=False):
        self._write('WARN', message, throttle)

    def error(self, message, throttle=False):
        self._write('ERROR', message, throttle)


class _LoopChild:
    """The child's side: a PlantLoop sampled in real time, fed from the CommandBox."""

    def __init__(self, spec, ring_name, box_name, host_pid):
        """Attach the shared memory and build the loop (inactive, at 0 V)."""
        self.spec, self.host_pid = spec, host_pid
        self.log = _StderrLog()
        self.ring = SampleRing.attach(ring_name)
        self.box = CommandBox.attach(box_name, len(spec.joints))
        origin = spec.stamp_origin_ns + time.monotonic_ns() - spec.monotonic_ns
        self.loop = PlantLoop(spec.joints, spec.limits, spec.period_ns, self.log,
                              hardware=spec.hardware, stamp_origin_ns=origin)
        self.sampler = Sampler(self.loop, spec.priority, spec.slice_ns)
        self.host_lost = threading.Event()
        self.terminated = threading.Event()
        """SIGTERM came: the loop ends at 0 V."""
        self._stopped = False           # the emergency stop as last read

    def host_gone(self):
        """Return whether the host is gone (this process has another parent now)."""
        if os.getppid() != self.host_pid:
            self.host_lost.set()
        return self.host_lost.is_set()

    def publish(self, sample):
        """Write ``sample`` into the ring, then take the host's inputs for the next sample."""
        _write(self.ring, sample)
        self.take_inputs()

    def take_inputs(self):
        """Take the emergency stop and the latest voltages; hold 0 V at once if the host went."""
        loop = self.loop
        if self.host_gone():
            loop.guards.hold(HOST_LOST)
            return
        if self.box.emergency_stop != self._stopped:
            self._stopped = self.box.emergency_stop
            loop.emergency_stop(self._stopped)
        voltages = self.box.take()
        if voltages is not None:
            loop.offer(voltages)

    def status(self):
        """Return what the host reports of the loop, a dict (the guards and control copied)."""
        loop, window = self.loop, self.sampler.window
        with loop.lock:
            return {'active': loop.active, 'fault': loop.fault, 'holds': loop.guards.holds,
                    'outputs': loop.guards.outputs,
                    'watchdog_trips': loop.guards.watchdog_trips,
                    'samples': window.samples_total, 'missed': window.missed_total,
                    'time': loop.time, 'device': loop.device, 'guards': loop.guards,
                    'control': loop.control, 'readings': loop.readings,
                    'read_failure': loop.read_failure,
                    'refused_messages': loop.refused_messages,
                    'refused_reason': loop.refused_reason, 'origin_ns': loop.stamp_ns(0),
                    'scheduling': self.sampler.scheduling}

    def run_part(self, request, *arguments):
        """Run a request on the loop's parts, commands or faults; return its answer."""
        loop = self.loop
        if request == 'parts':
            with loop.lock:
                loop.control, loop.sensing = arguments
            return None
        if request == 'goal':
            if loop.control is None:
                raise ValueError('a strain goal needs control_mode strain')
            return loop.control.offer(arguments[0])
        if request == 'offer':
            return loop.offer(arguments[0])
        if request == 'raise_fault':
            return loop.raise_fault(arguments[0])
        if request == 'take_fault':
            return loop.take_fault()
        if request == 'call':
            function, *rest = arguments
            with loop.lock:
                return function(loop, *rest)
        if request == 'window':
            return self.sampler.window.close(*arguments)
        if request == 'status':
            return self.status()
        raise ValueError(f'unknown request {request!r}')

    def run(self, request, *arguments):
        """Run one of the host's requests; return its answer."""
        loop = self.loop
        if request == 'configure':
            return loop.configure(self.spec.backend(), arguments[0])
        if request == 'activate':
            self.take_inputs()              # an emergency stop latched before
            loop.activate()
            self.sampler.start(self.publish)
            return None
        if request == 'deactivate':
            self.sampler.stop()
            loop.deactivate()
            return None
        if request == 'set_limits':
            limits = arguments[0]
            if limits.max_voltage > self.spec.voltage_limit:
                raise ValueError(f'max_voltage {limits.max_voltage:g} V is above '
                                 f'voltage_limit {self.spec.voltage_limit:g} V')
            loop.guards.set_limits(limits)
            return None
        return self.run_part(request, *arguments)

    def serve(self, connection):
        """Answer the host's requests until it stops the loop or goes."""
        connection.send(('started', None))
        try:
            while not (self.host_gone() or self.terminated.is_set()):
                if not connection.poll(0.05):
                    continue
                request, *arguments = connection.recv()
                if request == 'stop':
                    break
                try:
                    connection.send(('ok', self.run(request, *arguments)))
                except Exception as error:  # the host raises it in its own process
                    connection.send(('error', error))
        except (EOFError, OSError):         # the host's end of the pipe closed: it is gone
            self.host_lost.set()

    def stop(self):
        """Stop sampling, apply 0 V (one last sample) and close the backend."""
        loop = self.loop
        if self.host_lost.is_set():
            loop.guards.hold(HOST_LOST)
            self.log.error('the host process is gone: every output to 0 V')
        self.sampler.stop()
        last = loop.last_sample()
        if last is not None:
            _write(self.ring, last)
        loop.deactivate()
        loop.cleanup()
        if self.host_lost.is_set() or self.terminated.is_set():
            self.log.info(f'{"host gone" if self.host_lost.is_set() else "SIGTERM"}: '
                          'stopped at 0 V')


def _write(ring, sample):
    """Write a PlantSample into ``ring``."""
    readings = sample.readings
    ring.write(sample.stamp_ns, readings.stroke, readings.velocity, sample.applied,
               readings.voltage, readings.current)


def _child(spec, ring_name, box_name, connection, host_pid):
    """Run the loop in the child until the host stops it, goes, or SIGTERM ends it."""
    # Ctrl-C reaches the terminal's whole process group: the host stops the
    # loop in order.  SIGTERM to the child alone ends it at 0 V, as the host's
    # death does.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for module in spec.modules:
        importlib.import_module(module)
    child = _LoopChild(spec, ring_name, box_name, host_pid)
    signal.signal(signal.SIGTERM, lambda number, frame: child.terminated.set())
    child.serve(connection)
    child.stop()
    if not (child.host_lost.is_set() or child.terminated.is_set()):
        connection.send(('ok', child.status()))
    child.ring.close()
    child.box.close()


class LoopProcess:
    """The host's side of a PlantLoop in a child process (see the module's docstring)."""

    def __init__(self, spec):
        """Create the shared memory and start the child; RuntimeError if it does not start."""
        self.spec = spec
        self.ring = SampleRing.create(len(spec.joints))
        self.box = CommandBox.create(len(spec.joints))
        context = multiprocessing.get_context('spawn')
        self._connection, child_end = context.Pipe()
        self._lock = threading.Lock()       # one request at a time
        self.process = context.Process(
            target=_child, args=(spec, self.ring.name, self.box.name, child_end, os.getpid()),
            name='plant loop', daemon=True)
        self.process.start()
        child_end.close()
        self._closed = False
        self.final_samples = []
        """The samples the ring held unread when close() removed it (the last at 0 V)."""
        deadline = time.monotonic() + START_TIMEOUT
        while not self._connection.poll(0.05):
            if not self.process.is_alive() or time.monotonic() > deadline:
                self.close()
                raise RuntimeError('the plant loop process did not start (see its log)')
        self._connection.recv()

    @property
    def failure(self):
        """Why the child is gone while it should run ('' while it runs, or after close())."""
        if self._closed or self.process.is_alive():
            return ''
        return f'the plant loop process ended (exit code {self.process.exitcode})'

    def request(self, name, *arguments):
        """Run the request ``name`` (see the module docstring) in the child; return its answer."""
        with self._lock:
            if self.failure:
                raise RuntimeError(self.failure)
            try:
                self._connection.send((name, *arguments))
                answer, value = self._connection.recv()
            except (EOFError, OSError):
                raise RuntimeError(self.failure or 'the plant loop process is gone') from None
        if answer == 'error':
            raise value
        return value

    def offer(self, voltages):
        """Hand one voltage per joint (V) to the loop's next sample."""
        self.box.put(voltages)

    def emergency_stop(self, stop):
        """Latch (True) or release (False) the emergency stop from the loop's next sample on."""
        self.box.set_emergency_stop(stop)

    def set_limits(self, limits):
        """Give the guards new runtime ``limits``; ValueError above the read-only voltage_limit."""
        self.request('set_limits', limits)

    def take_samples(self):
        """Return the samples written since the last call (RingSamples), oldest first."""
        return self.ring.read_new()

    def close(self):
        """Stop the loop (its last sample at 0 V), end the child and remove the shared memory."""
        if self._closed:
            return None
        status = None
        with self._lock:
            if self.process.is_alive():
                try:
                    self._connection.send(('stop',))
                    if self._connection.poll(STOP_TIMEOUT):
                        status = self._connection.recv()[1]
                except (EOFError, OSError):
                    pass
            self.process.join(STOP_TIMEOUT)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
            self._connection.close()
            self._closed = True
        self.final_samples = self.ring.read_new()
        for segment in (self.ring, self.box):
            segment.close()
            segment.unlink()
        return status
