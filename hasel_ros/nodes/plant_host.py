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
The plant node's view of a PlantLoop in a process of its own (``loop_process: true``).

ChildLoop has the part of hasel_ros.plant_loop.PlantLoop's surface that the
plant node uses (configure, activate, deactivate, cleanup, offer,
emergency_stop, raise_fault, take_fault, set_limits, last_sample, control,
guards, device, active, fault, readings, time, stamp_ns), and runs the loop
in a hasel_ros.loop_process.LoopProcess started at configure (importing
CHILD_MODULES there) and ended at cleanup: voltages and the emergency stop
go through shared memory, strain goals, parts and changes over the pipe.
ChildSampler stands in for the Sampler: the node's timer drains the
loop's samples (``drain``) and publishes each; the diagnostics read the
child's status (at most STATUS_AGE old) and close its timing window there.

The child gone while configured is a fault on the node's side (``take_fault``
logs it as an ERROR once): no more samples, activate refused, and cleanup
then configure starts a new child.  Self-sensing does not run in the child:
a JointSensing is refused (ParameterError).
"""

import copy
import functools
import threading
import time

import numpy as np

from hasel_ros.hardware.backend import BackendError, Readings
from hasel_ros.loop_process import LoopProcess, LoopSpec
from hasel_ros.model.actuator import ParameterError
from hasel_ros.plant_loop import INACTIVE, PlantSample
from hasel_ros.safety import EMERGENCY_STOP, GuardBank

STATUS_AGE = 0.02
"""s a status read from the child is used for before it is read again."""

DRAIN_PERIOD = 0.005
"""s between two drains of the child's samples (each then published)."""

CHILD_MODULES = ('hasel_ros.loop_changes', 'hasel_ros.config.plant_settings')
"""What the child imports at its start for the node's requests: the live changes and reset
(hasel_ros.loop_changes) with the PlantSettings they take.  Imported by the first live change
instead, they made it 135 ms late at load 2-4 (1-5 ms once imported)."""


