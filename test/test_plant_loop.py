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

"""hasel_ros.plant_loop: the plant's path from a command to the amplifier, without ROS."""

import math
import threading
import time

import numpy as np
import pytest

from hasel_ros.hardware import protocol
from hasel_ros.hardware.backend import (
    Backend,
    BackendError,
    DeviceInfo,
    Reading,
    Readings,
    SimulatedBackend,
)
from hasel_ros.hardware.emulated_device import Device
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.hardware.timing import scheduling
from hasel_ros.model.actuator import PouchStack
from hasel_ros.plant_loop import (
    CommandSlot,
    FAULT,
    INACTIVE,
    OutsideClock,
    PlantLoop,
    SimulatedTime,
)
from hasel_ros.safety import EMERGENCY_STOP, GuardLimits
from hasel_ros.sampler import Sampler
from hasel_ros.sensing.self_sensing import JointSensing, SelfSensing

PERIOD_NS = 1_000_000
"""1 kHz."""

LIMITS = GuardLimits(max_voltage=6000.0, command_timeout=0.05, slew_rate=0.0)


class Log:
    """Collects (level, message)."""

    def __init__(self):
        self.lines = []

    def info(self, message, throttle=False):
        """Keep an info line."""
        self.lines.append(('info', message))

    def warning(self, message, throttle=False):
        """Keep a warning."""
        self.lines.append(('warning', message))

    def error(self, message, throttle=False):
        """Keep an error."""
        self.lines.append(('error', message))


class Amplifier(Backend):
    """A device that records every voltage it is given; ``fail`` names a method that raises."""

    def __init__(self, count=1, max_voltage=10000.0, fail=()):
        self.count, self.max_voltage, self.fail = count, max_voltage, set(fail)
        self.applied = []
        self.armed = False

    def _maybe_fail(self, name):
        if name in self.fail:
            raise BackendError(f'{name} failed')

    def configure(self):
        """Identify as a 'test amplifier'."""
        self._maybe_fail('configure')
        return DeviceInfo('test amplifier', self.max_voltage)

    def activate(self):
        """Arm."""
        self._maybe_fail('activate')
        self.armed = True

    def deactivate(self):
        """Disarm at 0 V."""
        self.armed = False
        self.applied.append([0.0] * self.count)

    def read(self, time):
        """Return a reading at rest."""
        self._maybe_fail('read')
        return Reading(stroke=0.0, velocity=0.0)

    def read_all(self, time):
        """Return every joint's reading at rest."""
        self._maybe_fail('read')
        return Readings.gather([Reading(0.0, 0.0)] * self.count)

    def apply(self, voltage):
        """Record ``voltage``."""
        self.apply_all([voltage])

    def apply_all(self, voltages):
        """Record ``voltages``."""
        self._maybe_fail('apply')
        self.applied.append(list(voltages))

    def reset(self):
        """Refuse: a device cannot be reset."""
        raise BackendError('not a simulation')


SIMULATED = SimulatedTime(budget=5e-3, catch_up=0.01, command_wait=5e-3)


def active_loop(backend=None, joints=('hasel',), hardware=False, limits=LIMITS,
                simulated=SIMULATED):
    """Return (an active loop, its Log); on simulated time by default, so tests step from 0."""
    log = Log()
    loop = PlantLoop(joints, limits, PERIOD_NS, log, hardware=hardware, simulated=simulated)
    loop.configure(backend or Amplifier(len(joints)), max_voltage=limits.max_voltage)
    loop.activate()
    return loop, log


def run(loop, first, count, every=None, command=None):
    """Step samples first..first+count-1; offer ``command`` every ``every`` samples."""
    samples = []
    for index in range(first, first + count):
        if every and (index - first) % every == 0:
            loop.offer(command)
        samples.append(loop.step(index))
    return samples


def test_inactive_until_activated_and_commands_before_are_stale():
    log = Log()
    loop = PlantLoop(('hasel',), LIMITS, PERIOD_NS, log, simulated=SIMULATED)
    assert INACTIVE in loop.guards.holds and loop.step(0) is None
    backend = Amplifier()
    loop.configure(backend, 6000.0)
    loop.offer([3000.0])
    loop.activate()
    sample = loop.step(1)
    assert sample.applied.tolist() == [0.0]            # the command came before arming
    loop.offer([3000.0])
    assert loop.step(2).applied.tolist() == [3000.0]


