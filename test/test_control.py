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
The strain controller, in closed loop with the simulator at 1 kHz (no ROS).

"After settling" means: over the last SETTLED_WINDOW seconds of a run, the
largest |strain - setpoint|, not its mean, so residual ringing counts.  Each
run lasts long enough for its transient to be over by then: the viscous
actuator settles within 3 s, the inertial one rings for 0.3 s (1 %), 4 s
(3 %) and 23 s (5 %) because only the oil damps it.
"""

import math

import numpy as np
import pytest

from hasel_ros import geometry, transitions
from hasel_ros.control import CONTROL_SETTINGS, StrainController
from hasel_ros.simulator import ActuatorSimulator

RATE = 1000.0
"""Controller and simulator rate, Hz."""

TOLERANCE = 0.005
"""Steady error allowed after settling, as a fraction of the setpoint."""

SETTLED_WINDOW = 2.0
"""s: the end of each run over which the error counts as steady."""

VISCOUS_GAINS = {'proportional_gain': 2.0, 'integral_gain': 4.0}
"""Gains for the viscous Fig. 3 actuator; the inertial one runs on the defaults."""

STEP_RUNS = [
    # (actuator fixture, setpoint, run length s, gains)
    ('viscous', 0.01, 6.0, VISCOUS_GAINS),
    ('viscous', 0.03, 6.0, VISCOUS_GAINS),
    ('viscous', 0.05, 6.0, VISCOUS_GAINS),
    ('inertial', 0.01, 4.0, {}),
    ('inertial', 0.03, 10.0, {}),
    ('inertial', 0.05, 30.0, {}),
]


def closed_loop(model, plant, setpoint, duration, **settings):
    """
    Run a StrainController of ``model`` on a simulator of ``plant`` from rest.

    ``setpoint`` is a strain or a function of time (s).  Each sample the
    controller gets the simulator's strain and its voltage is held for the
    next 1 / RATE s.  Returns (times s, strains, voltages V, statuses, the
    controller); voltages[k] and statuses[k] are those of times[k].
    """
    controller = StrainController(model, **settings)
    simulator = ActuatorSimulator(plant)
    count = int(round(duration * RATE))
    times = np.arange(count + 1) / RATE
    strains = np.empty(count + 1)
    voltages = np.empty(count)
    statuses = []
    strains[0] = simulator.state().strain
    for k in range(count):
        target = setpoint(times[k]) if callable(setpoint) else setpoint
        voltages[k] = controller.update(times[k], strains[k], target)
        statuses.append(controller.status)
        strains[k + 1] = simulator.advance(1.0 / RATE, voltages[k]).strain
    return times, strains, voltages, statuses, controller


def steady_error(times, strains, setpoint, window=SETTLED_WINDOW):
    """Return the largest |strain - setpoint| / setpoint over the last ``window`` s."""
    settled = times >= times[-1] - window
    return float(np.max(np.abs(strains[settled] - setpoint)) / setpoint)


def step_metrics(times, strains, setpoint):
    """
    Return the step response's rise time (s), overshoot, settling time (s) and steady error.

    Rise time by the paper's definition (to 0.9 of the setpoint); overshoot
    (peak - setpoint) / setpoint; settling time: when the strain last left
    the +-TOLERANCE band (None if it ends outside); steady error: steady_error().
    """
    outside = np.flatnonzero(np.abs(strains - setpoint) > TOLERANCE * setpoint)
    settling = (0.0 if outside.size == 0 else
                None if outside[-1] + 1 >= times.size else float(times[outside[-1] + 1]))
    return {'rise_time': transitions.rise_time(times, strains, 0.0, setpoint),
            'overshoot': float(strains.max() - setpoint) / setpoint,
            'settling_time': settling,
            'steady_error': steady_error(times, strains, setpoint)}


@pytest.mark.parametrize('name, setpoint, duration, gains', STEP_RUNS)
def test_step_response_settles_on_the_setpoint(request, name, setpoint, duration, gains):
    actuator = request.getfixturevalue(name)
    times, strains, voltages, _, controller = closed_loop(actuator, actuator, setpoint,
                                                          duration, **gains)
    metrics = step_metrics(times, strains, setpoint)
    assert metrics['steady_error'] < TOLERANCE
    assert metrics['rise_time'] is not None
    assert metrics['settling_time'] is not None
    assert metrics['settling_time'] < duration - SETTLED_WINDOW
    assert np.all(np.isfinite(voltages))
    assert np.max(np.abs(voltages)) <= controller.settings['max_voltage']
    assert controller.status.mode == 'closed_loop'


@pytest.mark.parametrize('name, load_mass, setpoint, duration, gains', [
    ('viscous', 0.72, 0.03, 6.0, VISCOUS_GAINS),
    ('viscous', 0.5, 0.03, 6.0, VISCOUS_GAINS),
    ('inertial', 0.66, 0.03, 20.0, {}),
])
def test_feedback_removes_the_error_of_a_wrong_model(request, make_fig3, name, load_mass,
                                                     setpoint, duration, gains):
    model = request.getfixturevalue(name)
    plant = make_fig3(model.viscosity).with_values(load_mass=load_mass)
    # Feedforward alone misses: the model's voltage is for the wrong load.
    times, strains, _, _, _ = closed_loop(model, plant, setpoint, duration,
                                          proportional_gain=0.0, integral_gain=0.0)
    assert steady_error(times, strains, setpoint) > 4 * TOLERANCE
    times, strains, _, _, controller = closed_loop(model, plant, setpoint, duration, **gains)
    assert steady_error(times, strains, setpoint) < TOLERANCE
    # phi goes with 1 / M: the integral action has learnt the load ratio ...
    assert controller.status.gain_correction == pytest.approx(load_mass / model.load_mass,
                                                              rel=1e-2)
    # ... which serves another setpoint too: there, with no error, the controller
    # applies the voltage that holds the real actuator at it.
    other = 2.0 * setpoint
    voltage = controller.update(times[-1] + 1.0 / RATE, other, other)
    assert plant.equilibrium_strain(abs(voltage)) == pytest.approx(other, rel=TOLERANCE)


def test_setpoint_transition_keeps_the_inertial_actuator_from_ringing(inertial):
    setpoint = 0.05
    times, strains, voltages, _, _ = closed_loop(inertial, inertial, setpoint, 4.0,
                                                 setpoint_transition_time=1.0)
    assert (strains.max() - setpoint) / setpoint < 0.01
    assert steady_error(times, strains, setpoint) < TOLERANCE
    assert abs(voltages[0]) < 1e-6 * inertial.amplitude     # it starts from 0 V, smoothly
    # a step of the setpoint overshoots by more than 200 % (the model's inertial regime)
    _, step_strains, _, _, _ = closed_loop(inertial, inertial, setpoint, 0.2)
    assert step_strains.max() > 3.0 * setpoint


def test_polarity_alternates_without_changing_the_force(viscous):
    reversing = closed_loop(viscous, viscous, 0.03, 2.0, polarity_reversal_interval=0.25,
                            **VISCOUS_GAINS)
    steady = closed_loop(viscous, viscous, 0.03, 2.0, polarity_reversal_interval=0.0,
                         **VISCOUS_GAINS)
    times, strains, voltages, _, _ = reversing
    assert np.all(steady[2] > 0.0)
    # the sign flips at every multiple of 0.25 s, the magnitude (so Phi^2) does not change
    flips = np.flatnonzero(np.diff(np.sign(voltages))) + 1
    np.testing.assert_array_equal(times[flips], np.arange(1, 8) * 0.25)
    np.testing.assert_array_equal(np.abs(voltages), steady[2])
    np.testing.assert_array_equal(strains, steady[1])
    assert np.all(np.sign(voltages) == np.where(np.floor(times[:-1] / 0.25) % 2, -1.0, 1.0))


def test_anti_windup_against_max_voltage(viscous):
    # 5 % needs 7.4 kV: unreachable at 4 kV.  Then 1 %, which needs 3.2 kV.
    def setpoint(t):
        return 0.05 if t < 3.0 else 0.01

    times, strains, voltages, statuses, controller = closed_loop(
        viscous, viscous, setpoint, 8.0, max_voltage=4000.0, **VISCOUS_GAINS)
    assert np.max(np.abs(voltages)) <= 4000.0
    unreachable = times[:-1] < 3.0
    assert abs(voltages[2999]) == pytest.approx(4000.0)
    assert all(status.saturated and 'max_voltage' in status.message
               for status, early in zip(statuses, unreachable) if early)
    # the integrator stood still while saturated: nothing to unwind afterwards
    assert all(status.gain_correction == 1.0
               for status, early in zip(statuses, unreachable) if early)
    assert strains[3000] == pytest.approx(viscous.equilibrium_strain(4000.0), rel=1e-3)
    # nor while the step down drives the output to 0 V
    off = np.flatnonzero(voltages[3000:] != 0.0)[0] + 3000
    assert off > 3000
    assert all(status.gain_correction == 1.0 for status in statuses[3000:off])
    assert np.min(strains[times >= 3.0]) > 0.01 * (1 - 0.05)
    assert steady_error(times, strains, 0.01) < TOLERANCE
    assert not controller.status.saturated


def test_the_output_stays_bounded_whatever_comes_in(viscous):
    rng = np.random.default_rng(7)
    controller = StrainController(viscous, max_voltage=5000.0, proportional_gain=50.0,
                                  integral_gain=500.0, polarity_reversal_interval=0.01)
    garbage = [float('nan'), float('inf'), -float('inf'), -1.0, 10.0, 1e300, None]
    t = 0.0
    for _ in range(5000):
        t += rng.choice([1e-4, 1e-3, 0.05, 0.3])
        measurement = (garbage[rng.integers(len(garbage))] if rng.random() < 0.3
                       else rng.uniform(0.0, geometry.MAX_STRAIN))
        voltage = controller.update(t, measurement, rng.uniform(0.0, 0.17))
        assert math.isfinite(voltage) and abs(voltage) <= 5000.0
        assert math.isfinite(controller.status.gain_correction)


def test_one_long_step_cannot_push_the_integral_past_the_output_limits(viscous):
    setpoint = 0.03
    phi_ff = geometry.phi_for_strain(setpoint)
    for measured, bound in ((0.0, viscous.phi(8000.0) / phi_ff), (0.1, 0.0)):
        controller = StrainController(viscous, integral_gain=1e3, integral_error_limit=1.0,
                                      max_voltage=8000.0)
        controller.update(0.0, measured, setpoint)
        controller.update(10.0, measured, setpoint)
        assert controller.status.gain_correction == pytest.approx(bound)


def test_zero_setpoint_gives_zero_volts(viscous):
    plant = viscous.with_values(load_mass=0.72)

    def setpoint(t):
        return 0.03 if t < 2.0 else 0.0

    times, strains, voltages, _, controller = closed_loop(viscous, plant, setpoint, 3.0,
                                                          **VISCOUS_GAINS)
    assert controller.status.gain_correction > 1.1           # it had learnt something
    assert np.all(voltages[times[:-1] >= 2.0] == 0.0)


def feed(controller, start, stop, strain, setpoint=0.03):
    """Update every ms over [start, stop) s with ``strain`` (or None); return the voltages."""
    return [controller.update(k / RATE, strain, setpoint)
            for k in range(int(round(start * RATE)), int(round(stop * RATE)))]


@pytest.mark.parametrize('fallback', ['zero', 'feedforward'])
def test_stale_feedback_falls_back_and_says_so(viscous, fallback):
    feedforward = viscous.voltage_for_phi(geometry.phi_for_strain(0.03))
    controller = StrainController(viscous, feedback_timeout=0.05, stale_feedback=fallback,
                                  polarity_reversal_interval=0.0)
    expected = 0.0 if fallback == 'zero' else feedforward
    # nothing measured yet
    assert feed(controller, 0.0, 0.01, None) == [pytest.approx(expected)] * 10
    assert controller.status.stale and controller.status.mode == fallback
    assert controller.status.feedback_age is None
    assert 'no strain measurement yet' in controller.status.message
    # measured until 0.5 s: closed loop
    feed(controller, 0.01, 0.501, 0.02)
    assert controller.status.mode == 'closed_loop' and not controller.status.stale
    # silent for less than the timeout: still closed loop on the last value
    closed = feed(controller, 0.501, 0.545, None)
    assert controller.status.mode == 'closed_loop'
    assert closed[-1] > feedforward                      # strain below setpoint: pushes harder
    # silent for longer: the fallback, with the age in the message
    feed(controller, 0.545, 0.555, None)
    stale = feed(controller, 0.555, 0.6, None)
    assert stale == [pytest.approx(expected)] * len(stale)
    assert controller.status.mode == fallback
    assert controller.status.feedback_age == pytest.approx(0.099)
    assert 'no strain measurement for' in controller.status.message
    # non-finite measurements do not count as feedback
    feed(controller, 0.6, 0.7, float('nan'))
    assert controller.status.mode == fallback
    feed(controller, 0.7, 0.71, 0.03)
    assert controller.status.mode == 'closed_loop'


def test_the_feedforward_is_the_inverse_of_the_closed_form_equilibrium(inertial):
    controller = StrainController(inertial, stale_feedback='feedforward', max_voltage=2e4,
                                  polarity_reversal_interval=0.0)
    for phi in (0.5, 1.0, 2.0, 4.0, 8.0):
        voltage = controller.update(0.0, None, float(geometry.equilibrium_strain(phi)))
        assert inertial.phi(voltage) == pytest.approx(phi, rel=1e-9)


def test_time_going_back_starts_over(viscous):
    controller = StrainController(viscous, **VISCOUS_GAINS)
    feed(controller, 0.0, 1.0, 0.02)
    assert controller.status.gain_correction > 1.0
    controller.update(0.5, 0.02, 0.03)
    assert controller.status.gain_correction == 1.0
    assert controller.status.polarity == 1


@pytest.mark.parametrize('settings, name', [
    ({'max_voltage': 0.0}, 'max_voltage'),
    ({'max_voltage': float('inf')}, 'max_voltage'),
    ({'proportional_gain': -1.0}, 'proportional_gain'),
    ({'integral_gain': float('nan')}, 'integral_gain'),
    ({'integral_error_limit': 0.0}, 'integral_error_limit'),
    ({'polarity_reversal_interval': -1.0}, 'polarity_reversal_interval'),
    ({'feedback_timeout': 0.0}, 'feedback_timeout'),
    ({'stale_feedback': 'hold'}, 'stale_feedback'),
    ({'setpoint_transition_time': '1'}, 'setpoint_transition_time'),
    ({'gain': 1.0}, 'gain'),
])
def test_bad_settings_are_refused_by_name(viscous, settings, name):
    with pytest.raises(ValueError, match=name):
        StrainController(viscous, **settings)


def test_defaults_and_bad_inputs(viscous):
    controller = StrainController(viscous)
    assert controller.settings == {name: spec.default
                                   for name, spec in CONTROL_SETTINGS.items()}
    assert controller.status.voltage == 0.0 and controller.status.stale
    for setpoint in (-0.01, geometry.MAX_STRAIN, float('nan'), None, True):
        with pytest.raises(ValueError, match='setpoint'):
            controller.update(0.0, 0.0, setpoint)
    with pytest.raises(ValueError, match='time'):
        controller.update(float('nan'), 0.0, 0.01)
