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
largest |strain - setpoint|, not its mean, so residual ringing counts.  The
goals of issue 14 (doc/control_results.md) are checked on simulated time: overshoot
and 2 % settling of steps, of a load disturbance, with a wrong model and
with a delayed, jittery measurement.
"""

from collections import deque
import math

import numpy as np
import pytest

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control import strain_control
from hasel_ros.control.feedback import autotune, closed_loop_poles, LAG_PHASE, lagged_gains
from hasel_ros.control.model_inversion import linearization
from hasel_ros.control.strain_control import CONTROL_SETTINGS, StrainController
from hasel_ros.model import geometry, prediction
from hasel_ros.model.simulator import ActuatorSimulator

RATE = 1000.0
"""Controller and simulator rate, Hz."""

TOLERANCE = 0.005
"""Steady error allowed after settling, as a fraction of the setpoint."""

SETTLED_WINDOW = 2.0
"""s: the end of each run over which the error counts as steady."""

GAIN_NAMES = ('proportional_gain', 'integral_gain', 'derivative_gain')


def preset_gains(name):
    """Return the gains that config/<name>.yaml ships."""
    values = load_parameters(preset_path(name))
    return {gain: values[gain] for gain in GAIN_NAMES}


def preset_settings(name):
    """Return the closed-loop settings of config/<name>.yaml: gains, shortest move, delay limit."""
    values = load_parameters(preset_path(name))
    return {key: values[key] for key in (*GAIN_NAMES, 'minimum_move_time',
                                         'feedback_delay_limit') if key in values}


VISCOUS_GAINS = preset_settings('fig3_viscous')
INERTIAL_GAINS = preset_settings('fig3_inertial')

BAND = 0.02
"""The settling band of the goals, as a fraction of the setpoint."""

SETTLING_FACTOR = {'viscous': 2.0, 'inertial': 5.0}
"""Goal: 2 % settling within this many open-loop t_R of the actuator."""


def closed_loop(model, plant, setpoint, duration, delay=0, jitter=0, disturbance=None,
                **settings):
    """
    Run a StrainController of ``model`` on a simulator of ``plant`` from rest.

    ``setpoint`` is a strain or a function of time (s).  Each sample the
    controller gets the strain and strain rate of the sample ``delay`` (plus
    up to ``jitter``, seeded) samples before, with its time, and its voltage
    is held for the next 1 / RATE s.  ``disturbance`` (time s, load kg)
    changes the plant's load then.  Returns (times s, strains, voltages V,
    statuses, the controller); voltages[k] and statuses[k] are those of
    times[k].
    """
    rng = np.random.default_rng(14)
    # the simulator applies each voltage at once, for one sample: half a sample late
    controller = StrainController(model, **{'output_delay': 0.5 / RATE, **settings})
    simulator = ActuatorSimulator(plant)
    count = int(round(duration * RATE))
    times = np.arange(count + 1) / RATE
    strains = np.empty(count + 1)
    rates = np.empty(count + 1)
    voltages = np.empty(count)
    statuses = []
    state = simulator.state()
    strains[0], rates[0] = state.strain, state.velocity / plant.rest_length
    for k in range(count):
        target = setpoint(times[k]) if callable(setpoint) else setpoint
        sample = max(k - delay - (rng.integers(jitter + 1) if jitter else 0), 0)
        voltages[k] = controller.update(times[k], strains[sample], target, rates[sample],
                                        times[sample])
        statuses.append(controller.status)
        if disturbance and k == int(round(disturbance[0] * RATE)):
            simulator.set_actuator(plant.with_values(load_mass=disturbance[1]), reset=False)
        state = simulator.advance(1.0 / RATE, voltages[k])
        strains[k + 1], rates[k + 1] = state.strain, state.velocity / plant.rest_length
    return times, strains, voltages, statuses, controller


def overshoot_and_settling(times, strains, setpoint, start=0.0):
    """Return the overshoot (fraction) and the 2 % settling time (s) after ``start`` (s)."""
    after = times >= start
    late, values = times[after] - start, strains[after]
    outside = np.flatnonzero(np.abs(values - setpoint) > BAND * abs(setpoint))
    settling = (0.0 if outside.size == 0 else
                math.inf if outside[-1] + 1 >= late.size else float(late[outside[-1] + 1]))
    return float(values.max() - setpoint) / abs(setpoint), settling


def goal_time(actuator, name):
    """Return the goal's settling time, s: SETTLING_FACTOR open-loop t_R."""
    return SETTLING_FACTOR[name] * prediction.predict(actuator).t_rise


