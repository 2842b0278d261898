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

"""Strain control in the plant's loop (control_mode strain), without ROS, on simulated time."""

from dataclasses import replace
import math

import numpy as np
import pytest

from hasel_ros.config.node_settings import PLANT_CONTROL_NAMES
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control.joint_control import JointControl, Setpoints, Trajectory
from hasel_ros.control.trajectory import check_points, MAX_POINTS, reachable_strain
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.model.actuator import PouchStack
from hasel_ros.model.prediction import predict
from hasel_ros.plant_loop import PlantLoop, SimulatedTime
from hasel_ros.safety import GuardLimits

PERIOD = 1e-3
TIMEOUT = 0.5
LIMITS = GuardLimits(max_voltage=10000.0, command_timeout=TIMEOUT, slew_rate=0.0)
BAND = 0.02


class Log:
    """Keeps the lines."""

    def __init__(self):
        self.lines = []

    def info(self, message, throttle=False):
        """Keep a line."""
        self.lines.append(message)

    warning = error = info


class Rig:
    """A PlantLoop in control_mode strain on a preset's simulated actuators."""

    def __init__(self, preset, model=None, joints=1):
        values = load_parameters(preset_path(preset))
        self.stack = PouchStack.from_mapping(values)
        modelled = PouchStack.from_mapping(dict(values, **(model or {})))
        settings = dict({name: values[name] for name in PLANT_CONTROL_NAMES if name in values},
                        max_voltage=LIMITS.max_voltage)
        self.log = Log()
        names = tuple(f'j{index}' for index in range(joints))
        self.loop = PlantLoop(names, LIMITS, round(PERIOD * 1e9), self.log,
                              simulated=SimulatedTime(1.0, 1.0, 1.0))
        self.backend = SimulatedBackend([self.stack.pouch] * joints)
        self.loop.configure(self.backend, LIMITS.max_voltage)
        self.control = JointControl([modelled] * joints, [settings] * joints, TIMEOUT, PERIOD)
        self.loop.control = self.control
        self.loop.activate()
        self.index = 0
        self.t_rise = predict(self.stack.pouch).t_rise

    def run(self, seconds, setpoint=None, every=0.05):
        """Step ``seconds``, offering ``setpoint`` (a strain, or a list) every ``every`` s."""
        strains, applied = [], []
        for _ in range(round(seconds / PERIOD)):
            if setpoint is not None and self.index % round(every / PERIOD) == 0:
                values = setpoint if isinstance(setpoint, list) else [setpoint]
                self.control.offer(Setpoints(dict(enumerate(values))))
            sample = self.loop.step(self.index)
            self.index += 1
            strains.append(sample.readings.stroke / self.stack.rest_length)
            applied.append(sample.applied)
        return np.array(strains), np.array(applied)

    @property
    def time(self):
        """The next sample's time, s."""
        return self.index * PERIOD


def overshoot_and_settling(strains, setpoint):
    """Return (overshoot as a share of the setpoint, 2 % settling time s) of a step's samples."""
    outside = np.flatnonzero(np.abs(strains - setpoint) > BAND * setpoint)
    settled = 0.0 if outside.size == 0 else (outside[-1] + 1) * PERIOD
    assert outside.size == 0 or outside[-1] + 1 < strains.size, 'never settled'
    return (strains.max() - setpoint) / setpoint, settled


def settling_goal(rig):
    return 0.045 if rig.t_rise < 0.1 else 2.0 * rig.t_rise


@pytest.mark.parametrize('preset', ['fig3_inertial', 'fig3_viscous'])
@pytest.mark.parametrize('start', [0.0, 0.01])
def test_a_step_settles_within_the_goals(preset, start):
    rig = Rig(preset)
    if start:
        rig.run(1.0, start)
    strains, _ = rig.run(max(1.0, 4 * rig.t_rise), 0.03)
    overshoot, settling = overshoot_and_settling(strains[:, 0], 0.03)
    assert overshoot <= 0.05
    assert settling <= settling_goal(rig)


def test_a_load_step_is_rejected_within_45_ms():
    rig = Rig('fig3_inertial')
    rig.run(1.0, 0.03)
    heavier = replace(rig.stack.pouch, load_mass=1.2 * rig.stack.pouch.load_mass)
    rig.backend.set_actuator(heavier, reset=False)
    strains, _ = rig.run(1.0, 0.03)
    assert np.abs(strains[:, 0] - 0.03).max() > 0.0005     # the load did move it
    _, settling = overshoot_and_settling(strains[:, 0], 0.03)
    assert settling <= 0.045


