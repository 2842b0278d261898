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
The plant's loop without ROS: the path a voltage takes to the amplifier.

As ros2_control's controller manager hosts the hardware, PlantLoop owns the
backend (configure, activate, read, apply, deactivate, cleanup), the joints'
guards (hasel_ros.safety.GuardBank), the sample schedule and stamps, the
hand-off of the latest command from any thread to the sampler, the
watchdog, the holds (emergency stop, not active, fault) and the fault path,
and runs read -> guard -> write once per sample (``step``).  The plant node
(hasel_ros.nodes.plant) only hosts it: parameters, topics, services,
lifecycle transitions and diagnostics.  Every method takes the loop's lock.
A Sampler (hasel_ros.sampler) takes the samples.

A fault (a backend that raises, the watchdog on hardware, an emergency stop
on hardware) holds 0 V at once, disarms the device and sets ``fault``; the
host then deactivates, and only ``activate()`` clears it.  Configured but
not active (also after a fault), each sample only reads the backend, which
holds 0 V, disarmed: the samples go on, with 0 V applied, as ros2_control
reads a hardware component's states while it is inactive.
"""

from collections import deque
from dataclasses import dataclass
import math
import sys
import threading
import time

import numpy as np

from hasel_ros.control.joint_control import STOP
from hasel_ros.hardware.backend import BackendError
from hasel_ros.hardware.device_clock import DeviceClock
from hasel_ros.hardware.timing import ClockSchedule, RealTimeSchedule, SimulatedSchedule
from hasel_ros.model.simulator import SimulationError
from hasel_ros.safety import EMERGENCY_STOP, GuardBank

INACTIVE = 'not active'
FAULT = 'fault'
"""Holds of the plant's guards besides the emergency stop."""


@dataclass(frozen=True)
class SimulatedTime:
    """How the loop runs on simulated time (doc/nodes.md): batches sized by real time."""

    budget: float
    """Real seconds that one batch may take, s."""

    catch_up: float
    """Real seconds' worth of samples at the time scale that one batch catches up, s."""

    command_wait: float
    """Real seconds a batch waits for a command in answer to the previous batch's clock, s."""

    command_stall: float = None
    """Real seconds a batch waits for a command before the watchdog may trip, s (default:
    command_wait): a commander that lags in real time is not silent in simulated time."""


@dataclass(frozen=True)
class OutsideClock:
    """How the loop follows a clock that another node publishes (doc/nodes.md)."""

    most: float
    """Longest step of the clock sampled period by period, s; a longer one is one sample."""


@dataclass(frozen=True)
class PlantSample:
    """One sample to publish: stamped, with every joint's reading and applied voltage."""

    stamp_ns: int
    """The sample's stamp: ROS time, ns (on the device's clock where it has one)."""

    readings: object
    """hasel_ros.hardware.backend.Readings of every joint."""

    applied: np.ndarray
    """The voltage applied from this sample on, per joint, V."""

    sensed: tuple = None
    """Each joint's hasel_ros.sensing.self_sensing.SensedStrain (None: not self-sensed)."""

    probes: np.ndarray = None
    """The self-sensing probe's voltage in each applied one, V (None: no probe)."""


class CommandSlot:
    """The latest command, handed from any thread to the sampler: none is lost, none read twice."""

    def __init__(self):
        """Start empty."""
        self._slot = deque(maxlen=1)    # append and popleft are atomic

    def put(self, command):
        """Keep ``command`` (anything) in place of one not taken yet."""
        self._slot.append(command)

    def take(self):
        """Return the latest command not taken yet, or None."""
        try:
            return self._slot.popleft()
        except IndexError:
            return None

    def clear(self):
        """Drop a command not taken yet."""
        self._slot.clear()

    @property
    def waiting(self):
        """Whether a command waits to be taken."""
        return bool(self._slot)