def steady_error(times, strains, setpoint, window=SETTLED_WINDOW):
    """Return the largest |strain - setpoint| / setpoint over the last ``window`` s."""
    settled = times >= times[-1] - window
    return float(np.max(np.abs(strains[settled] - setpoint)) / setpoint)


GOAL_RUNS = [(name, setpoint) for name in ('inertial', 'viscous')
             for setpoint in (0.01, 0.03, 0.05)]
GAINS = {'inertial': INERTIAL_GAINS, 'viscous': VISCOUS_GAINS}


@pytest.mark.parametrize('name, setpoint', GOAL_RUNS)
def test_steps_are_fast_and_damped(request, name, setpoint):
    actuator = request.getfixturevalue(name)
    goal = goal_time(actuator, name)
    times, strains, voltages, _, controller = closed_loop(actuator, actuator, setpoint,
                                                          2.0 * goal, **GAINS[name])
    overshoot, settling = overshoot_and_settling(times, strains, setpoint)
    assert overshoot <= 0.05
    assert settling <= goal
    assert steady_error(times, strains, setpoint, window=0.5 * goal) < BAND
    assert np.max(np.abs(voltages)) <= controller.settings['max_voltage']
    assert controller.status.mode == 'closed_loop'


@pytest.mark.parametrize('name, setpoint', GOAL_RUNS)
def test_a_heavier_load_is_rejected(request, name, setpoint):
    actuator = request.getfixturevalue(name)
    goal = goal_time(actuator, name)
    start = 4.0 * goal
    times, strains, _, _, controller = closed_loop(
        actuator, actuator, setpoint, start + 2.0 * goal,
        disturbance=(start, 1.2 * actuator.load_mass), **GAINS[name])
    overshoot, settling = overshoot_and_settling(times, strains, setpoint, start)
    assert overshoot <= 0.1
    assert settling <= goal
    assert controller.status.gain_correction == pytest.approx(1.2, rel=0.02)


MODEL_ERRORS = [{'load_mass': 0.8}, {'load_mass': 1.2}, {'relative_permittivity': 0.8},
                {'relative_permittivity': 1.2}, {'viscosity': 0.8}, {'viscosity': 1.2}]


@pytest.mark.parametrize('name, setpoint', GOAL_RUNS)
@pytest.mark.parametrize('error', MODEL_ERRORS, ids=lambda e: '-'.join(map(str, *e.items())))
def test_goals_hold_within_a_factor_2_with_a_wrong_model(request, name, setpoint, error):
    plant = request.getfixturevalue(name)
    model = plant.with_values(**{key: getattr(plant, key) * factor
                                 for key, factor in error.items()})
    goal = goal_time(plant, name)
    times, strains, _, _, _ = closed_loop(model, plant, setpoint, 3.0 * goal, **GAINS[name])
    overshoot, settling = overshoot_and_settling(times, strains, setpoint)
    # the viscous actuator at 1 % with a model 20 % less viscous overshoots by 8 %
    # (11 % with moves of 184 ms instead of the preset's shortest, 300 ms)
    assert overshoot <= 0.1
    assert settling <= 2.0 * goal


def over_a_link(actuator, setpoint, duration, hold=0, stall=0, applied=True, every=1, lag=0,
                **settings):
    """
    Run a StrainController on a simulator that behaves like the plant node, from rest.

    Like the plant over topics: each 1 / RATE s sample reads the actuator
    and reports the voltage it applies from then on (joint_states effort),
    which is the latest command that reached it before the sample; a
    command applies from the next sample on (output_delay 1.5 ms), or
    ``lag`` samples later.  The controller updates on every ``every``-th
    sample as it is taken, given its applied voltage unless ``applied`` is
    false.  The setpoint comes at 0 s.  The update then takes ``stall``
    samples (as the planning of the move did): no update and no command out
    until it ends; and for ``hold`` samples after 0 s no command reaches the
    actuator (the way there stalls).  Returns (times s from the first sample
    with a voltage, strains, voltages applied V).
    """
    controller = StrainController(actuator, output_delay=1.5 / RATE, **settings)
    simulator = ActuatorSimulator(actuator)
    count = int(round(duration * RATE))
    strains, applied_voltages = np.empty(count), np.empty(count)
    state, latest, on, on_the_way = simulator.state(), 0.0, 0.0, deque()
    for k in range(count):
        while on_the_way and on_the_way[0][0] <= k:
            latest = on_the_way.popleft()[1]
        if k > hold:
            on = latest                 # the latest command, from this sample on
        strains[k], applied_voltages[k] = state.strain, on
        if k % every == 0 and not 0 < k <= stall:
            command = controller.update(k / RATE, state.strain, setpoint,
                                        state.velocity / actuator.rest_length, k / RATE,
                                        on if applied else None)
            on_the_way.append((k + 1 + lag + (stall if k == 0 else 0), command))
        state = simulator.advance(1.0 / RATE, on)
    first = np.flatnonzero(applied_voltages != 0.0)[0]
    return (np.arange(count) - first) / RATE, strains, applied_voltages


