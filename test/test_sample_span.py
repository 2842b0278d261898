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

"""hasel_ros.sample_span: simulated samples in one run of the model, as step() takes them."""

import numpy as np
import pytest

from hasel_ros import sample_span, sampler
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import StrokeSensor
from hasel_ros.plant_loop import PlantLoop, SimulatedTime
from hasel_ros.safety import EMERGENCY_STOP, GuardLimits
from hasel_ros.sampler import Sampler

PERIOD_NS = 1_000_000


class Log:
    """Keeps (level, message)."""

    def __init__(self):
        self.lines = []

    def info(self, message, throttle=False):
        """Keep a line (warnings and errors too)."""
        self.lines.append(('info', message))

    warning = error = info


def simulated_loop(actuators, slew_rate=0.0, sensors=None):
    """Return an active PlantLoop of SimulatedBackend(actuators) on simulated time, its Log."""
    log = Log()
    loop = PlantLoop(tuple(f'joint{index}' for index in range(len(actuators))),
                     GuardLimits(max_voltage=8000.0, command_timeout=0.5, slew_rate=slew_rate),
                     PERIOD_NS, log, simulated=SimulatedTime(budget=10.0, catch_up=1.0,
                                                             command_wait=0.0, command_stall=60.0))
    loop.configure(SimulatedBackend(list(actuators), sensors=sensors), 8000.0)
    loop.activate()
    return loop, log


def play(loop, spans):
    """Run a script of commands, an emergency stop and silences; return every PlantSample."""
    samples, sampler = [], Sampler(loop)

    def batch(most, commanded=True):
        sampler.run_batch(0.0, most, samples.append, lambda: commanded)
    joints = len(loop.joints)
    batch(50, commanded=False)                          # from sample 0, at the model's time
    for volts, most in ((3000.0, 40), (-6000.0, 400), (1500.0, 7), (0.0, 120)):
        loop.offer([volts] * joints)
        batch(most)
        batch(1000)                                     # up to the watchdog
    loop.emergency_stop(True)
    batch(300)
    loop.emergency_stop(False)
    loop.offer([5000.0] * joints)
    batch(250)
    batch(1000, commanded=False)                        # the commander went: the watchdog trips
    if not spans:
        assert not any(isinstance(sample, sample_span.SampleSpan) for sample in samples)
    return samples


def fields(samples):
    """Return the stamps, strokes, velocities and applied voltages of PlantSamples, arrays."""
    return (np.array([sample.stamp_ns for sample in samples]),
            np.array([sample.readings.stroke for sample in samples]),
            np.array([sample.readings.velocity for sample in samples]),
            np.array([sample.applied for sample in samples]))


@pytest.mark.parametrize('slew_rate', [0.0, 2e5])
def test_spans_take_the_samples_that_steps_take_to_the_bit(inertial, viscous, monkeypatch,
                                                             slew_rate):
    spanned, spanned_log = simulated_loop((inertial, viscous), slew_rate)
    taken = []
    original = sample_span.step_span

    def counting(loop, first, most):
        span = original(loop, first, most)
        taken.append(0 if span is None else len(span))
        return span
    monkeypatch.setattr(sampler, 'step_span', counting)
    with_spans = play(spanned, spans=True)
    monkeypatch.setattr(sampler, 'step_span', lambda loop, first, most: None)
    stepped, stepped_log = simulated_loop((inertial, viscous), slew_rate)
    one_by_one = play(stepped, spans=False)

    assert len(with_spans) == len(one_by_one) > 2000
    for spans, steps in zip(fields(with_spans), fields(one_by_one)):
        assert np.array_equal(spans, steps)
    assert sum(taken) > 0.8 * len(with_spans)            # most of them in spans
    assert spanned_log.lines == stepped_log.lines        # the same trips, at the same samples
    assert any('watchdog holds 0 V' in line for _, line in spanned_log.lines)
    # Each joint's: under the emergency stop, and after the commander went.
    assert spanned.guards.watchdog_trips == stepped.guards.watchdog_trips == 4
    assert np.array_equal(spanned.readings.stroke, stepped.readings.stroke)
    assert spanned.time == stepped.time
    assert EMERGENCY_STOP not in spanned.guards.holds


def test_a_noisy_sensor_or_a_waiting_command_is_stepped_sample_by_sample(inertial):
    loop, _ = simulated_loop((inertial,), sensors=StrokeSensor(noise_stddev=1e-6, seed=0))
    assert not sample_span.can_span(loop)
    assert sample_span.step_span(loop, 0, 100) is None
    loop, _ = simulated_loop((inertial,))
    assert sample_span.can_span(loop)
    loop.offer([3000.0])
    assert sample_span.step_span(loop, 0, 100) is None            # step() takes it
    assert loop.step(0).applied.tolist() == [3000.0]
    span = sample_span.step_span(loop, 1, 100)
    assert len(span) == 100 and span.applied.tolist() == [3000.0]
    assert span.stamps_ns.tolist() == [loop.stamp_ns(index) for index in range(1, 101)]