class PlantLoop:
    """Sample by sample: take the latest command, read, guard, apply; faults hold 0 V."""

    def __init__(self, joints, limits, period_ns, log, hardware=False, simulated=None,
                 stamp_origin_ns=0, decode=None):
        """
        Start inactive at 0 V, with no backend.

        ``joints`` names the joints (in the order of the backend's actuators);
        ``limits`` (hasel_ros.safety.GuardLimits) bound each; ``period_ns``
        is the sample period.  ``log`` has info, warning and error taking
        (message, throttle=False).  On ``hardware`` the watchdog and an
        emergency stop are faults.  ``simulated`` (SimulatedTime) runs on
        simulated time in batches, (OutsideClock) on the times of another
        node's clock, else on the steady clock.  Stamps are
        ``stamp_origin_ns + index * period_ns``, on an outside clock its
        time of the sample.  ``decode(command)`` turns
        a command given to offer() into one voltage per joint (V), or raises
        ValueError; default: the command is that sequence.
        """
        self.joints = tuple(joints)
        self.guards = GuardBank(limits, len(self.joints))
        self.guards.hold(INACTIVE)
        self.period_ns = int(period_ns)
        self.hardware = hardware
        self.simulated = simulated is not None
        self.follows_clock = isinstance(simulated, OutsideClock)
        self.log = log
        self.decode = decode or (lambda command: command)
        """Turns a command given to offer() into one voltage per joint (V); ValueError."""
        self.backend = None
        self.device = None
        self.fault = ''
        """Why the loop holds 0 V after a fault ('' when none); cleared by activate()."""
        self.fault_pending = False
        """A fault the host has not deactivated for yet (see take_fault())."""
        self.active = False
        self.time = 0.0
        """Time of the latest sample, s since the loop started."""
        self.readings = None
        """The latest Readings (None before the first sample)."""
        self.refused_messages = 0
        """Commands refused whole: decode() refused them, or control_mode is strain."""
        self.refused_reason = ''
        """Why the last of them was refused."""
        self.read_failure = ''
        """Why the reads at 0 V (inactive) began to fail ('' while they succeed)."""
        self._commands = CommandSlot()
        self._stamp_origin_ns = int(stamp_origin_ns)
        self.device_clock = DeviceClock()
        self.control = None
        """hasel_ros.control.joint_control.JointControl in control_mode strain, else None."""
        self.sensing = None
        """hasel_ros.sensing.self_sensing.JointSensing of the self-sensed joints, else None."""
        self.schedule = _schedule(self.period_ns, simulated)
        self.lock = threading.RLock()

    # backend life ------------------------------------------------------------

    def configure(self, backend, max_voltage):
        """
        Open and identify ``backend``; return its DeviceInfo, or raise BackendError.

        Refused (the backend closed again) if ``max_voltage`` (V) is above the device's.
        """
        try:
            device = backend.configure()
            if max_voltage > device.max_voltage:
                raise BackendError(f"max_voltage {max_voltage:g} V is above the device's "
                                   f'limit of {device.max_voltage:g} V ({device.name})')
        except Exception:
            _cleanup_quietly(backend, self.log)
            raise
        with self.lock:
            self.backend, self.device = backend, device
        return device

    def activate(self):
        """Arm the backend, clear a fault and accept commands; BackendError if it cannot."""
        if self.hardware and EMERGENCY_STOP in self.guards.holds:
            raise BackendError('the emergency stop is latched')
        with self.lock:                 # the Sampler reads the inactive backend meanwhile
            try:
                self.backend.activate()
            except Exception as error:
                raise BackendError(_disarmed_after(self.backend, error)) from error
            self.fault, self.fault_pending = '', False
            self._commands.clear()      # a command or goal from before arming is stale
            for part in filter(None, (self.control, self.sensing)):  # goals, charge from before
                part.reset()
            self.guards.release(FAULT)
            self.guards.release(INACTIVE)
            self.schedule.index = max(self.schedule.index, _due_index(self))
            self.time = self.schedule.index * self.period_ns * 1e-9
            self.active = True

    def deactivate(self):
        """Hold 0 V and disarm (stop the Sampler first)."""
        with self.lock:
            self.active = False
            self.guards.hold(INACTIVE)
            if self.backend is not None:
                try:
                    self.backend.deactivate()
                except BackendError as error:
                    self.log.error(f'disarming failed: {error}')
            if self.hardware and self.sensing is not None:
                self.sensing.reset()    # a disarm may drop samples: their charge is unknown

    def cleanup(self):
        """Close the backend at 0 V (a failure is logged)."""
        with self.lock:
            backend, self.backend = self.backend, None
        if backend is not None:
            _cleanup_quietly(backend, self.log)

    def offer(self, command):
        """Hand the latest command (see decode) to the next sample; from any thread."""
        self._commands.put(command)

    @property
    def command_waiting(self):
        """Whether a command (or in strain mode a goal) waits for the next sample."""
        return self._commands.waiting or (self.control is not None and self.control.waiting)

    def emergency_stop(self, stop):
        """Latch (True) or release (False) the emergency stop; on hardware, latching faults."""
        with self.lock:
            if stop:
                self.guards.hold(EMERGENCY_STOP)
                if self.hardware and self.active:
                    self.raise_fault('emergency stop: disarmed; activate to re-arm after it is '
                                     'released')
            else:
                self.guards.release(EMERGENCY_STOP)

    def set_limits(self, limits):
        """Give the guards new runtime ``limits`` (GuardLimits); the caller holds the lock."""
        self.guards.set_limits(limits)

    def call(self, function, *arguments):
        """Return ``function(self, *arguments)``; the function takes the lock it needs."""
        return function(self, *arguments)

    def raise_fault(self, cause):
        """Hold 0 V and disarm now; the host deactivates (take_fault())."""
        with self.lock:
            if self.fault:
                return
            self.fault, self.fault_pending = cause, True
            self.guards.hold(FAULT)
            if self.backend is not None:
                try:
                    self.backend.deactivate()
                except BackendError as error:
                    cause = f'{cause}; disarming failed too: {error}'
            self.log.error(f'{cause}: holding 0 V')

    def take_fault(self):
        """Return whether a fault waits for the host to deactivate (once per fault)."""
        with self.lock:
            pending, self.fault_pending = self.fault_pending and self.active, False
            return pending

    # the loop --------------------------------------------------------------------

    def step(self, index):
        """
        Take sample ``index``: the latest command, read, guard, apply; return its PlantSample.

        Configured but not active, or after a fault, the sample is only read
        (read_at_zero()).  None when nothing is to be published: no backend, a
        read that failed, or a device with a clock that has no new sample.
        """
        with self.lock:
            sample_time = index * self.period_ns * 1e-9
            if self.active:
                self._take_command()    # inactive: a command waits, stale at activate()
            if self.backend is None:
                return None
            if self.fault or not self.active:
                return read_at_zero(self, index)
            try:
                readings = self.backend.read_all(sample_time)
                fresh = self.device_clock.fresh(float(readings.time[0]))
                sensed = take_feedback(self, sample_time, readings, fresh)
                applied = self._guarded_voltages(sample_time)
                if applied is None:
                    return None
                apply_outputs(self, applied)
                if self.sensing is not None and fresh:
                    self.sensing.drive(readings.voltage, applied, self.guards.probes)
            except (BackendError, SimulationError) as error:
                self.raise_fault(f'{"backend" if self.hardware else "simulation"} failed: '
                                 f'{error}')
                return None
            self.time, self.readings = sample_time, readings
            stamp_ns = self.device_clock.stamp_ns(self.stamp_ns(index), float(readings.time[0]))
            if stamp_ns is None:
                return None
            probes = np.array(self.guards.probes) if _probing(self.sensing) else None
            return PlantSample(stamp_ns, readings, np.array(applied), sensed, probes)

    def _take_command(self):
        command = self._commands.take()
        if command is not None:
            guard_command(self, command)

    def _guarded_voltages(self, sample_time):
        """Return the guards' voltages (probes in) at ``sample_time``; None on a watchdog fault."""
        voltages = self.guards.update(sample_time, _probes(self.sensing, sample_time))
        if self.guards.tripped:
            message = (f'no {"voltage command" if self.control is None else "strain goal"} '
                       f'for over {self.guards.limits.command_timeout:g} s '
                       f'at t = {sample_time:.3f} s: watchdog holds 0 V')
            if self.hardware:
                self.raise_fault(message + ', disarmed; activate to re-arm')
                return None
            self.log.warning(message)
        return voltages

    def stamp_ns(self, index):
        """Return the stamp of sample ``index``, ns."""
        if self.follows_clock:
            return self.schedule.stamp_ns(index)
        return self._stamp_origin_ns + index * self.period_ns

    def last_sample(self):
        """
        Shut the guards (0 V for good), apply 0 V and return that as one last PlantSample.

        None without a backend or after a fault.  Stop the Sampler first.
        """
        with self.lock:
            self.guards.shutdown()
            self.active = False
            if self.backend is None or self.fault:
                return None
            zeros = np.zeros(len(self.joints))
            try:
                apply_outputs(self, zeros)
                index = self.schedule.index + 1
                readings = self.backend.read_all(index * self.period_ns * 1e-9)
            except (BackendError, SimulationError) as error:
                self.log.error(f'last sample failed: {error}')
                return None
            stamp_ns = self.device_clock.last_stamp_ns(self.stamp_ns(index),
                                                       float(readings.time[0]))
            return PlantSample(stamp_ns, readings, zeros)