@pytest.mark.parametrize('setpoint', [0.01, 0.03, 0.05])
def test_a_move_from_rest_starts_when_the_actuator_applies_it(inertial, setpoint):
    # Over topics the move's first voltage reached the actuator 3-27 ms after the move
    # had started (the planning took that long in the update, or a process starved), so
    # the reference ran ahead of an actuator at rest and the feedback kicked it: 28-247 %
    # overshoot.  The move waits until the measurement shows its first voltage applied.
    goal = goal_time(inertial, 'inertial')
    for hold, stall in ((0, 0), (12, 0), (27, 0), (0, 15), (0, 27), (12, 15)):
        times, strains, voltages = over_a_link(inertial, setpoint, 2.0 * goal, hold, stall,
                                               **INERTIAL_GAINS)
        overshoot, settling = overshoot_and_settling(times, strains, setpoint)
        assert overshoot <= 0.05 and settling <= goal, (hold, stall)
        # the first voltage holds the actuator at rest (below the zipping threshold)
        assert voltages[times >= 0.0][0] < inertial.voltage_for_phi(
            geometry.PHI_ZIPPING_THRESHOLD) * 1.1
    # without the applied voltage the move starts where it is planned: it overshoots
    worst = max(overshoot_and_settling(*over_a_link(
        inertial, setpoint, 2.0 * goal, hold, stall, applied=False, **INERTIAL_GAINS)[:2],
        setpoint)[0] for hold, stall in ((27, 0), (0, 27)))
    assert worst > 0.05


def test_the_presets_shortest_move_tolerates_late_commands(inertial):
    # A starved node updates every 2 ms and its commands act 1 ms later than
    # output_delay says: the fastest move to 1 % (16 ms) overshoots by 18 %,
    # the preset's shortest move (40 ms) by about 1 %.  It settles within the
    # goal at 1 and 3 % (35 ms); the 5 % step takes 49 ms, within the factor
    # of 2 that the goals allow for a wrong model (doc/control_results.md).
    goal = goal_time(inertial, 'inertial')
    assert INERTIAL_GAINS['minimum_move_time'] == 0.04
    for setpoint in (0.01, 0.03, 0.05):
        times, strains, _ = over_a_link(inertial, setpoint, 2.0 * goal, every=2, lag=1,
                                        **INERTIAL_GAINS)
        overshoot, settling = overshoot_and_settling(times, strains, setpoint)
        assert overshoot <= 0.05
        assert settling <= (goal if setpoint < 0.05 else 2.0 * goal)
    fastest = dict(INERTIAL_GAINS, minimum_move_time=0.0)
    times, strains, _ = over_a_link(inertial, 0.01, 2.0 * goal, every=2, lag=1, **fastest)
    assert overshoot_and_settling(times, strains, 0.01)[0] > 0.1


def test_the_shortest_move_does_not_slow_a_sine(inertial, monkeypatch):
    # A sine setpoint is a new small move every sample: the preset's shortest
    # move (40 ms) is for steps, in proportion for smaller ones.  In full for
    # every sample it lags 94 degrees at 5 Hz; in proportion 23.
    frequency = 5.0

    def setpoint(t):
        return 0.03 + 0.01 * math.sin(2.0 * math.pi * frequency * (t - 0.2)) * (t >= 0.2)

    def lag_and_error():
        """Return the phase lag (degrees) and the largest error (strain) of the last periods."""
        times, strains, _, _, _ = closed_loop(inertial, inertial, setpoint,
                                              0.2 + 3.0 / frequency, **INERTIAL_GAINS)
        late = times >= 0.2 + 1.0 / frequency
        basis = np.exp(-2j * np.pi * frequency * times[late])
        reference = np.array([setpoint(t) for t in times[late]])
        gain = np.sum((strains[late] - 0.03) * basis) / np.sum((reference - 0.03) * basis)
        return -np.degrees(np.angle(gain)), np.max(np.abs(strains[late] - reference))

    lag, error = lag_and_error()
    assert lag < 30.0 and error < 0.005
    monkeypatch.setattr(strain_control, 'ASTRAY', 1e-9)    # every sample a step: the move in full
    full_lag, _ = lag_and_error()
    assert lag < full_lag / 3.0