@pytest.mark.parametrize('name', ['viscosity', 'load_mass', 'relative_permittivity'])
@pytest.mark.parametrize('factor', [0.8, 1.2])
def test_a_model_off_by_20_percent_stays_within_twice_the_goals(name, factor):
    values = load_parameters(preset_path('fig3_inertial'))
    rig = Rig('fig3_inertial', model={name: values[name] * factor})
    strains, _ = rig.run(1.0, 0.03)
    overshoot, settling = overshoot_and_settling(strains[:, 0], 0.03)
    assert overshoot <= 0.10
    assert settling <= 2 * 0.045


def run_trajectory(rig, times, strains, seconds):
    """Offer the trajectory now; return (strain, the controller's reference) per sample."""
    rig.control.offer(Trajectory(rig.time + np.asarray(times), {0: np.asarray(strains)}))
    measured, reference = [], []
    for _ in range(round(seconds / PERIOD)):
        sample = rig.loop.step(rig.index)
        rig.index += 1
        measured.append(sample.readings.stroke[0] / rig.stack.rest_length)
        reference.append(rig.control.controllers[0].status.reference)
    return np.array(measured), np.array(reference)


@pytest.mark.parametrize('preset', ['fig3_inertial', 'fig3_viscous'])
def test_a_five_point_trajectory_is_tracked_through_its_points(preset):
    rig = Rig(preset)
    rig.run(1.0, 0.01)
    times, points = [0.2, 0.4, 0.6, 0.8, 1.0], [0.01, 0.03, 0.02, 0.04, 0.02]
    measured, reference = run_trajectory(rig, times, points, 1.0 + 0.8 * TIMEOUT)
    spread = max(points) - min(points)
    assert np.sqrt(np.mean((measured - reference) ** 2)) <= 0.05 * spread
    # The reference passes through the points at their times, and holds the last.
    samples = [round(t / PERIOD) - 1 for t in times]
    assert reference[samples] == pytest.approx(points, abs=1e-4)
    assert measured[samples] == pytest.approx(points, abs=0.05 * spread)
    assert reference[-1] == pytest.approx(0.02, abs=1e-9)
    # The reference stays within the points' range (monotone between them).
    assert reference.min() >= 0.01 - 1e-6 and reference.max() <= 0.04 + 1e-6


def test_a_1_hz_sine_is_followed_with_under_5_degrees_of_lag():
    rig = Rig('fig3_inertial')
    rig.run(1.0, 0.03)
    times = np.arange(1, 401) * 0.01
    measured, _ = run_trajectory(rig, times, 0.03 + 0.01 * np.sin(2 * math.pi * times), 4.0)
    t = np.arange(measured.size) * PERIOD + PERIOD
    late = t >= 1.0
    phasor = 2 * np.mean((measured[late] - 0.03) * np.exp(-2j * math.pi * t[late]))
    assert abs(phasor) == pytest.approx(0.01, rel=0.05)
    assert abs(math.degrees(np.angle(phasor / -1j))) <= 5.0


def test_without_a_new_goal_for_command_timeout_the_output_is_0_volts():
    rig = Rig('fig3_inertial')
    _, applied = rig.run(0.3, 0.03, every=10.0)     # one setpoint, at the start
    assert abs(applied[-1, 0]) > 0.0
    _, applied = rig.run(0.3)
    stopped = np.flatnonzero(applied[:, 0] == 0.0)
    assert stopped.size and (0.3 + stopped[0] * PERIOD) == pytest.approx(TIMEOUT, abs=2 * PERIOD)
    assert np.all(applied[stopped[0]:, 0] == 0.0)
    assert rig.loop.guards.watchdog_trips == 1
    assert 'strain goal' in rig.log.lines[-1]
    assert rig.control.status(0, rig.time)['goal'].startswith('none (no goal for over')


def test_a_trajectory_from_rest_counts_as_fresh_until_its_last_point():
    rig = Rig('fig3_inertial')
    times = np.linspace(0.1, 1.0, 10)
    run_trajectory(rig, times, np.r_[np.full(5, 0.03), np.full(5, 0.02)], 0.0)
    strains, applied = rig.run(1.0 + TIMEOUT - 0.01)
    assert np.all(np.abs(applied[200:, 0]) > 0.0)   # past command_timeout of its arrival
    assert strains[400, 0] == pytest.approx(0.03, rel=BAND)
    assert strains[-1, 0] == pytest.approx(0.02, rel=BAND)
    _, applied = rig.run(0.05)
    assert applied[-1, 0] == 0.0