def _schedule(period_ns, simulated):
    """Return the schedule of a loop on ``simulated``'s time (see PlantLoop), from now."""
    if isinstance(simulated, OutsideClock):
        return ClockSchedule(period_ns, simulated.most * 1e9)
    if simulated is not None:
        stall = simulated.command_stall or simulated.command_wait
        return SimulatedSchedule(period_ns, time.monotonic_ns(), simulated.budget * 1e9,
                                 simulated.catch_up * 1e9, simulated.command_wait * 1e9,
                                 stall * 1e9)
    return RealTimeSchedule(period_ns, time.monotonic_ns())


def apply_outputs(loop, applied):
    """
    Apply the guards' outputs ``applied`` (V) to a PlantLoop's backend.

    A joint with a separate sensing electrode pair (doc/self_sensing.md)
    drives its output less the probe, and its strip holds the probe.
    """
    if loop.sensing is None or not loop.sensing.separate:
        loop.backend.apply_all(applied)
        return
    drives, strips = loop.sensing.outputs(applied, loop.guards.probes)
    loop.backend.apply_all(drives)
    loop.backend.apply_sensing(strips)


def _probes(sensing, sample_time):
    """
    Return each joint's self-sensing probe at ``sample_time`` (V), or None without one.

    ``sensing``: a JointSensing or None.  A probe goes through its joint's
    guard (hasel_ros.safety.VoltageGuard.update): within max_voltage and the
    slew limit, 0 V while held.
    """
    return sensing.probe_voltages(sample_time) if _probing(sensing) else None