def test_the_feedback_adds_at_most_half_the_setpoints_phi(inertial):
    # A starved loop: the measurement says the actuator is far behind, or far
    # ahead, of where the model puts it (its outputs acted late).  The
    # feedback may add or take away half of phi_eq, no more: without the
    # bound kp and kd would ask for the full 10 kV, which zips the inertial
    # actuator fully if it is held.
    setpoint = 0.03
    phi_eq = geometry.phi_for_strain(setpoint)
    for measured, rate, bound in ((0.0, -5.0, 1.5), (0.06, 5.0, 0.5)):
        controller = StrainController(inertial, output_delay=1.5e-3, **INERTIAL_GAINS)
        voltages = [controller.update(k / RATE, setpoint, setpoint, 0.0, k / RATE)
                    for k in range(200)]         # at rest at the setpoint
        assert inertial.phi(abs(voltages[-1])) == pytest.approx(phi_eq, rel=1e-3)
        for k in range(200, 205):
            voltage = controller.update(k / RATE, measured, setpoint, rate, k / RATE)
            assert inertial.phi(abs(voltage)) == pytest.approx(bound * phi_eq, rel=1e-3)
        assert controller.status.gain_correction == pytest.approx(1.0, abs=1e-3)


def test_a_move_does_not_wait_forever_for_the_applied_voltage(inertial):
    # an actuator that never reports the voltage (a monitor reading 0 V): the move
    # starts feedback_timeout after it was planned
    controller = StrainController(inertial, output_delay=1.5e-3, feedback_timeout=0.05,
                                  **INERTIAL_GAINS)
    simulator = ActuatorSimulator(inertial)
    state, command, strains = simulator.state(), 0.0, []
    for k in range(200):
        strains.append(state.strain)
        command = controller.update(k / RATE, state.strain, 0.03,
                                    state.velocity / inertial.rest_length, k / RATE, 0.0)
        state = simulator.advance(1.0 / RATE, command)
    strains = np.array(strains)
    assert np.all(strains[:45] < 0.001)          # held at rest: waiting
    assert strains[120:].min() > 0.9 * 0.03      # then moved
    assert controller.status.mode == 'closed_loop'


@pytest.mark.parametrize('delay, jitter', [(5, 5), (20, 20)])
@pytest.mark.parametrize('setpoint', [0.01, 0.03, 0.05])
def test_a_delayed_jittery_measurement_does_not_matter_with_the_right_model(
        inertial, delay, jitter, setpoint):
    # 5-10 ms and 20-40 ms between a sample and the voltage it causes: the
    # controller predicts over the delay from the measurement's time.
    goal = goal_time(inertial, 'inertial')
    times, strains, _, _, _ = closed_loop(inertial, inertial, setpoint, 2.0 * goal, delay,
                                          jitter, **INERTIAL_GAINS)
    overshoot, settling = overshoot_and_settling(times, strains, setpoint)
    assert overshoot <= 0.05 and settling <= goal


def test_a_measurement_too_late_to_act_on_leaves_the_feedforward_alone(inertial):
    # 20-40 ms late through a 1 s run: with the preset's feedback_delay_limit
    # (10 ms) the output is the feedforward, which the right model makes
    # exact; acting on such late feedback makes the 1 % step unstable.
    goal = goal_time(inertial, 'inertial')
    times, strains, _, statuses, controller = closed_loop(inertial, inertial, 0.01, 1.0, 20, 20,
                                                          **INERTIAL_GAINS)
    overshoot, settling = overshoot_and_settling(times, strains, 0.01)
    assert overshoot <= 0.05 and settling <= goal
    assert controller.status.mode == 'late' and controller.status.stale
    assert 'feedback_delay_limit 10 ms' in controller.status.message
    assert controller.status.gain_correction == statuses[100].gain_correction  # integral holds
    acting = dict(INERTIAL_GAINS, feedback_delay_limit=0.1)
    times, strains, _, _, _ = closed_loop(inertial, inertial, 0.01, 1.0, 20, 20, **acting)
    assert overshoot_and_settling(times, strains, 0.01)[0] > 1.0