def test_a_one_shot_command_is_applied_and_held_until_the_watchdog():
    loop, log = active_loop()
    loop.offer([2000.0])
    samples = run(loop, 0, 80)
    applied = [s.applied[0] for s in samples]
    assert applied[0] == 2000.0
    assert applied[:50] == [2000.0] * 50           # within command_timeout = 50 samples
    assert applied[-1] == 0.0 and loop.guards.watchdog_trips == 1
    assert any('watchdog holds 0 V' in message for _, message in log.lines)


def test_on_an_outside_clock_samples_are_its_times_and_the_watchdog_counts_its_time():
    loop, _ = active_loop(simulated=OutsideClock(most=1.0))
    sampler, samples = Sampler(loop), []
    start = 7000 * PERIOD_NS                        # the clock's first time heard: 7 s
    sampler.follow(start, samples.append)
    loop.offer([2000.0])
    for k in range(1, 41):
        sampler.follow(start + k * PERIOD_NS, samples.append)
    for _ in range(100):                            # paused: it repeats its time
        assert sampler.follow(start + 40 * PERIOD_NS, samples.append) == 0
    assert [sample.stamp_ns for sample in samples] == [start + k * PERIOD_NS for k in range(41)]
    assert [sample.applied[0] for sample in samples[1:]] == [2000.0] * 40
    # command_timeout is 50 periods of the clock after the command's sample (0)
    sampler.follow(start + 60 * PERIOD_NS, samples.append)
    applied = [sample.applied[0] for sample in samples]
    assert applied[41:51] == [2000.0] * 10 and applied[51:] == [0.0] * 10
    assert loop.guards.watchdog_trips == 1


def test_on_an_outside_clock_an_inactive_loop_reads_at_0_volts_and_activation_goes_on():
    loop = PlantLoop(('hasel',), LIMITS, PERIOD_NS, Log(), simulated=OutsideClock(most=1.0))
    loop.configure(Amplifier(), max_voltage=LIMITS.max_voltage)
    sampler, samples = Sampler(loop), []
    for k in range(5):                              # inactive: read at 0 V on the clock
        assert sampler.follow(k * PERIOD_NS, samples.append) == 1
    assert [sample.applied[0] for sample in samples] == [0.0] * 5
    loop.activate()
    sampler.follow(5 * PERIOD_NS, samples.append)
    assert [sample.stamp_ns for sample in samples] == [k * PERIOD_NS for k in range(6)]
    assert loop.time == pytest.approx(5e-3) and sampler.window.missed_total == 0


def test_the_hand_off_loses_no_command_offered_while_a_sample_runs():
    slot = CommandSlot()
    taken = []
    done = threading.Event()

    def sampler():
        """Take commands until the last is taken."""
        while not done.is_set() or slot.waiting:
            command = slot.take()
            if command is not None:
                taken.append(command)

    thread = threading.Thread(target=sampler)
    thread.start()
    for value in range(20000):
        slot.put(value)
    done.set()
    thread.join()
    assert taken[-1] == 19999                       # the last one is never lost
    assert taken == sorted(taken) and len(set(taken)) == len(taken)


def test_limits_clamp_and_a_bad_set_is_refused_whole():
    loop, log = active_loop(joints=('a', 'b'))
    loop.offer([9000.0, -100.0])
    assert loop.step(0).applied.tolist() == [6000.0, -100.0]
    loop.offer([1000.0, math.nan])
    assert loop.step(1).applied.tolist() == [6000.0, -100.0]       # refused: kept
    loop.offer([1000.0])                                           # wrong length
    assert loop.step(2).applied.tolist() == [6000.0, -100.0]
    assert loop.refused_messages == 1
    assert sum(g.counters.refused for g in loop.guards) == 2
    assert sum(g.counters.clamped for g in loop.guards) == 1