def _probing(sensing):
    """Return whether a JointSensing (or None) probes any joint."""
    return sensing is not None and sensing.probing


def read_at_zero(loop, index):
    """
    Read sample ``index`` of a PlantLoop's backend, which holds 0 V (inactive, or a fault).

    Nothing is written to the backend.  Return the PlantSample, with 0 V
    applied, or None; a failing read is logged once (a warning) until a
    read succeeds again (``loop.read_failure``).
    """
    with loop.lock:
        sample_time = index * loop.period_ns * 1e-9
        zeros = np.zeros(len(loop.joints))
        try:
            readings = loop.backend.read_all(sample_time)
            fresh = loop.device_clock.fresh(float(readings.time[0]))
            sensed = sense(loop, sample_time, readings, fresh, zeros)
        except (BackendError, SimulationError) as error:
            if not loop.read_failure:     # the cause, not what follows from it
                loop.read_failure = str(error)
                loop.log.warning(f'reading at 0 V failed: {error}; no samples until a read '
                                 'succeeds')
            return None
        if loop.read_failure:
            loop.log.info(f'reading at 0 V again (it failed: {loop.read_failure})')
            loop.read_failure = ''
        if loop.sensing is not None and fresh:
            loop.sensing.drive(readings.voltage, zeros)
        loop.time, loop.readings = sample_time, readings
        stamp_ns = loop.device_clock.stamp_ns(loop.stamp_ns(index), float(readings.time[0]))
        if stamp_ns is None:
            return None
        return PlantSample(stamp_ns, readings, zeros, sensed)


def guard_command(loop, command):
    """
    Offer a PlantLoop's latest ``command`` (see PlantLoop.decode) to its guards.

    A command refused whole (not one voltage per joint, or control_mode
    strain) is counted; refusals and clamps are warnings, at most once a second.
    """
    try:
        if loop.control is not None:
            raise ValueError('control_mode is strain (send strain setpoints, trajectories '
                             'or joint commands)')
        voltages = loop.decode(command)
        offer = loop.guards.command_some if isinstance(voltages, dict) else loop.guards.command
        clamped = [guard.counters.clamped for guard in loop.guards]
        refusals = offer(voltages, loop.time)
    except ValueError as error:     # not one voltage per joint, or strain mode
        loop.refused_messages += 1
        loop.refused_reason = str(error)
        loop.log.warning(f'refused voltage command: {error}', throttle=True)
        return
    clamps = [(joint, guard.counters.last_clamp) for joint, guard, count
              in zip(loop.joints, loop.guards, clamped) if guard.counters.clamped > count]
    if refusals:
        loop.log.warning(f'refused voltage command: {refusals[0]}', throttle=True)
    elif clamps:
        joint, clamp = clamps[0]
        which = f' of {joint}' if len(loop.joints) > 1 else ''
        loop.log.warning(f'clamped voltage command{which}: {clamp}', throttle=True)