def test_an_emergency_stop_gives_0_volts_at_the_next_sample_and_forgets_the_goal():
    rig = Rig('fig3_inertial')
    rig.run(0.5, 0.03)
    assert rig.control.controllers[0].status.gain_correction != 1.0      # it has learnt
    rig.loop.emergency_stop(True)
    _, applied = rig.run(0.01, 0.03, every=PERIOD)
    assert np.all(applied == 0.0)
    rig.loop.emergency_stop(False)
    _, applied = rig.run(0.1)
    assert np.all(applied == 0.0)                   # no goal survives the hold
    assert rig.control.controllers[0].status.gain_correction == 1.0      # no wind-up
    _, applied = rig.run(0.1, 0.03)
    assert abs(applied[-1, 0]) > 0.0


def test_after_a_fault_nothing_moves_until_a_new_goal():
    rig = Rig('fig3_inertial')
    rig.run(0.3, 0.03)
    rig.loop.raise_fault('test fault')
    rig.loop.deactivate()
    rig.loop.activate()
    _, applied = rig.run(0.1)
    assert np.all(applied == 0.0)
    assert rig.control.status(0, rig.time)['goal'] == 'none'
    _, applied = rig.run(0.1, 0.03)
    assert abs(applied[-1, 0]) > 0.0


def test_voltage_commands_are_refused_in_strain_mode():
    rig = Rig('fig3_inertial')
    rig.loop.offer([5000.0])
    _, applied = rig.run(0.05)
    assert np.all(applied == 0.0)
    assert rig.loop.refused_messages == 1
    assert 'control_mode is strain' in rig.loop.refused_reason


def test_each_joint_tracks_its_own_setpoint():
    rig = Rig('fig3_viscous', joints=2)
    strains, _ = rig.run(2.0, [0.01, 0.03])
    assert strains[-1] == pytest.approx([0.01, 0.03], rel=BAND)


def test_setpoints_outside_the_reachable_strain_are_refused():
    rig = Rig('fig3_inertial')
    reachable = reachable_strain(rig.stack.pouch, LIMITS.max_voltage)
    assert 0.05 < reachable < 0.2
    assert rig.control.check_setpoint(0, reachable) == reachable
    for bad in (math.nan, math.inf, -0.01, reachable * 1.01, True, '0.03', None):
        with pytest.raises(ValueError):
            rig.control.check_setpoint(0, bad)


@pytest.mark.parametrize('times, strains, reason', [
    ([0.1, 0.1], [0.01, 0.02], 'increase'),
    ([0.2, 0.1], [0.01, 0.02], 'increase'),
    ([-0.1, 0.1], [0.01, 0.02], '>= 0'),
    ([0.1, math.nan], [0.01, 0.02], 'non-finite'),
    ([0.1, 0.2], [0.01, math.inf], 'non-finite'),
    ([0.1, 0.2], [0.01, 0.5], 'outside the reachable'),
    ([0.1, 0.2], [-0.01, 0.02], 'outside the reachable'),
    ([], [], 'points'),
    (np.arange(1, MAX_POINTS + 2) * 1e-3, np.full(MAX_POINTS + 1, 0.02), 'points'),
])
def test_bad_trajectories_are_refused_with_the_reason(times, strains, reason):
    with pytest.raises(ValueError, match=reason):
        check_points(times, strains, reachable=0.1)


def test_a_step_through_a_series_resistance_settles_within_the_goals():
    # 20 MOhm: the pouch charges in R C = 28 ms; without the charging lead the
    # controller overshot this step by 18.5 % (doc/control_tuning.md).
    rig = Rig('fig3_viscous', model={'series_resistance': 2e7})
    rig.backend.set_actuator(rig.stack.pouch.with_values(series_resistance=2e7), reset=True)
    strains, applied = rig.run(0.95, 0.03)              # before the first polarity reversal
    overshoot, settling = overshoot_and_settling(strains[:, 0], 0.03)
    assert overshoot <= 0.05 and settling <= 2.0 * predict(
        rig.stack.pouch.with_values(series_resistance=2e7)).t_rise
    assert applied.max() > 9000.0                         # the lead drives the charge in