def test_slew_limit_ramps_but_a_stop_is_immediate():
    limits = GuardLimits(max_voltage=6000.0, command_timeout=0.05, slew_rate=1e6)
    loop, _ = active_loop(limits=limits)
    applied = [s.applied[0] for s in run(loop, 0, 10, every=1, command=[5000.0])]
    assert applied[:6] == [0.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0]
    loop.emergency_stop(True)
    assert loop.step(10).applied.tolist() == [0.0]


def test_emergency_stop_holds_until_released_and_refuses_commands():
    loop, _ = active_loop(joints=('a', 'b'))
    run(loop, 0, 5, every=1, command=[1000.0, 2000.0])
    loop.emergency_stop(True)
    samples = run(loop, 5, 10, every=1, command=[1000.0, 2000.0])
    assert all(s.applied.tolist() == [0.0, 0.0] for s in samples)
    assert EMERGENCY_STOP in loop.guards.holds
    loop.emergency_stop(False)
    assert loop.step(15).applied.tolist() == [0.0, 0.0]            # 0 V until a new command
    loop.offer([1000.0, 2000.0])
    assert loop.step(16).applied.tolist() == [1000.0, 2000.0]


def test_on_hardware_the_emergency_stop_and_the_watchdog_are_faults():
    backend = Amplifier()
    loop, log = active_loop(backend, hardware=True)
    run(loop, 0, 3, every=1, command=[1000.0])
    loop.emergency_stop(True)
    assert loop.fault.startswith('emergency stop') and not backend.armed
    assert loop.take_fault() and not loop.take_fault()             # once
    loop.deactivate()
    loop.emergency_stop(False)
    loop.activate()
    assert loop.fault == '' and FAULT not in loop.guards.holds
    loop.offer([1000.0])
    samples = run(loop, 10, 80)
    assert loop.fault.startswith('no voltage command') and not backend.armed
    assert samples[-1].applied.tolist() == [0.0] and backend.applied[-1] == [0.0]


@pytest.mark.parametrize('failing', ['read', 'apply'])
def test_a_backend_that_raises_at_every_step_faults_at_0_volts(failing):
    backend = Amplifier()
    loop, log = active_loop(backend, hardware=True)
    loop.offer([3000.0])
    backend.fail.add(failing)
    written = len(backend.applied)
    samples = [loop.step(index) for index in range(5)]
    assert loop.fault == f'backend failed: {failing} failed'
    assert FAULT in loop.guards.holds and not backend.armed
    assert [level for level, _ in log.lines].count('error') == 1
    # After the fault the backend is only read, at 0 V: nothing more is written but the disarm.
    assert backend.applied[written:] == [[0.0]]
    if failing == 'read':
        assert samples == [None] * 5
        assert [level for level, _ in log.lines].count('warning') == 1     # once, not per read
    else:
        assert samples[0] is None and [s.applied.tolist() for s in samples[1:]] == [[0.0]] * 4
    assert loop.last_sample() is None


def test_configure_and_activate_failures_leave_it_inactive():
    loop = PlantLoop(('hasel',), LIMITS, PERIOD_NS, Log())
    with pytest.raises(BackendError, match='configure failed'):
        loop.configure(Amplifier(fail={'configure'}), 6000.0)
    with pytest.raises(BackendError, match='above the device'):
        loop.configure(Amplifier(max_voltage=5000.0), 6000.0)
    assert loop.backend is None
    backend = Amplifier(fail={'activate'})
    loop.configure(backend, 6000.0)
    with pytest.raises(BackendError, match='activate failed'):
        loop.activate()
    assert not loop.active and loop.step(0).applied.tolist() == [0.0]
    assert backend.applied == [[0.0]]           # disarmed after the failure, then only read