def test_without_velocity_feedback_a_wrong_model_rings(inertial):
    model = inertial.with_values(load_mass=1.2 * inertial.load_mass)
    gains = dict(INERTIAL_GAINS, derivative_gain=0.0)
    times, strains, _, _, _ = closed_loop(model, inertial, 0.03, 0.3, **gains)
    assert overshoot_and_settling(times, strains, 0.03)[1] > 0.2
    times, strains, _, _, _ = closed_loop(model, inertial, 0.03, 0.3, **INERTIAL_GAINS)
    assert overshoot_and_settling(times, strains, 0.03)[1] < 0.1


def test_the_move_is_as_long_as_the_model_needs_or_as_asked(inertial, viscous):
    # the viscous actuator needs longer moves than the inertial one, larger steps longer ones
    durations = {}
    for name, actuator in (('inertial', inertial), ('viscous', viscous)):
        for setpoint in (0.01, 0.05):
            controller = StrainController(actuator)
            controller.update(0.0, 0.0, setpoint)
            durations[name, setpoint] = controller.status.move_duration
    assert durations['inertial', 0.01] < durations['inertial', 0.05] < durations['viscous', 0.01]
    assert durations['viscous', 0.01] < durations['viscous', 0.05]
    controller = StrainController(inertial, minimum_move_time=1.0)
    controller.update(0.0, 0.0, 0.05)
    assert controller.status.move_duration == 1.0
    # a step of the voltage to the equilibrium overshoots by more than 200 % (the model's
    # inertial regime); the move from rest starts at 0 V force, smoothly
    times, strains, voltages, _, _ = closed_loop(inertial, inertial, 0.05, 0.1,
                                                 **INERTIAL_GAINS)
    assert strains.max() < 1.05 * 0.05
    assert abs(voltages[0]) < inertial.voltage_for_phi(geometry.PHI_ZIPPING_THRESHOLD) * 1.1


def test_lagged_gains_put_the_first_order_loops_double_root_where_the_lag_allows():
    rise, lag = 0.53, 0.02
    gains = lagged_gains(rise, lag)
    tau = rise / math.log(9.0)
    roots = np.roots([tau, 1.0 + gains['proportional_gain'], gains['integral_gain']])
    assert roots == pytest.approx([-LAG_PHASE / lag] * 2, rel=1e-6)
    # a longer lag, a slower loop: its gains fall, kp no lower than 0
    slower = lagged_gains(rise, 4 * lag)
    assert slower['integral_gain'] < gains['integral_gain']
    assert slower['proportional_gain'] == 0.0 and slower['derivative_gain'] == 0.0
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='lag'):
            lagged_gains(rise, bad)
    with pytest.raises(ValueError, match='rise time'):
        lagged_gains(0.0, lag)


def test_autotune_follows_the_linearized_model(inertial, viscous):
    frequency, zeta = linearization(inertial, 0.03)
    assert 14.0 < frequency < 17.0 and zeta < 0.05          # rings, barely damped
    assert linearization(viscous, 0.03)[1] > 1.0           # overdamped at 3 %
    for actuator in (inertial, viscous):
        gains = autotune(actuator)
        omega = 2.0 * math.pi * linearization(actuator, 0.03)[0]
        assert gains['proportional_gain'] == pytest.approx(2.0)
        assert gains['integral_gain'] == pytest.approx(omega)
    assert autotune(inertial)['derivative_gain'] > 0.0 == autotune(viscous)['derivative_gain']
    # autotune places a triple root at -bandwidth w
    omega = 2.0 * math.pi * linearization(inertial, 0.03)[0]
    assert closed_loop_poles(inertial, **autotune(inertial, bandwidth=1.1)) == pytest.approx(
        [-1.1 * omega] * 3, rel=1e-3)
    # the viscous preset ships autotune's gains; the inertial one its kd at bandwidth 1.1,
    # with kp and ki raised (doc/control_results.md): a damped pair and a slower integral root
    assert preset_gains('fig3_viscous') == pytest.approx(autotune(viscous), rel=5e-3, abs=1e-4)
    shipped = preset_gains('fig3_inertial')
    tuned = autotune(inertial, bandwidth=1.1)
    assert shipped['derivative_gain'] == pytest.approx(tuned['derivative_gain'], rel=5e-3)
    assert shipped['proportional_gain'] > tuned['proportional_gain']
    poles = closed_loop_poles(inertial, **shipped)
    pair, (integral,) = [p for p in poles if p.imag != 0.0], [p for p in poles if p.imag == 0.0]
    assert len(pair) == 2 and -pair[0].real / abs(pair[0]) > 0.7         # damping ratio
    assert 0.0 < -integral.real < 0.5 * abs(pair[0])