def samples_before_watchdog(loop):
    """Return how many samples a PlantLoop takes before its watchdog trips (maxsize: never)."""
    last = last_sample_before_watchdog(loop)
    return sys.maxsize if last is None else last - loop.schedule.index


def last_sample_before_watchdog(loop):
    """Return the index of a PlantLoop's last sample before its watchdog trips (None: never)."""
    deadline = loop.guards.watchdog_deadline
    if not (loop.active and math.isfinite(deadline)):
        return None
    last = math.floor(deadline * 1e9 / loop.period_ns)
    if last * loop.period_ns * 1e-9 > deadline:    # its time as PlantLoop.step rounds it
        last -= 1
    return last


def _due_index(loop):
    """Return the index of the sample due now (on simulated time: the next one)."""
    if loop.follows_clock:
        return loop.schedule.due_index()
    if loop.simulated:
        return loop.schedule.index
    return (time.monotonic_ns() - loop.schedule.start_ns) // loop.period_ns


def take_feedback(loop, sample_time, readings, fresh=True):
    """
    Give a PlantLoop's sensing and control the sample ``readings``.

    Return the joints' SensedStrains (a tuple), or None without self-sensing.
    Sensing measures each of a device's samples once, on the device's clock
    where it has one: not a repeat of the last one (``fresh`` False), and
    every sample the device sent since the last read (Backend.unread()),
    for its current belongs to the device's sample interval, under the
    voltage the device reported at the sample before.
    """
    sensed = sense(loop, sample_time, readings, fresh)
    if loop.control is not None:
        offer_control(loop.control, loop.guards, sample_time, readings, loop.sensing)
    return sensed


def sense(loop, sample_time, readings, fresh=True, outputs=None):
    """
    Give a PlantLoop's sensing the sample ``readings`` (see take_feedback); its SensedStrains.

    ``outputs``: the voltages held meanwhile, V (default: the guards' outputs).
    """
    if loop.sensing is None:
        return None
    if fresh:
        probes = None
        if outputs is None:
            outputs, probes = loop.guards.outputs, loop.guards.probes
        for passed in loop.backend.unread():     # the samples between two reads
            loop.sensing.measure(passed.current, _sample_clock(passed, sample_time))
            loop.sensing.drive(passed.voltage, outputs, probes)
        loop.sensing.measure(readings.current, _sample_clock(readings, sample_time))
    return tuple(loop.sensing.latest)


def _sample_clock(readings, sample_time):
    """Return the device's time of ``readings``, s, or the plant's ``sample_time`` without one."""
    device_time = float(readings.time[0])
    return device_time if math.isfinite(device_time) else sample_time


def offer_control(control, guards, sample_time, readings, sensing=None):
    """
    Offer a JointControl's outputs on the sample ``readings`` to ``guards``, a GuardBank.

    A joint whose feedback is the capacitance (``sensing``, a JointSensing)
    is measured by its sensed strain, its rate by difference, taken its
    lag (the lock-in's) before the sample.
    """
    strokes, velocities = readings.stroke, readings.velocity
    measured_at = None
    if sensing is not None and any(sensing.feedback):
        strokes = sensing.strains(strokes / control.rest_lengths) * control.rest_lengths
        velocities = np.where(sensing.feedback, math.nan, velocities)
        measured_at = [sample_time - lag for lag in sensing.lags()]
    outputs = control.step(sample_time, strokes, velocities,
                           [output - probe for output, probe in zip(guards.outputs,
                                                                    guards.probes)],
                           guards.held, measured_at)
    times = control.command_times()
    guards.command_each([None if output is STOP else output for output in outputs], times)
    for guard, output, since in zip(guards, outputs, times):
        if output is STOP:
            guard.stop(since)


def _disarmed_after(backend, error):
    """Disarm ``backend`` at 0 V after its activation failed with ``error``; return the cause."""
    cause = str(error) if isinstance(error, BackendError) else f'{type(error).__name__}: {error}'
    try:
        backend.deactivate()
    except Exception as disarming:  # noqa: BLE001 (reported in the cause)
        cause += f'; disarming failed too: {disarming}'
    return cause


def _cleanup_quietly(backend, log):
    """Close ``backend`` at 0 V; a failure is logged, not raised."""
    try:
        backend.cleanup()
    except (BackendError, OSError) as error:
        log.error(f'closing the device failed: {error}')
