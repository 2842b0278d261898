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

"""The three nodes together (bringup), over topics, as a user runs them."""

import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from hasel_ros.analysis import cycle_analysis
from hasel_ros.analysis.recording import joint_sample
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model import prediction
from hasel_ros.model.actuator import Actuator
from hasel_ros.nodes.bringup import parse
from hasel_ros.nodes.command import CommandNode
from hasel_ros.testing.probe import latest_status

NAMESPACE = '/rig'


def bringup(install_tree, *arguments):
    return subprocess.Popen(
        [str(install_tree / 'lib' / 'hasel_ros' / 'bringup'), '--namespace', NAMESPACE,
         *arguments], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def preset_actuator(name):
    return Actuator.from_mapping(load_parameters(preset_path(name)))


def test_command_line_parameters_override_the_preset(ros_domain):
    options, ros_arguments = parse(['bringup', '--preset', 'fig3_viscous', '--ros-args',
                                    '-p', 'amplitude:=1500.0', '-p', 'load_mass:=0.7'])
    context = rclpy.Context()
    rclpy.init(args=ros_arguments, context=context, domain_id=ros_domain)
    try:
        command = CommandNode(context=context)
        values = {p.name: p.value for p in command.get_parameters(
            ['amplitude', 'load_mass', 'viscosity'])}
        command.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert options.preset == 'fig3_viscous'
    assert values == {'amplitude': 1500.0, 'load_mass': 0.7, 'viscosity': 0.96}


def test_summary_run_measures_the_models_times(install_tree, processes):
    process = bringup(install_tree, '--preset', 'fig3_viscous', '--simulated-time',
                      '--time-scale', '5', '--cycles', '2', '--summary')
    processes.append(process)
    output, _ = process.communicate(timeout=120)
    assert process.returncode == 0, output
    rows = [line.split() for line in output.splitlines() if line.strip().startswith(('1 ', '2 '))]
    assert len(rows) == 2 and all(row[-1] == 'ok' for row in rows), output
    model = prediction.predict(preset_actuator('fig3_viscous'))
    for row in rows:
        assert float(row[4]) * 1e-3 == pytest.approx(model.t_rise, rel=0.01)
        assert float(row[5]) * 1e-3 == pytest.approx(model.t_fall, rel=0.01)
        assert row[7] == 'viscous'


def test_online_observer_agrees_with_offline_analysis(install_tree, processes, harness):
    states = harness.record(JointState, f'{NAMESPACE}/joint_states', depth=10000)
    rises = harness.record(Float64, f'{NAMESPACE}/rise_time')
    falls = harness.record(Float64, f'{NAMESPACE}/fall_time')
    processes.append(bringup(install_tree, '--preset', 'fig3_viscous', '--simulated-time',
                             '--time-scale', '2', '--cycles', '2', '--ros-args',
                             '-p', 'start_delay:=3600.0'))
    # The comparison holds only if the test hears every sample and every rise
    # and fall time from before the first voltage edge on, so the stack idles
    # at 0 V until the test is connected and then shortens the start delay.
    harness.wait_for_publishers([f'{NAMESPACE}/{topic}' for topic in (
        'joint_states', 'rise_time', 'fall_time')])
    harness.spin_until(lambda: states, 20.0)
    command = AsyncParameterClient(harness.node, f'{NAMESPACE}/command')
    assert command.wait_for_services(timeout_sec=20.0)
    future = command.set_parameters([Parameter('start_delay', value=0.5)])
    harness.spin_until(future.done, 20.0)
    assert all(result.successful for result in future.result().results)
    period = 1.0 / load_parameters(preset_path('fig3_viscous'))['frequency']

    def both_cycles_heard():
        """Return whether the two fall times and every sample of both cycles arrived."""
        if len(falls) < 2:
            return False
        first_on = next(state for state in states if state.effort[0] != 0.0)
        return (joint_sample(states[-1], 'hasel')[0]
                >= joint_sample(first_on, 'hasel')[0] + 2 * period)
    harness.spin_until(both_cycles_heard, 60.0)
    samples = np.array([joint_sample(state, 'hasel') for state in states])
    assert samples[0, 1] == 0.0 and np.allclose(np.diff(samples[:, 0]), 1e-3)
    offline = cycle_analysis.analyze(preset_actuator('fig3_viscous'), *samples.T)
    assert [m.data for m in rises[:2]] == [c.t_rise for c in offline.cycles[:2]]
    assert [m.data for m in falls[:2]] == [c.t_fall for c in offline.cycles[:2]]


@pytest.mark.parametrize('preset, setpoint, seconds', [
    ('fig3_viscous', 0.03, 6.0), ('fig3_inertial', 0.03, 2.0)])
def test_the_command_nodes_closed_loop_steps_the_plants_controller(
        install_tree, processes, harness, preset, setpoint, seconds):
    # The command node sends its setpoint parameter to the plant's loop; on
    # simulated time at 1x a stalled machine stops the nodes together.
    strain = harness.record(Float64, f'{NAMESPACE}/strain', depth=10000)
    processes.append(bringup(
        install_tree, '--preset', preset, '--simulated-time', '--ros-args',
        '-p', 'mode:=closed_loop', '-p', f'strain_setpoint:={setpoint}',
        '-p', 'control_mode:=strain'))
    harness.spin_until(lambda: len(strain) > 100, 20.0)
    harness.spin_until(lambda: len(strain) > 100 + 1000 * seconds, 20.0 + 4 * seconds)

    def settled():
        """One second of strain samples within 0.5 % of the setpoint."""
        last = np.array([m.data for m in strain[-1000:]])
        return np.max(np.abs(last - setpoint)) < 0.005 * setpoint
    # How fast it settles is bench_control's (doc/control_results.md); a loaded machine
    # slows the loop's updates, so here it gets up to three times as long.
    harness.spin_until(settled, 20.0 + 12 * seconds)
    assert len(strain) < 100 + 3000 * seconds


@pytest.mark.parametrize('preset', ['fig3_inertial', 'fig3_viscous'])
def test_the_plant_tracks_a_strain_setpoint_in_its_own_loop(install_tree, processes, harness,
                                                            preset):
    # In real time, plant and observer as processes, the setpoints from the test.
    binary = install_tree / 'lib' / 'hasel_ros'
    for name, extra in (('plant', ['-p', 'control_mode:=strain']), ('observer', [])):
        processes.append(subprocess.Popen(
            [str(binary / name), '--ros-args', '-r', f'__ns:={NAMESPACE}', '--params-file',
             str(preset_path(preset)), *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT))
    strain = harness.record(Float64, f'{NAMESPACE}/strain', depth=10000)
    setpoint = harness.node.create_publisher(Float64, f'{NAMESPACE}/strain_setpoint', 10)
    harness.node.create_timer(0.05, lambda: setpoint.publish(Float64(data=0.03)))
    harness.spin_until(lambda: len(strain) > 100, 30.0)

    def settled():
        """Half a second of the observer's strain within 2 % of the setpoint."""
        last = np.array([m.data for m in strain[-500:]])
        return len(strain) > 600 and np.max(np.abs(last - 0.03)) < 0.02 * 0.03
    harness.spin_until(settled, 30.0)


def test_sigterm_leaves_the_actuator_at_zero_volts(install_tree, processes, harness):
    states = harness.record(JointState, f'{NAMESPACE}/joint_states', depth=10000)
    commands = harness.record(Float64, f'{NAMESPACE}/voltage_command')
    process = bringup(install_tree, '--preset', 'fig3_viscous', '--ros-args', '-p',
                      'waveform:=constant')
    processes.append(process)

    def running():
        """Return whether the test hears the commands and the plant applies 6 kV."""
        return commands and states and states[-1].effort[0] == 6000.0
    harness.spin_until(running, 20.0)
    process.send_signal(signal.SIGTERM)
    output, _ = process.communicate(timeout=20)
    assert process.returncode == 0, output
    harness.spin_until(lambda: commands[-1].data == 0.0 and states[-1].effort[0] == 0.0, 5.0)
    harness.spin_for(0.1)
    assert commands[-1].data == 0.0 and states[-1].effort[0] == 0.0


def test_the_stack_senses_the_strain_from_the_amplifiers_current(install_tree, processes,
                                                                  harness):
    # The plant's electrical_states, the observer's strain_estimate and its self-sensing
    # diagnostics, over topics between processes, on a rig behind 20 MOhm.
    estimates = harness.record(Float64, f'{NAMESPACE}/strain_estimate', depth=10000)
    strains = harness.record(Float64, f'{NAMESPACE}/strain', depth=10000)
    electrical = harness.record(JointState, f'{NAMESPACE}/electrical_states', depth=10000)
    diagnostics = harness.record(DiagnosticArray, '/diagnostics')
    processes.append(bringup(install_tree, '--preset', 'fig3_viscous', '--simulated-time',
                             '--time-scale', '4', '--cycles', '3', '--ros-args',
                             '-p', 'series_resistance:=2e7', '-p', 'current_noise:=3e-6',
                             '-p', 'self_sensing:=true'))

    def sensed_cycles():
        """Return the observer's self-sensing part once it compares two cycles."""
        status, values = latest_status(diagnostics, 'self-sensing')
        return status is not None and 'capacitance e_eq' in values
    harness.spin_until(sensed_cycles, 90.0)
    status, values = latest_status(diagnostics, 'self-sensing')
    e_eq = preset_actuator('fig3_viscous').equilibrium_strain()
    assert float(values['capacitance e_eq']) == pytest.approx(e_eq, rel=0.1)
    assert abs(float(values['e_eq deviation from the stroke'])) < 0.1
    assert estimates and max(m.data for m in estimates) == pytest.approx(
        max(m.data for m in strains), rel=0.15)
    measured = [m for m in electrical if np.isfinite(m.position[0])]
    assert measured and all(m.name == ['hasel'] for m in measured)
