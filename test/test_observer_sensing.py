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

"""The observer's self-sensing: strain from electrical_states, its cycles, contacts."""

import math

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from hasel_ros.analysis import cycle_analysis
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control import waveforms
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.sensor import CurrentMonitor
from hasel_ros.model.actuator import Actuator, ParameterError, PouchStack
from hasel_ros.nodes.observer import ObserverNode
from hasel_ros.safety import GuardLimits, VoltageGuard
from hasel_ros.sensing.capacitance_map import CapacitanceMap
from hasel_ros.sensing.probe import Probe
from hasel_ros.sensing.self_sensing import SelfSensing
from hasel_ros.testing.probe import latest_status

RESISTANCE = 2e7
PERIOD = 1e-3


def sensed_rig(probe=None, observer=True):
    """
    Sense 4 cycles of the viscous Fig. 3 actuator behind 20 MOhm, its monitor at 1 % noise.

    The voltages go through a VoltageGuard, which adds the ``probe`` (Probe or None);
    ``observer``: the plant's model observer (else the charge and the lock-in).
    """
    values = {**load_parameters(preset_path('fig3_viscous')), 'series_resistance': RESISTANCE}
    actuator = Actuator.from_mapping(values)
    peak = actuator.amplitude / RESISTANCE
    backend = SimulatedBackend(actuator, monitors=CurrentMonitor(0.01 * peak, 0.005 * peak,
                                                                 seed=2))
    sensing = SelfSensing(PouchStack(actuator), PERIOD, probe=probe, observer=observer)
    guard = VoltageGuard(GuardLimits(10000.0))
    times = np.arange(round((1.5 + 4 / 0.25) / PERIOD)) * PERIOD
    voltages = waveforms.square(times, actuator.amplitude, 0.25, start_delay=1.5, cycles=4)
    strokes, capacitances = np.empty(len(times)), np.full(len(times), np.nan)
    for k, (t, voltage) in enumerate(zip(times.tolist(), voltages.tolist())):
        reading = backend.read(t)
        strokes[k] = reading.stroke
        sensed = sensing.measure(reading.current)
        if sensed.valid:
            capacitances[k] = sensed.estimate.capacitance
        guard.command(voltage, t)
        applied = guard.update(t, 0.0 if probe is None else probe.voltage(t))
        sensing.drive(applied, guard.probe)
        backend.apply(applied)
    return values, actuator, 100.0 + times, voltages, strokes, capacitances


@pytest.fixture(scope='module')
def rig():
    """Return the viscous rig without a probe, sensed by the model observer (the plant's)."""
    return sensed_rig()


def stamped(time, position, effort):
    message = JointState(name=['hasel'], position=[position], velocity=[0.0], effort=[effort])
    seconds = int(time)
    message.header.stamp.sec = seconds
    message.header.stamp.nanosec = int(round((time - seconds) * 1e9))
    return message


def make_observer(harness, values, **overrides):
    known = ('width', 'length', 'film_thickness', 'relative_permittivity', 'viscosity',
             'load_mass', 'eta', 'gravity', 'amplitude', 'series_resistance')
    parameters = [Parameter(name, value=value) for name, value in
                  {**{k: values[k] for k in known}, 'self_sensing': True, **overrides}.items()]
    return harness.add(ObserverNode(context=harness.context, parameter_overrides=parameters))


def feed(harness, observer, rig, electrical_first=False, batch=500):
    """Publish joint_states and electrical_states of every sample, waiting for each batch."""
    _, _, times, voltages, strokes, capacitances = rig
    states = harness.node.create_publisher(JointState, 'joint_states', 1000)
    electrical = harness.node.create_publisher(JointState, 'electrical_states', 1000)
    harness.spin_until(lambda: states.get_subscription_count() > 0
                       and electrical.get_subscription_count() > 0, 10.0)
    sensing = observer._joints[0].sensing
    for start in range(0, len(times), batch):
        end = min(start + batch, len(times))
        for k in range(start, end):
            pair = [(states, stamped(times[k], strokes[k], voltages[k])),
                    (electrical, stamped(times[k], capacitances[k], voltages[k]))]
            for publisher, message in (pair[::-1] if electrical_first else pair):
                publisher.publish(message)
        harness.spin_until(lambda goal=end: sensing.samples['paired'] >= goal, 10.0)


