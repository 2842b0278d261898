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
Sampler: takes a PlantLoop's samples, in real time, in batches, or on another node's clock.

In real time in a thread of its own on the steady clock (at a SCHED_FIFO
priority if given); on simulated time in batches that the host starts, the
batch sized by real time and by the commands that answer the previous
batch; on a clock that another node publishes as that clock advances (the
host hands it each time).  Each sample is hasel_ros.plant_loop.PlantLoop.step.
"""

import os
import sys
import threading
import time

from hasel_ros.hardware import fair_slice
from hasel_ros.hardware.timing import scheduling, TimingWindow
from hasel_ros.plant_loop import samples_before_watchdog
from hasel_ros.sample_span import can_span, step_span

SPAN_MOST = 250
"""The most simulated samples in one run of the model (hasel_ros.sample_span); between runs
a batch looks at its real-time budget."""

GIL_SWITCH_INTERVAL = 1e-4
"""s a thread may hold the GIL while the sampler waits for it (Python's default: 5 ms)."""


class Sampler:
    """
    Takes a PlantLoop's samples: on the steady clock in a thread of its own, or in batches.

    ``window`` (hasel_ros.hardware.timing.TimingWindow) counts them for diagnostics;
    ``scheduling`` names the sampling thread's policy (and its own slice, if it has one).
    """

    def __init__(self, loop, priority=0, slice_ns=0):
        """
        Sample ``loop``; the real-time thread at SCHED_FIFO ``priority`` (0: time-shared).

        Time-shared, the thread asks the fair scheduler for a slice of
        ``slice_ns`` (hasel_ros.hardware.fair_slice; 0: the kernel's default).
        """
        self.loop = loop
        self.priority = int(priority)
        self.slice_ns = int(slice_ns)
        self.window = TimingWindow(time.monotonic_ns())
        self.scheduling = scheduling()      # of the thread that samples
        self._stopping = threading.Event()
        self._thread = None

    # real time ------------------------------------------------------------------

    def start(self, publish):
        """Sample at every deadline of the steady clock, calling ``publish(PlantSample)``."""
        # The sampler must get the GIL within a small part of a period, even
        # while another thread is busy (a flood of commands).
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL))
        self._stopping.clear()
        self._thread = threading.Thread(target=self._sample_in_real_time, args=(publish,),
                                        name='plant sampler', daemon=True)
        self._thread.start()

    def stop(self):
        """Stop the sampling thread (if any) after its current sample."""
        self._stopping.set()
        if self._thread is not None and self._thread.is_alive() and (
                self._thread is not threading.current_thread()):
            self._thread.join()

    def _sample_in_real_time(self, publish):
        if self.priority:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            except (PermissionError, OSError) as error:
                self.loop.log.warning(
                    f'sampler_priority {self.priority} refused ({error.strerror}): the sampler '
                    'runs time-shared (doc/realtime.md: rtprio in /etc/security/limits.conf)')
        self.scheduling = scheduling()
        if self.scheduling == 'SCHED_OTHER' and self.slice_ns and fair_slice.request(
                self.slice_ns):
            self.scheduling += f', slice {fair_slice.current() * 1e-6:g} ms'
        loop = self.loop
        while not self._stopping.is_set():
            wait = loop.schedule.wait_ns(time.monotonic_ns())
            if wait > 0 and self._stopping.wait(wait * 1e-9):
                break
            with loop.lock:
                due = loop.schedule.take(time.monotonic_ns())
                self.window.count(1, due.missed, due.lag_ns)
                sample = loop.step(due.index)
                if sample is not None:
                    publish(sample)

    # simulated time: batches that the host's timer starts ----------------------------

    def run_batch(self, time_scale, most, publish, commanded, publish_span=None):
        """
        Simulate the next batch of samples, ``publish``-ing each; return how many ran.

        ``time_scale``: simulated s per real s (0: as fast as possible); at
        most ``most`` samples.  While ``commanded()`` (a node publishes
        commands), a batch starts only once a command came after the
        previous batch, or the SimulatedTime's command_wait after it; and
        it runs up to the watchdog's trip only after its command_stall.
        Samples that nothing changes between are taken in one run of the
        model (hasel_ros.sample_span), each SampleSpan handed to
        ``publish_span`` (default: its samples to ``publish``, one by one).
        """
        loop = self.loop
        with loop.lock:
            if loop.backend is None:
                return 0
            now_ns = time.monotonic_ns()
            if not loop.command_waiting and commanded():
                if not loop.schedule.ready(now_ns, False):
                    return 0
                if not loop.schedule.stalled(now_ns):
                    most = min(most, samples_before_watchdog(loop))
                    if most < 1:
                        return 0
            count = 0
            longest = SPAN_MOST if can_span(loop) else 1
            for run in loop.schedule.batch(time.monotonic_ns, time_scale, most, longest):
                index = run.start
                while index < run.stop:
                    span = step_span(loop, index, run.stop - index)
                    if span is not None:
                        _publish_span(span, publish, publish_span)
                        index += len(span)
                        continue
                    sample = loop.step(index)
                    if sample is not None:
                        publish(sample)
                    index += 1
                count += len(run)
            self.window.count(count)
            return count


    # a clock that another node publishes: the host hands its times --------------------

    def follow(self, clock_ns, publish):
        """
        Take the samples due at the outside clock's new time ``clock_ns``, ``publish``-ing each.

        Return how many ran: none before configure; inactive, each sample is
        only read at 0 V (see PlantLoop.step).  A clock that went back is a WARN.
        """
        loop = self.loop
        with loop.lock:
            if loop.schedule.hear(clock_ns):
                loop.log.warning(f'/clock went back to {clock_ns * 1e-9:.6f} s: the stamps '
                                 'of the samples follow it, the actuator goes on', throttle=True)
            if loop.backend is None:
                return 0
            indices, missed = loop.schedule.take()
            for index in indices:
                sample = loop.step(index)
                if sample is not None:
                    publish(sample)
            self.window.count(len(indices), missed)
            return len(indices)


def _publish_span(span, publish, publish_span):
    """Hand a SampleSpan to ``publish_span``, or without one its samples to ``publish``."""
    if publish_span is not None:
        publish_span(span)
        return
    for sample in span.samples():
        publish(sample)