class ChildLoop:
    """A PlantLoop in a child process, as the plant node sees it (see the module docstring)."""

    simulated = False
    follows_clock = False
    backend = None
    """The backend lives in the child."""

    def __init__(self, joints, limits, voltage_limit, period_ns, log, hardware=False,
                 stamp_origin_ns=0, decode=None, priority=0, slice_ns=0):
        """
        Prepare a loop like PlantLoop(...); its process starts at configure().

        ``voltage_limit`` (V) is the read-only ceiling of the limits' max_voltage,
        which the child checks; ``priority``: SCHED_FIFO of its sampling thread,
        ``slice_ns`` its time slice time-shared (hasel_ros.sampler.Sampler).
        """
        self.joints = tuple(joints)
        self.period_ns = int(period_ns)
        self.hardware, self.log = hardware, log
        self.decode = decode or (lambda command: command)
        self.lock = threading.RLock()
        self.process = None
        self.device = None
        self.failure = ''
        """Why the child ended while configured ('' while it runs)."""
        self.time = 0.0
        """Time of the latest sample drained, s since the loop started."""
        self._limits, self._voltage_limit = limits, float(voltage_limit)
        self._priority, self._slice_ns = int(priority), int(slice_ns)
        self._origin = (int(stamp_origin_ns), time.monotonic_ns())
        self._origin_ns = self._origin[0]   # the child's stamp of sample 0, once it runs
        self._stopped = False           # the emergency stop as latched last
        self._control = None            # the JointControl sent to the child (checks goals)
        self._status, self._status_ns = None, 0
        self.sampler = ChildSampler(self)

    # life ------------------------------------------------------------------------

    def configure(self, backend, max_voltage):
        """Start the child with ``backend`` (an unopened Backend); open it there (DeviceInfo)."""
        spec = LoopSpec(self.joints, self._limits, self._voltage_limit, self.period_ns,
                        # the child builds its own copy of the unopened backend
                        functools.partial(copy.copy, backend), hardware=self.hardware,
                        stamp_origin_ns=self._origin[0], monotonic_ns=self._origin[1],
                        priority=self._priority, slice_ns=self._slice_ns,
                        modules=CHILD_MODULES)
        process = LoopProcess(spec)
        process.emergency_stop(self._stopped)
        try:
            self.device = process.request('configure', max_voltage)
            process.request('parts', self._control, None)
            self._origin_ns = process.request('status')['origin_ns']
        except BaseException:
            process.close()
            raise
        self.process, self.failure, self._status = process, '', None
        return self.device

    def activate(self):
        """Arm the backend in the child; BackendError if it cannot or the child is gone."""
        try:
            if self.failure or self.process is None:
                raise RuntimeError(self.failure or 'not configured')
            self._request('activate')
        except RuntimeError as error:
            raise BackendError(f'{error}; cleanup, then configure to start it again') from None

    def deactivate(self):
        """Hold 0 V and disarm (nothing to do once the child is gone)."""
        self._try('deactivate')

    def cleanup(self):
        """End the child (its last sample at 0 V), closing the backend there."""
        self.sampler.drain()
        process, self.process = self.process, None
        if process is not None:
            process.close()
        self.device, self._status = None, None

    def last_sample(self):
        """End the child, which applies 0 V; return that last sample (a PlantSample) or None."""
        self.sampler.drain()
        process, self.process = self.process, None
        if process is None:
            return None
        process.close()
        self.device, self._status = None, None
        samples = process.final_samples
        return plant_sample(samples[-1]) if samples else None

    # inputs ----------------------------------------------------------------------

    def offer(self, command):
        """Hand the latest command (see PlantLoop.decode) to the child's next sample."""
        if not self._alive():
            return
        voltages = self.decode(command)
        if isinstance(voltages, dict) or len(voltages) != len(self.joints):
            self._try('offer', voltages)        # a joint command, or one the child refuses
        else:
            self.process.offer(voltages)

    def emergency_stop(self, stop):
        """Latch (True) or release (False) the emergency stop from the child's next sample on."""
        self._stopped = bool(stop)
        if self.process is not None:
            self.process.emergency_stop(self._stopped)
        self._status = None

    def raise_fault(self, cause):
        """Hold 0 V and disarm in the child now; the node deactivates (take_fault())."""
        self._try('raise_fault', cause)

    def take_fault(self):
        """Return whether a fault waits for the node to deactivate; the child's end is one."""
        if self.process is None or self.failure:
            return False
        if self.process.failure:
            self.failure = self.process.failure
            self.log.error(f'{self.failure}: no samples; a device holds 0 V by its own '
                           'watchdog; cleanup, then configure to start it again')
            return True
        try:
            return self._request('take_fault')
        except RuntimeError:
            return False                # gone meanwhile: the next check reports it

    def set_limits(self, limits):
        """Give the guards new runtime ``limits`` (in the child from now on)."""
        self._limits = limits
        self._try('set_limits', limits)

    def call(self, function, *arguments):
        """Return ``function(loop, *arguments)`` run in the child (picklable, no ROS)."""
        if self._alive():
            try:
                return self._request('call', function, *arguments)
            except RuntimeError:        # gone meanwhile
                pass
        return function(_Unconfigured(self), *arguments)

    # parts -----------------------------------------------------------------------

    @property
    def control(self):
        """A RemoteControl of the child's JointControl, or None (voltage mode)."""
        return None if self._control is None else RemoteControl(self, self._control)

    @control.setter
    def control(self, control):
        self._control = control
        self._try('parts', control, None)

    @property
    def sensing(self):
        """None: self-sensing does not run in the child."""
        return None

    @sensing.setter
    def sensing(self, sensing):
        if sensing is not None:
            raise ParameterError('loop_process: true does not run self-sensing (the model has '
                                 'series_resistance or current_limit); give loop_process: '
                                 'false')

    # the child's state -----------------------------------------------------------

    def status(self):
        """Return the child's status (a dict, at most STATUS_AGE old), or None without one."""
        if not self._alive():
            return None
        now = time.monotonic_ns()
        if self._status is None or now - self._status_ns > STATUS_AGE * 1e9:
            try:
                self._status, self._status_ns = self._request('status'), now
            except RuntimeError:
                return self._status
        return self._status

    def _field(self, name, default):
        status = self.status()
        return default if status is None else status[name]

    @property
    def active(self):
        """Whether the child's loop is armed."""
        return self._field('active', False)

    @property
    def fault(self):
        """Why the loop holds 0 V after a fault, or the child's end ('' when none)."""
        return self.failure or self._field('fault', '')

    @property
    def guards(self):
        """A copy of the child's GuardBank (a local one, held, without a child)."""
        guards = self._field('guards', None)
        if guards is None:
            guards = GuardBank(self._limits, len(self.joints))
            guards.hold(INACTIVE)
        if self._stopped:
            guards.hold(EMERGENCY_STOP)     # latched here, taken at the child's next sample
        return guards

    readings = property(lambda self: self._field('readings', None),
                        doc='The latest Readings of the child (None before a sample).')
    read_failure = property(lambda self: self._field('read_failure', ''),
                            doc='Why the reads at 0 V fail in the child.')
    refused_messages = property(lambda self: self._field('refused_messages', 0),
                                doc='Commands the child refused whole.')
    refused_reason = property(lambda self: self._field('refused_reason', ''),
                              doc='Why the last of them was refused.')

    def stamp_ns(self, index):
        """Return the stamp of sample ``index``, ns (the child's origin once it runs)."""
        return self._origin_ns + index * self.period_ns

    def _alive(self):
        return self.process is not None and not self.failure and not self.process.failure

    def _request(self, name, *arguments):
        """Return the child's answer to the request; RuntimeError if the child is gone."""
        return self.process.request(name, *arguments)

    def _try(self, name, *arguments, default=None):
        """Return the child's answer to the request, or ``default`` without a child."""
        if not self._alive():
            return default
        try:
            return self._request(name, *arguments)
        except RuntimeError:            # gone meanwhile: take_fault() reports it
            return default