def test_the_estimate_is_published_beside_the_strain_with_cycles_of_its_own(harness, rig):
    values, actuator, times, voltages, strokes, capacitances = rig
    observer = make_observer(harness, values)
    estimates = harness.record(Float64, 'strain_estimate')
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    feed(harness, observer, rig, electrical_first=True)
    valid = np.isfinite(capacitances)
    harness.spin_until(lambda: len(estimates) == valid.sum(), 10.0)
    expected = CapacitanceMap(actuator).strain(capacitances[valid])
    assert [m.data for m in estimates] == pytest.approx(expected, abs=1e-12)
    sensing = observer._joints[0].sensing
    assert sensing.samples == {'paired': len(times), 'valid': valid.sum(), 'unpaired': 0}
    by_stroke = cycle_analysis.analyze(actuator, times, voltages, strokes)
    cycles = [c for c in sensing.analyzer.cycles if c.status == 'ok']
    assert len(cycles) >= 2, [c.status for c in sensing.analyzer.cycles]
    reference = {c.t_on: c for c in by_stroke.cycles}
    for cycle in cycles:
        reference_cycle = reference[cycle.t_on]
        assert cycle.e_eq == pytest.approx(reference_cycle.e_eq, rel=0.1)
        assert cycle.t_rise == pytest.approx(reference_cycle.t_rise, rel=0.1)
    final = f'{valid.sum()} of {len(times)} samples measured'

    def reported():
        """Return whether the diagnostics count every sample."""
        status = latest_status(diagnostics, 'self-sensing')[0]
        return status is not None and status.message == final
    harness.spin_until(reported, 5.0)
    status, entries = latest_status(diagnostics, 'self-sensing')
    assert status.level == b'\x00'
    assert 'capacitance e_eq' in entries and 'e_eq deviation from the stroke' in entries


def test_without_a_stroke_sensor_the_capacitance_is_the_strain(harness, rig):
    values, actuator, times, voltages, strokes, capacitances = rig
    observer = make_observer(harness, values, stroke_sensor=False)
    strain = harness.record(Float64, 'strain')
    rises = harness.record(Float64, 'rise_time')
    broken = rig[:4] + (np.full(len(times), 0.01),) + rig[5:]       # the stroke is ignored
    feed(harness, observer, broken)
    harness.spin_until(lambda: len(strain) == np.isfinite(capacitances).sum(), 10.0)
    assert strain[-1].data == pytest.approx(float(CapacitanceMap(actuator).strain(
        capacitances[np.isfinite(capacitances)][-1])))
    harness.spin_until(lambda: len(rises) >= 2, 5.0)
    reference = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert [m.data for m in rises[:2]] == pytest.approx([c.t_rise for c in reference[:2]],
                                                        rel=0.1)


def test_with_the_probe_the_fall_times_come_from_the_capacitance_too(harness, rig):
    # the charge and the lock-in: bench/bench_self_sensing.py's probe
    probed = sensed_rig(Probe(1000.0, 25.0, 0.08), observer=False)
    values, actuator, times, voltages, strokes, capacitances = probed
    observer = make_observer(harness, values, stroke_sensor=False)
    falls = harness.record(Float64, 'fall_time')
    rises = harness.record(Float64, 'rise_time')
    feed(harness, observer, probed)
    reference = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    harness.spin_until(lambda: len(falls) >= 3 and len(rises) >= 3, 5.0)
    assert [m.data for m in falls[:3]] == pytest.approx([c.t_fall for c in reference[:3]],
                                                        rel=0.1)
    assert [m.data for m in rises[:3]] == pytest.approx([c.t_rise for c in reference[:3]],
                                                        rel=0.1)
    blind = sensed_rig(observer=False)[5]   # the charge alone: the fall has no capacitance
    assert np.isfinite(capacitances).mean() > 0.85 > 0.7 > np.isfinite(blind).mean()
    assert np.isfinite(rig[5][round(1.5 / PERIOD):]).all()    # the observer's has


def test_self_sensing_an_ideal_source_is_refused(harness, rig):
    values = dict(rig[0], series_resistance=0.0)
    with pytest.raises(ParameterError, match='series_resistance or current_limit'):
        make_observer(harness, values)
    with pytest.raises(ParameterError, match='stroke_sensor: false needs self_sensing'):
        make_observer(harness, rig[0], self_sensing=False, stroke_sensor=False)


def test_a_changed_equilibrium_is_a_contact_on_the_latched_topic(harness, rig):
    values = rig[0]
    observer = make_observer(harness, values)
    contact = harness.record(Bool, 'contact')
    sensing = observer._joints[0].sensing
    noise = np.random.default_rng(5).normal(0.0, 0.005, 40)
    t = 200.0
    for hold in range(40):
        value = 1.39e-9 * (1.0 + noise[hold]) * (0.95 if hold >= 30 else 1.0)
        for level, capacitance in ((6000.0 * (-1) ** hold, value), (0.0, math.nan)):
            for _ in range(100):
                sensing.voltage(t, level)
                sensing.capacitance(t, capacitance)
                t += 0.01
    harness.spin_until(lambda: contact, 5.0)
    assert contact[-1].data is True and sensing.contact.contact
    assert 30 <= (sensing.contact.latest.time - 200.0) / 2.0 <= 33