def test_inactive_it_reads_at_0_volts_and_a_failing_read_is_logged_once():
    log = Log()
    loop = PlantLoop(('hasel',), LIMITS, PERIOD_NS, log, simulated=SIMULATED)
    backend = Amplifier()
    loop.configure(backend, 6000.0)
    loop.offer([3000.0])
    samples = run(loop, 0, 5, every=1, command=[3000.0])
    assert [s.applied.tolist() for s in samples] == [[0.0]] * 5
    assert [s.stamp_ns for s in samples] == [loop.stamp_ns(k) for k in range(5)]
    assert backend.applied == [] and loop.guards[0].counters.refused == 0   # commands wait
    backend.fail.add('read')
    assert run(loop, 5, 5) == [None] * 5
    assert [line for line in log.lines if line[0] == 'warning'] == [
        ('warning', 'reading at 0 V failed: read failed; no samples until a read succeeds')]
    backend.fail.clear()
    assert loop.step(10).applied.tolist() == [0.0]
    assert log.lines[-1] == ('info', 'reading at 0 V again (it failed: read failed)')
    loop.activate()
    assert loop.step(11).applied.tolist() == [0.0]       # the command from before is stale


def test_the_last_sample_is_0_volts_and_later_commands_are_refused(viscous):
    # A budget of 1 s: the 20 samples of the batch, however busy the machine.
    loop, _ = active_loop(SimulatedBackend([viscous, viscous]), joints=('a', 'b'),
                          simulated=SimulatedTime(budget=1.0, catch_up=0.01, command_wait=5e-3))
    loop.offer([6000.0, 3000.0])
    published = []
    assert Sampler(loop).run_batch(0.0, 20, published.append, commanded=lambda: False) == 20
    assert published[-1].applied.tolist() == [6000.0, 3000.0]
    last = loop.last_sample()
    assert last.applied.tolist() == [0.0, 0.0]
    assert last.stamp_ns == loop.stamp_ns(20)
    loop.offer([6000.0, 6000.0])
    assert loop.step(21).applied.tolist() == [0.0, 0.0]     # only read, at 0 V
    assert np.all(last.readings.stroke > 0.0)       # it had contracted


def test_deactivated_every_simulated_joint_falls_at_0_volts(viscous):
    loop, _ = active_loop(SimulatedBackend([viscous, viscous]), joints=('a', 'b'))
    run(loop, 0, 400, every=10, command=[6000.0, 6000.0])
    loop.deactivate()
    held = [loop.step(index).readings.stroke for index in range(400, 5000)]
    contracted = held[0]
    assert np.all(contracted > 1e-5) and np.all(held[-1] < 0.5 * contracted), held[-1]


def test_real_time_sampling_thread_publishes_until_stopped():
    loop, _ = active_loop(simulated=None)
    published = []
    sampler = Sampler(loop)
    sampler.start(published.append)
    deadline = threading.Event()
    deadline.wait(0.1)
    sampler.stop()
    count = len(published)
    deadline.wait(0.02)
    assert count >= 20 and len(published) == count
    stamps = [sample.stamp_ns for sample in published]
    assert stamps == sorted(stamps)


def test_sampler_priority_is_the_sampling_threads_alone():
    loop, log = active_loop(simulated=None)
    published = []
    sampler = Sampler(loop, priority=1)
    sampler.start(published.append)
    threading.Event().wait(0.05)
    sampler.stop()
    assert published
    assert scheduling() == 'SCHED_OTHER'            # this thread's policy is unchanged
    refused = [message for _, message in log.lines if 'sampler_priority 1 refused' in message]
    # Root (CI) may raise it; a user without the rtprio limit gets a WARN instead.
    assert sampler.scheduling == 'SCHED_FIFO 1' if not refused else sampler.scheduling == (
        'SCHED_OTHER')


def test_a_time_shared_sampler_asks_for_its_own_slice_and_this_thread_keeps_its_own():
    from hasel_ros.hardware import fair_slice
    before = fair_slice.current()
    loop, _log = active_loop(simulated=None)
    published = []
    sampler = Sampler(loop, slice_ns=200_000)
    sampler.start(published.append)
    threading.Event().wait(0.05)
    sampler.stop()
    assert published and fair_slice.current() == before
    # A kernel without custom slices (before 6.12) leaves the policy alone.
    assert sampler.scheduling in ('SCHED_OTHER', 'SCHED_OTHER, slice 0.2 ms')
    if fair_slice.request(300_000):     # this kernel takes them: so did the sampler's thread
        assert sampler.scheduling == 'SCHED_OTHER, slice 0.2 ms'
        assert fair_slice.current() == 300_000
        assert fair_slice.request(before)


