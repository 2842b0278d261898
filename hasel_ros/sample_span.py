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
Samples of a PlantLoop on simulated time taken in one run of the model's integrator.

On simulated time the plant takes its samples in batches (hasel_ros.sampler).
Between two samples PlantLoop.step takes the latest command, reads the
backend, updates the guards and applies their voltages.  Where none of that
can change anything over the next samples, a SampleSpan takes them at once:
no command waits, every guard holds its output (no slew ramp, probe or
latched hold, its watchdog not due), there is no strain control or
self-sensing, and the backend reads through several times
(Backend.reads_through(): a simulation without a measurement chain, noise
or current monitor).  The samples are the ones step() would take, one by
one, to the bit.
"""

from dataclasses import dataclass

import numpy as np

from hasel_ros.hardware.backend import BackendError, Readings
from hasel_ros.model.simulator import SimulationError
from hasel_ros.plant_loop import last_sample_before_watchdog, PlantSample

SHORTEST = 2
"""Fewest samples worth a run of their own."""


@dataclass(frozen=True)
class SampleSpan:
    """Consecutive samples of every joint under the same applied voltages."""

    stamps_ns: np.ndarray
    """Each sample's stamp, ROS time, ns: (samples,)."""

    stroke: np.ndarray
    """m: (samples, joints)."""

    velocity: np.ndarray
    """m/s: (samples, joints)."""

    applied: np.ndarray
    """The voltage applied through every sample, per joint, V."""

    def __len__(self):
        """Return the number of samples."""
        return len(self.stamps_ns)

    def samples(self):
        """Yield each sample as the PlantSample that PlantLoop.step returns for it."""
        for stamp_ns, stroke, velocity in zip(self.stamps_ns, self.stroke, self.velocity):
            yield PlantSample(int(stamp_ns), _unmonitored(stroke, velocity),
                              self.applied.copy())


def can_span(loop):
    """Whether a PlantLoop's samples may ever be taken in spans (its mode and backend)."""
    return (loop.simulated and not loop.follows_clock and loop.control is None
            and loop.sensing is None and loop.backend is not None
            and loop.backend.reads_through())


def step_span(loop, first, most):
    """
    Take samples ``first`` on of a PlantLoop, at most ``most``, in one run; their SampleSpan.

    None where the next sample must be a step() of its own (see the module):
    then nothing is taken.
    """
    with loop.lock:
        if not (can_span(loop) and loop.active and not loop.fault
                and not loop.command_waiting and _holding(loop.guards)):
            return None
        last = last_sample_before_watchdog(loop)
        count = most if last is None else min(most, last - first + 1)
        if count < SHORTEST:
            return None
        indices = np.arange(first, first + count)
        times = indices * loop.period_ns * 1e-9
        try:
            readings = loop.backend.read_through(times)
        except (BackendError, SimulationError):
            return None         # step() meets the failure at its sample and faults
        applied = np.array(loop.guards.update(float(times[-1])))
        loop.time = float(times[-1])
        loop.readings = _unmonitored(readings.stroke[-1], readings.velocity[-1])
        stamps_ns = loop.stamp_ns(first) + (indices - first) * loop.period_ns
        return SampleSpan(stamps_ns, readings.stroke, readings.velocity, applied)


def _holding(guards):
    """
    Whether every guard of a GuardBank holds its output: no ramp, probe or latched hold.

    (Under a hold the watchdog trips on at its time, which watchdog_deadline does not give.)
    """
    return (not any(guards.held) and not any(guards.probes)
            and all(guard.output == guard.target for guard in guards))


def _unmonitored(stroke, velocity):
    """Return the Readings of one sample with no monitor and no device clock (NaN)."""
    unmonitored = np.full(len(stroke), np.nan)
    return Readings(stroke, velocity, unmonitored, unmonitored, unmonitored)