@pytest.mark.parametrize('name, load_mass, setpoint', [
    ('viscous', 0.72, 0.03), ('viscous', 0.5, 0.03), ('inertial', 0.66, 0.03)])
def test_feedback_removes_the_error_of_a_wrong_model(request, make_fig3, name, load_mass,
                                                     setpoint):
    model = request.getfixturevalue(name)
    plant = make_fig3(model.viscosity).with_values(load_mass=load_mass)
    duration = 1.0 if name == 'inertial' else 3.0
    # Feedforward alone misses: the model's voltage is for the wrong load.
    times, strains, _, _, _ = closed_loop(model, plant, setpoint, duration,
                                          proportional_gain=0.0, integral_gain=0.0)
    assert steady_error(times, strains, setpoint, window=0.5) > 4 * TOLERANCE
    times, strains, _, _, controller = closed_loop(model, plant, setpoint, duration,
                                                   **GAINS[name])
    assert steady_error(times, strains, setpoint, window=0.5) < TOLERANCE
    # phi goes with 1 / M: the integral action has learnt the load ratio ...
    assert controller.status.gain_correction == pytest.approx(load_mass / model.load_mass,
                                                              rel=1e-2)
    # ... which serves another setpoint too: at rest there, the corrected
    # feedforward is the voltage that holds the real actuator at it.
    other = 2.0 * setpoint
    voltage = model.voltage_for_phi(controller.status.gain_correction
                                    * geometry.phi_for_strain(other))
    assert plant.equilibrium_strain(voltage) == pytest.approx(other, rel=TOLERANCE)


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
        return 0.05 if t < 2.0 else 0.01

    times, strains, voltages, statuses, controller = closed_loop(
        viscous, viscous, setpoint, 4.0, max_voltage=4000.0, **VISCOUS_GAINS)
    assert np.max(np.abs(voltages)) <= 4000.0
    limited = (times[:-1] > statuses[0].move_duration) & (times[:-1] < 2.0)
    assert np.count_nonzero(limited) > 1000
    assert abs(voltages[1999]) == pytest.approx(4000.0)
    assert all(status.saturated and 'max_voltage' in status.message
               for status, late in zip(statuses, limited) if late)
    # the integrator stood still while saturated: nothing to unwind afterwards
    assert all(abs(status.gain_correction - 1.0) < 0.01 for status in statuses)
    assert strains[2000] == pytest.approx(viscous.equilibrium_strain(4000.0), rel=5e-3)
    after = times >= 2.0
    overshoot, settling = overshoot_and_settling(times[after], -strains[after], -0.01, 2.0)
    assert overshoot <= 0.05 and settling <= goal_time(viscous, 'viscous')
    assert steady_error(times, strains, 0.01, window=1.0) < TOLERANCE
    assert not controller.status.saturated