class Recorded(Backend):
    """A device on its own clock, replayed: ``arrivals[i]`` new samples come before read i."""

    def __init__(self, samples, arrivals):
        self.samples, self._arrivals = samples, iter(arrivals)
        self._count = 0
        self._unread = ()

    def configure(self):
        """Identify as a 'recorded device'."""
        return DeviceInfo('recorded device', 10000.0)

    def read(self, time):
        """Return the latest sample that came; keep the ones it passed over."""
        start, self._count = self._count, self._count + next(self._arrivals)
        self._unread = tuple(Readings.gather([reading(sample)])
                             for sample in self.samples[start:self._count - 1])
        return reading(self.samples[self._count - 1])

    def unread(self):
        """Return the Readings of the samples the last read passed over."""
        return self._unread

    def apply(self, voltage):
        """Ignore ``voltage``: the recording's voltages were applied already."""


def reading(sample):
    """Return the Reading of a protocol.DeviceSample."""
    return Reading(sample.stroke, 0.0, sample.voltage, sample.current, sample.time)


def device_samples(actuator, rate=200.0):
    """Return an emulated device's samples: 0 V for 1.6 s, then 6 kV, slewed over 6 samples."""
    device = Device(actuator, protocol.Identity(1, 8000.0, 1000.0 * rate, rate, 10.0, 'unit'),
                    monitor=CurrentMonitor(3e-7, 1e-6, seed=2))
    samples = []
    for k in range(int(2.0 * rate)):
        now = k / rate
        command = b'ARM\n' if k == 0 else f'V {6000.0 if now >= 1.6 else 0.0:.1f}\n'.encode()
        device.handle(command, now)
        samples.append(protocol.parse_line(device.tick()))
    return samples


def joint_sensing(actuator, rate=200.0):
    """Return the JointSensing of one self-sensed ``actuator`` sampled at ``rate`` Hz."""
    return JointSensing([SelfSensing(PouchStack(actuator), 1.0 / rate)], [False])


def test_self_sensing_takes_each_device_sample_once_on_the_devices_clock(inertial):
    # The plant reads the latest sample: on a loaded host some come twice, some are
    # passed over (a plant slower than the device passes over every other one). The
    # estimator must see each once, with the device's interval and the voltage the
    # device held over it, as if it had read every one.
    actuator = inertial.with_values(series_resistance=2e7)
    samples = device_samples(actuator)
    arrivals = [1, 0, 2, 1, 3, 0, 0, 1, 1, 4, 1, 2]
    arrivals = (arrivals * len(samples))[:len(samples)]
    while sum(arrivals) > len(samples):
        arrivals.pop()
    loop, _ = active_loop(Recorded(samples, arrivals))
    loop.sensing = joint_sensing(actuator)
    published = [sample for sample in run(loop, 0, len(arrivals)) if sample is not None]
    expected = joint_sensing(actuator)
    by_time = {}
    for sample in samples[:sum(arrivals)]:
        by_time[sample.time] = expected.measure([sample.current], sample.time)[0]
        expected.drive([sample.voltage], [sample.voltage])
    assert len(published) == sum(1 for n in arrivals if n)      # a repeat is not published
    got = [sample.sensed[0].estimate.capacitance for sample in published]
    want = [by_time[sample.readings.time[0]].estimate.capacitance for sample in published]
    assert np.isfinite(got).sum() > 30                           # the step's capacitances
    assert got == pytest.approx(want, rel=1e-12, nan_ok=True)


def sensed_capacitances(actuator, indices, sample_period):
    """Return {index: capacitance, F} of a loop stepped at ``indices``: 6 kV from sample 1600."""
    loop, _ = active_loop(SimulatedBackend(actuator, sample_period=sample_period))
    loop.sensing = joint_sensing(actuator, rate=1e9 / PERIOD_NS)
    capacitances = {}
    for index in indices:
        loop.offer([6000.0 if index >= 1600 else 0.0])
        sample = loop.step(index)
        capacitances[index] = sample.sensed[0].estimate.capacitance
    return capacitances