class _Unconfigured:
    """What call() hands a function of the loop while no child runs: no backend."""

    def __init__(self, loop):
        self.joints, self.time, self.lock, self.backend = loop.joints, loop.time, loop.lock, None


class RemoteControl:
    """The node's side of the child's JointControl: checks goals here, offers them there."""

    def __init__(self, loop, control):
        """Offer through ``loop`` (a ChildLoop); check with ``control``, the one sent to it."""
        self._loop, self._control = loop, control
        self.rest_lengths, self.reachable = control.rest_lengths, control.reachable

    def __len__(self):
        """Return the number of joints."""
        return len(self._control)

    def check_setpoint(self, index, strain):
        """Return joint ``index``'s ``strain`` if reachable; ValueError if not."""
        return self._control.check_setpoint(index, strain)

    def offer(self, goal):
        """Hand the child's JointControl ``goal`` (Setpoints or Trajectory) for its next sample."""
        try:
            self._loop._request('goal', goal)
        except RuntimeError as error:
            raise ValueError(str(error)) from None

    def status(self, index, now):
        """Return joint ``index``'s status at ``now`` from the child's control (a dict)."""
        status = self._loop.status()
        control = self._control if status is None or status['control'] is None else (
            status['control'])
        return control.status(index, now)


class ChildSampler:
    """In place of a Sampler: drains the child's samples, which the node's timer publishes."""

    def __init__(self, loop):
        """Drain ``loop`` (a ChildLoop)."""
        self.loop = loop
        self.window = _ChildWindow(loop)
        self._publish = None

    @property
    def scheduling(self):
        """The child's sampling thread's policy."""
        return self.loop._field('scheduling', 'not started')

    def start(self, publish):
        """Publish each of the child's samples from now on with ``publish(PlantSample)``."""
        self._publish = publish

    def stop(self):
        """Publish what the child sampled so far, then no more."""
        self.drain()
        self._publish = None

    def drain(self):
        """Publish the samples the child wrote since the last drain; return how many."""
        process, publish = self.loop.process, self._publish
        if process is None or publish is None:
            return 0
        samples = process.take_samples()
        for sample in samples:
            publish(plant_sample(sample))
        if samples:
            self.loop.time = (samples[-1].stamp_ns - self.loop.stamp_ns(0)) * 1e-9
        return len(samples)


class _ChildWindow:
    """The child's Sampler's TimingWindow, as the diagnostics read it."""

    def __init__(self, loop):
        self._loop = loop

    @property
    def missed_total(self):
        """Deadlines the child's sampler missed since it started."""
        return self._loop._field('missed', 0)

    def close(self, now_ns, period_ns, scale=None):
        """Close the child's diagnostics period: (warn, message, values)."""
        gone = (True, self._loop.failure or 'no loop process: no samples', {})
        return self._loop._try('window', now_ns, period_ns, scale, default=gone)


def plant_sample(sample):
    """Return the PlantSample of a hasel_ros.loop_transport.RingSample."""
    nan = np.full(len(sample.stroke), np.nan)
    return PlantSample(sample.stamp_ns, Readings(sample.stroke, sample.velocity, sample.voltage,
                                                 sample.current, nan), sample.applied)