def test_the_output_stays_bounded_whatever_comes_in(viscous):
    rng = np.random.default_rng(7)
    controller = StrainController(viscous, max_voltage=5000.0, proportional_gain=50.0,
                                  integral_gain=500.0, polarity_reversal_interval=0.01)
    garbage = [float('nan'), float('inf'), -float('inf'), -1.0, 10.0, 1e300, None]
    t = 0.0
    for _ in range(1500):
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
    # nothing measured yet: 0 V, or the move's feedforward, which ends at the static one
    moving = feed(controller, 0.0, 1.0, None)
    assert moving[-10:] == [pytest.approx(expected)] * 10
    assert moving[0] <= (expected if fallback == 'zero' else 0.5 * feedforward)
    assert controller.status.stale and controller.status.mode == fallback
    assert controller.status.feedback_age is None
    assert 'no strain measurement yet' in controller.status.message
    # measured until 1.5 s: closed loop
    feed(controller, 1.0, 1.501, 0.02)
    assert controller.status.mode == 'closed_loop' and not controller.status.stale
    # silent for less than the timeout: still closed loop on the last value
    closed = feed(controller, 1.501, 1.545, None)
    assert controller.status.mode == 'closed_loop'
    assert closed[-1] > feedforward                      # strain below setpoint: pushes harder
    # silent for longer: the fallback, with the age in the message
    feed(controller, 1.545, 1.555, None)
    stale = feed(controller, 1.555, 1.6, None)
    gain = controller.status.gain_correction
    assert stale == [pytest.approx(expected * math.sqrt(gain))] * len(stale)
    assert controller.status.mode == fallback
    assert controller.status.feedback_age == pytest.approx(0.099)
    assert 'no strain measurement for' in controller.status.message
    # non-finite measurements do not count as feedback
    feed(controller, 1.6, 1.7, float('nan'))
    assert controller.status.mode == fallback
    feed(controller, 1.7, 1.71, 0.03)
    assert controller.status.mode == 'closed_loop'


def test_the_feedforward_at_rest_is_the_inverse_of_the_closed_form_equilibrium(inertial):
    controller = StrainController(inertial, stale_feedback='feedforward', max_voltage=2e4,
                                  polarity_reversal_interval=0.0)
    for k, phi in enumerate((0.5, 1.0, 2.0, 4.0, 8.0)):
        strain = float(geometry.equilibrium_strain(phi))
        controller.update(10.0 * k, None, strain)
        voltage = controller.update(10.0 * k + 5.0, None, strain)
        assert controller.status.move_duration < 5.0
        assert inertial.phi(voltage) == pytest.approx(phi, rel=1e-9)


@pytest.mark.parametrize('terms', [{'stiffness': 1500.0},
                                   {'stiffness': 600.0, 'series_resistance': 1e6,
                                    'leakage_resistance': 2e7}],
                         ids=['stiffness', 'stiffness-leakage'])
def test_the_feedforward_at_rest_is_the_models_equilibrium_with_every_static_term(
        inertial, terms):
    actuator = inertial.with_values(**terms)
    controller = StrainController(actuator, stale_feedback='feedforward', max_voltage=2e4,
                                  polarity_reversal_interval=0.0)
    for k, strain in enumerate((0.01, 0.03, 0.05)):
        for t in (10.0 * k, 10.0 * k + 5.0):     # the move, then at rest (no charging lead)
            controller.update(t, None, strain)
        voltage = controller.update(10.0 * k + 6.0, None, strain)
        assert voltage == pytest.approx(actuator.voltage_for_strain(strain), rel=1e-6)
        assert actuator.equilibrium_strain(voltage) == pytest.approx(strain, rel=1e-6)
        # the terms need more voltage than the paper's model for the same strain
        assert voltage > 1.03 * inertial.voltage_for_strain(strain)


@pytest.mark.parametrize('name', ['inertial', 'viscous'])
def test_with_stiffness_the_feedforward_alone_settles_at_the_setpoint(request, name):
    actuator = request.getfixturevalue(name)
    stiff = actuator.with_values(stiffness=1500.0)     # kappa = k L / (M g) = 10.2
    setpoint = 0.03
    open_loop = {'proportional_gain': 0.0, 'integral_gain': 0.0, 'derivative_gain': 0.0}
    times, strains, voltages, _, _ = closed_loop(stiff, stiff, setpoint, 4.0,
                                                 polarity_reversal_interval=0.0, **open_loop)
    assert steady_error(times, strains, setpoint) < TOLERANCE
    assert voltages[-1] == pytest.approx(stiff.voltage_for_strain(setpoint), rel=1e-6)
    # with the gains, the closed loop meets the goals and its integral has nothing to learn
    times, strains, _, statuses, _ = closed_loop(stiff, stiff, setpoint, 4.0, **GAINS[name])
    overshoot, settling = overshoot_and_settling(times, strains, setpoint)
    assert overshoot <= 0.05
    assert settling <= goal_time(stiff, name)
    assert steady_error(times, strains, setpoint) < TOLERANCE
    assert statuses[-1].gain_correction == pytest.approx(1.0, abs=5e-3)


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
    ({'feedback_delay_limit': 0.0}, 'feedback_delay_limit'),
    ({'minimum_move_time': '1'}, 'minimum_move_time'),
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