def test_a_late_read_of_the_simulated_actuator_passes_over_its_monitors_samples(inertial):
    # A real-time plant on a loaded host misses samples, some during the zipping.
    # The simulated monitor samples on its own clock, as a device's does, so the
    # estimator integrates the current of every sample, not one across the gap.
    actuator = inertial.with_values(series_resistance=2e7)
    gaps = [1, 7, 1, 13, 2, 25, 1, 1, 30, 3] * 4
    late = list(range(1601)) + [1600 + sum(gaps[:k + 1]) for k in range(len(gaps))]
    every = sensed_capacitances(actuator, range(late[-1] + 1), PERIOD_NS * 1e-9)
    passed = sensed_capacitances(actuator, late, PERIOD_NS * 1e-9)
    across = sensed_capacitances(actuator, late, None)
    after = [index for index in late[1601:] if math.isfinite(every[index])]
    assert len(after) > 20
    assert [passed[k] for k in after] == pytest.approx([every[k] for k in after], rel=1e-9)
    errors = [abs(across[k] / every[k] - 1.0) for k in after]
    assert max(errors) > 0.01       # without the clock the gaps during the zipping show



def test_a_clamped_command_is_a_warning_with_the_value_asked_and_the_limit():
    loop, log = active_loop()
    loop.offer([1e300])
    assert loop.step(0).applied.tolist() == [LIMITS.max_voltage]
    limit = f'{LIMITS.max_voltage:g}'
    assert log.lines == [('warning', f'clamped voltage command: 1e+300 V clamped to {limit} V '
                                     f'(max_voltage {limit} V)')]
    loop.offer([math.inf])
    assert loop.step(1).applied.tolist() == [LIMITS.max_voltage]    # the last good one stays
    assert log.lines[-1] == ('warning', 'refused voltage command: non-finite or non-numeric '
                                        'command inf')


def test_on_simulated_time_the_watchdog_waits_for_a_late_command_before_it_trips():
    loop = PlantLoop(('hasel',), LIMITS, PERIOD_NS, Log(),
                     simulated=SimulatedTime(budget=1.0, catch_up=1.0, command_wait=0.0,
                                             command_stall=0.2))
    loop.configure(Amplifier(), 6000.0)
    loop.activate()
    sampler = Sampler(loop)

    def batch():
        """Run one batch of at most 30 samples (the watchdog: 50) while a node commands."""
        return sampler.run_batch(0.0, 30, lambda sample: None, commanded=lambda: True)
    loop.offer([1000.0])
    assert [batch(), batch(), batch()] == [30, 20, 0]  # up to the watchdog's trip, then wait
    loop.offer([2000.0])                               # late, but it came
    assert [batch(), batch(), batch()] == [30, 20, 0]
    assert loop.guards.watchdog_trips == 0 and loop.guards[0].output == 2000.0
    time.sleep(0.25)                                   # no command for command_stall
    assert batch() == 30 and loop.guards.watchdog_trips == 1
    assert loop.guards[0].output == 0.0


def test_on_simulated_time_a_batch_up_to_the_watchdog_stops_one_sample_before_its_trip():
    # With the 0.5 s of the presets, a deadline at a command's time + 0.5 s rounds past
    # the sample time for a few commands in a hundred (the sample at the deadline tripped).
    loop = PlantLoop(('hasel',), GuardLimits(max_voltage=6000.0, command_timeout=0.5),
                     PERIOD_NS, Log(),
                     simulated=SimulatedTime(budget=1.0, catch_up=1.0, command_wait=0.0,
                                             command_stall=60.0))
    loop.configure(Amplifier(), 6000.0)
    loop.activate()
    sampler = Sampler(loop)

    def batch(most, commanded=True):
        return sampler.run_batch(0.0, most, lambda sample: None, commanded=lambda: commanded)
    for trips in range(150):
        batch(523 * (trips + 1) - loop.schedule.index, commanded=False)
        loop.offer([1000.0])                           # at sample 523 k's time
        assert batch(1) == 1
        assert batch(1000) > 0 and loop.guards.watchdog_trips == trips, loop.schedule.index
        assert batch(1, commanded=False) == 1 and loop.guards.watchdog_trips == trips + 1
