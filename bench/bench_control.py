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
Closed-loop control over topics in real time, in two homes, and sine tracking in the core.

    python bench/bench_control.py [--presets fig3_inertial fig3_viscous] [--model-errors]
        [--in-loop | --homes command plant] [--steps FROM:TO ...] [--runs N] [--busy K]
        [--sampler-priority P]
        [--realtime 50 | --priorities PLANT COMMAND OBSERVER LISTENER]
    python bench/bench_control.py --tracking [--plot doc/control_tracking.png]

Over topics, on real time, the controller runs in the plant's loop
(control_mode strain, the preset's gains), and the setpoints come from one
of two places: the command node (mode closed_loop, which sends them on
joint_commands; plant, command and observer as three processes, the
command node's strain_setpoint input remapped to COMMAND_INPUT so that only
the command node reaches the plant), or the bench itself on the plant's
strain_setpoint (plant and observer as two processes).  In both the bench
publishes the strain setpoint every SETPOINT_PERIOD.  For each of
STEPS (1, 3 and 5 % strain from rest, 1 to 3 %) it prints the overshoot and
the 2 % settling time (from rest: from the first sample with a voltage;
from 1 %: from the setpoint's publication; on the plant's stamps), then,
with the setpoint held, the same after the plant's load_mass goes up by
20 % (from the stamp of the plant's parameter event: when it took the new
load), and the settling after it goes back (still with the setpoint held, so
that the next step starts from a loop adapted to the preset's load).  Each step's line also
gives, over its first 2 goals, the longest time between two samples
received (a deadline the plant missed, or a sample the listener lost) and
the longest time the applied voltage did not change (no new command
reached the plant), over the diagnostics periods around it the
deadlines that the plant missed, and from rest the time from the
setpoint's publication to the first voltage applied.  A line
says what share of the plant's samples the listener got when it missed
more than MISSED_SHARE of them.

``--in-loop`` runs the three homes (HOMES: the setpoints through the command
node; from the bench on the plant's topic, the plant's loop in a thread of
its process, loop_process false; the same with the loop in a process of its
own, loop_process true), one after the other, in each run, and in the
plant's first home a 5-point JointTrajectory over 1 s and a 1 Hz sine
trajectory (RMS error against the plant's own reference through the points, and the
sine's phase lag), and ends with how many runs of the in-loop inertial 3 %
step met its goals, per design of the plant's loop, beside issue 34's (>= 29 of
30 quiet, >= 27 of 30 with ``--busy 2``, without real-time priority).
``--runs N`` repeats everything and ends with a count, per step, of the
runs that met its goals; ``--steps 0:3 1:3`` runs only those steps (%
strain); ``--sampler-priority P`` gives the plant's sampling thread alone
SCHED_FIFO P (its parameter sampler_priority); ``--busy K`` runs K CPU-bound
processes beside the rig.  ``--realtime PRIORITY`` runs the nodes at that
SCHED_FIFO priority (doc/realtime.md) and the bench's own listener one
below them; ``--priorities`` gives each node, and the listener, a priority
of its own (0: time-shared).  ``--model-errors``: the steps only, with the
controller's model off by +-20 % (viscosity, load, permittivity), the
plant as the preset says.  ``--tracking`` runs the controller on the
simulator (no ROS) with sine setpoints of 0.5-5 Hz on the inertial Fig. 3
actuator and prints the tracking error and phase lag.  Needs the
environment of tools/env.sh (source it first).
"""

import argparse
import math
import os
import subprocess
import sys
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rcl_interfaces.msg import ParameterEvent
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameter_events
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from hasel_ros.config.node_settings import PLANT
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control.model_inversion import strain_alpha
from hasel_ros.control.strain_control import StrainController
from hasel_ros.control.trajectory import StrainTrajectory
from hasel_ros.model import geometry
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.model.prediction import predict
from hasel_ros.model.simulator import ActuatorSimulator
from hasel_ros.testing.domain import claim_isolated_domain

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_plant import realtime_prefix  # noqa: E402

STEPS = ((0.0, 0.01), (0.0, 0.03), (0.0, 0.05), (0.01, 0.03))
"""(from, to) strain of each step; from 0: from rest."""
SETPOINT_PERIOD = 0.05
"""s between two publications of the setpoint (a setpoint stream is a command stream)."""
HOMES = ('command', 'plant', 'process')
"""Where the setpoints come from and where the loop runs: the command node (closed_loop) to the
plant's loop in a thread of its process; the bench on the plant's topic, to that loop ('plant')
or to the loop in a process of its own ('process', loop_process: true)."""
COMMAND_INPUT = 'bench_setpoint'
"""The topic that the command node's strain_setpoint input is remapped to."""
BAND = 0.02
SETTLING_FACTOR = {'fig3_inertial': 5.0, 'fig3_viscous': 2.0}
MODEL_ERRORS = [(name, factor) for name in ('viscosity', 'load_mass', 'relative_permittivity')
                for factor in (0.8, 1.2)]
"""--model-errors: the controller's model parameter and its factor."""
MODEL_ERROR_FACTOR = 2.0
"""With the model off, a step meets its goals within this factor of them."""
NODES = ('plant', 'command', 'observer')
MISSED_SHARE = 0.01
"""A line reports the share of samples received when the listener missed more than this."""
TRACKING_FREQUENCIES = (0.5, 1.0, 2.0, 3.0, 5.0)
"""Hz; the sine setpoint is 3 % +- 1 % strain."""


def settling(times, strains, setpoint, start):
    """Return (overshoot, 2 % settling time s) of the samples after ``start`` (s)."""
    after = times >= start
    late, values = times[after] - start, strains[after]
    if not late.size:
        return math.nan, math.nan       # no sample came (a starved machine)
    outside = np.flatnonzero(np.abs(values - setpoint) > BAND * setpoint)
    settle = (0.0 if outside.size == 0 else
              math.inf if outside[-1] + 1 >= late.size else late[outside[-1] + 1])
    return (values.max() - setpoint) / setpoint, settle


def largest_gap(stamps, start, seconds):
    """Return the longest time (s) between two received samples within [start, start + seconds]."""
    within = stamps[(stamps >= start) & (stamps <= start + seconds)]
    return float(np.diff(within).max()) if within.size > 1 else math.nan


def longest_hold(samples, start, seconds):
    """
    Return the longest time (s) between changes of the applied voltage in [start, start + seconds].

    ``samples``: rows of (stamp s, strain, applied voltage V).  While the
    loop runs every command differs from the last, so 1 ms at 1 kHz: a
    longer hold is a stretch in which no new command reached the plant.
    """
    within = samples[(samples[:, 0] >= start) & (samples[:, 0] <= start + seconds)]
    changes = within[np.flatnonzero(np.diff(within[:, 2]) != 0.0) + 1, 0]
    edges = np.concatenate(([within[0, 0]], changes, [within[-1, 0]])) if within.size else []
    return float(np.diff(edges).max()) if len(edges) > 1 else math.nan


class Rig:
    """Plant, observer (and command) as processes, and a node that listens and commands."""

    def __init__(self, preset, overrides=(), prefixes=None, home='command', sampler_priority=0):
        """
        Start the processes on a domain of their own; await samples.

        The plant runs the controller (control_mode strain).  ``home``
        'command': a command node (mode closed_loop) takes the bench's
        setpoints on COMMAND_INPUT and sends them to the plant; 'plant': the
        bench publishes them on the plant's strain_setpoint, and no command
        node runs.  ``overrides`` (-p name:=value ...) go to the plant;
        ``prefixes``: node name -> the command that runs it (chrt), if any;
        ``sampler_priority`` the plant's parameter.
        """
        _domain, self._domain_lock = claim_isolated_domain()
        binary = os.path.join(os.environ['HASEL_ROS_BIN'], '{}')
        params = str(preset_path(preset))
        prefixes = prefixes or {}
        plant = ['-p', f'sampler_priority:={sampler_priority}', '-p', 'control_mode:=strain',
                 '-p', f'loop_process:={str(home == "process").lower()}', *overrides]
        nodes = [('plant', plant), ('observer', [])]
        if home == 'command':
            nodes.append(('command', ['-p', 'mode:=closed_loop',
                                      '-r', f'strain_setpoint:={COMMAND_INPUT}']))
        self.processes = [subprocess.Popen(
            [*prefixes.get(name, ()), binary.format(name), '--ros-args', '--params-file', params,
             *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for name, extra in nodes]
        rclpy.init()
        self.node = rclpy.create_node('bench_control')
        # Taking 1 kHz joint_states, rclpy.spin_once(node) took 46 % of a core and
        # this executor 15 %: the former, at SCHED_FIFO below the nodes, lost samples.
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        self.samples, self.missed = [], []
        self.node.create_subscription(JointState, 'joint_states', self._on_sample, 1000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.changes = []               # (stamp s, name) of the plant's parameter events
        self.node.create_subscription(ParameterEvent, '/parameter_events',
                                      self._on_parameter_event, qos_profile_parameter_events)
        self.setpoint = self.node.create_publisher(
            Float64, COMMAND_INPUT if home == 'command' else 'strain_setpoint', 10)
        self.target = None
        """The strain setpoint published every SETPOINT_PERIOD (None: none)."""
        self.node.create_timer(SETPOINT_PERIOD, self._publish_setpoint)
        self.trajectory = self.node.create_publisher(JointTrajectory, 'joint_trajectory', 10)
        self.plant = AsyncParameterClient(self.node, 'plant')
        self.rest_length = PouchStack.from_mapping(load_parameters(params)).rest_length
        self.spin_until(lambda: len(self.samples) > 500 and self.setpoint.get_subscription_count())

    def _on_sample(self, message):
        stamp = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec
        self.samples.append((stamp, message.position[0] / self.rest_length, message.effort[0]))

    def _on_diagnostics(self, message):
        stamp = message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec
        for status in message.status:
            values = {pair.key: pair.value for pair in status.values}
            if status.name == 'plant: timing':
                self.missed.append((stamp, int(values['missed deadlines'])))

    def missed_around(self, start, seconds):
        """
        Return the deadlines the plant missed around [start, start + seconds] (s).

        Over the diagnostics periods (1 s) that hold that span: the plant's
        count from its last timing status before the span to its first one
        after it.
        """
        end = start + seconds
        before = [total for stamp, total in self.missed if stamp <= start]
        after = [total for stamp, total in self.missed if stamp >= end]
        return after[0] - before[-1] if before and after else math.nan

    def spin_until(self, condition, timeout=30.0):
        """Spin until ``condition()``; RuntimeError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise RuntimeError('the rig did not come up')
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds):
        """Spin for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def _publish_setpoint(self):
        if self.target is not None:
            self.setpoint.publish(Float64(data=self.target))

    def step_to(self, strain):
        """Publish the setpoint ``strain`` now, and from then on every SETPOINT_PERIOD."""
        self.target = strain
        self._publish_setpoint()

    def _on_parameter_event(self, event):
        if event.node == '/plant':
            stamp = event.stamp.sec + 1e-9 * event.stamp.nanosec
            self.changes.extend((stamp, parameter.name) for parameter in event.changed_parameters)

    def set_plant_parameter(self, name, value):
        """Set the plant's parameter ``name``; return the stamp of its parameter event, s."""
        changes = len(self.changes)
        future = self.plant.set_parameters([Parameter(name, value=value)])
        self.spin_until(lambda: future.done() and any(
            changed == name for _, changed in self.changes[changes:]))
        return next(stamp for stamp, changed in self.changes[changes:] if changed == name)

    def close(self):
        """Stop the processes and the node."""
        for process in self.processes:
            process.send_signal(subprocess.signal.SIGINT)
        for process in self.processes:
            process.wait(timeout=20)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def over_topics(preset, error=None, prefixes=None, home='command', steps=STEPS,
                sampler_priority=0):
    """
    Print the steps and the load disturbances of ``preset`` over topics; return the steps.

    ``error`` (name, factor): the controller's model has that actuator
    parameter off by the factor (the plant keeps the preset's); then only
    the steps run.  ``prefixes``: node name -> the command that runs it
    (chrt); ``home``: where the controller runs (HOMES); ``steps``: (from,
    to) strains, as STEPS; ``sampler_priority``: the plant's.  Each step is
    returned as (label, whether it met the goals: overshoot <= 5 %, 2 %
    settling <= the goal; with the model off, within MODEL_ERROR_FACTOR of them).
    """
    values = load_parameters(preset_path(preset))
    actuator = Actuator.from_mapping(values)
    goal = SETTLING_FACTOR[preset] * predict(actuator).t_rise
    overrides, label = (), f'{home:7s} {preset}'
    if error:
        name, factor = error
        overrides = ('-p', f'{name}:={getattr(actuator, name) * factor!r}')
        label = f'{label} model {name} {factor:g}x'
    rig = Rig(preset, overrides, prefixes, home, sampler_priority)
    results = []
    try:
        if error:
            # The plant's controller took its model from the parameters it started
            # with; the simulated actuator goes back to the preset's.
            rig.set_plant_parameter(name, getattr(actuator, name))
        for start, setpoint in steps:
            step = one_step(rig, label, actuator, goal, start, setpoint, disturb=not error)
            factor = MODEL_ERROR_FACTOR if error else 1.0
            met = step is not None and step[0] <= 0.05 * factor and step[1] <= goal * factor
            results.append((f'{label} {start * 100:g}->{setpoint * 100:g} %', met))
    finally:
        rig.close()
    return results


def one_step(rig, label, actuator, goal, start, setpoint, disturb):
    """
    Run and print one step from ``start`` to ``setpoint`` (and the load steps if ``disturb``).

    Return (overshoot, settling s) of the step, None if no voltage was applied.
    """
    window = max(1.0, 4.0 * goal)
    rig.step_to(start)
    rig.spin_for(max(2.0, 3.0 * goal))
    rig.samples.clear()
    published = rig.node.get_clock().now().nanoseconds * 1e-9
    rig.step_to(setpoint)
    rig.spin_for(window)
    disturbed = restored = math.inf
    if disturb:
        disturbed = rig.set_plant_parameter('load_mass', 1.2 * actuator.load_mass)
        rig.spin_for(window)
        # The load back, with the setpoint held: the next step then starts
        # from a loop adapted to the preset's load, not to the heavier one.
        restored = rig.set_plant_parameter('load_mass', actuator.load_mass)
        rig.spin_for(window)
    samples = np.array(rig.samples)
    applied = np.flatnonzero(samples[:, 2] != 0.0) if samples.size else []
    name = f'{label:14s} {start * 100:g}->{setpoint * 100:g} %'
    if not len(applied):
        print(f'{name} | no voltage was applied', flush=True)
        return None
    # From rest: from the first voltage; from a held setpoint: from its publication.
    began = samples[applied[0], 0] if start == 0.0 else published
    before = samples[samples[:, 0] < disturbed]
    missed = rig.missed_around(began, 2.0 * goal)
    step = settling(before[:, 0], before[:, 1], setpoint, began)
    gap = largest_gap(before[:, 0], began, 2.0 * goal)
    hold = longest_hold(before, began, 2.0 * goal)
    line = (f'{name} | step: overshoot {step[0] * 100:6.1f} % settling '
            f'{step[1] * 1e3:7.1f} ms (largest gap {gap * 1e3:.0f} ms, voltage unchanged up to '
            f'{hold * 1e3:.0f} ms; around it: {missed:g} missed deadlines'
            + (f'; first voltage {(began - published) * 1e3:.1f} ms after the setpoint)'
               if start == 0.0 else ')'))
    if disturb:
        loaded = samples[samples[:, 0] < restored]
        load = settling(loaded[:, 0], loaded[:, 1], setpoint, disturbed)
        back = settling(samples[:, 0], samples[:, 1], setpoint, restored)
        line += (f' | load +20 %: overshoot {load[0] * 100:6.1f} % settling '
                 f'{load[1] * 1e3:7.1f} ms | load back: settling {back[1] * 1e3:6.1f} ms')
    sample_rate = PLANT['sample_rate'].default
    received = len(samples) / (sample_rate * (samples[-1, 0] - samples[0, 0]) + 1.0)
    if received < 1.0 - MISSED_SHARE:
        line += f' | received {received:.0%} of the samples'
    print(f'{line} | goal {goal * 1e3:.0f} ms', flush=True)
    return step


FIVE_POINTS = ((0.2, 0.4, 0.6, 0.8, 1.0), (0.01, 0.03, 0.02, 0.04, 0.02))
"""The 5-point trajectory: time_from_start s, strain; from rest at 1 %."""


def trajectory_message(start, times, strains, rest_length):
    """Return the JointTrajectory of joint hasel through (``times``, ``strains``) at ``start``."""
    message = JointTrajectory(joint_names=['hasel'])
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(round(start * 1e9), 10 ** 9)
    for t, strain in zip(times, strains):
        seconds, nanoseconds = divmod(round(t * 1e9), 10 ** 9)
        message.points.append(JointTrajectoryPoint(
            positions=[strain * rest_length], time_from_start=Duration(sec=seconds,
                                                                       nanosec=nanoseconds)))
    return message


def trajectories_over_topics(preset, prefixes=None, sampler_priority=0):
    """
    Print the tracking of a JointTrajectory by the plant's loop: 5 points, and a 1 Hz sine.

    From rest at the trajectory's first strain; the error is against the
    plant's own reference through the points (hasel_ros.control.trajectory),
    on the samples' stamps.  Return (RMS error as a share of the range,
    sine phase lag deg).
    """
    stack = PouchStack.from_mapping(load_parameters(preset_path(preset)))
    sine_times = np.arange(1, 401) * 0.01
    cases = (FIVE_POINTS, (sine_times, 0.03 + 0.01 * np.sin(2 * np.pi * sine_times)))
    rig = Rig(preset, (), prefixes, 'plant', sampler_priority)
    results = []
    try:
        for case, (times, strains) in enumerate(cases):
            times, strains = np.asarray(times), np.asarray(strains)
            rest = 0.01 if case == 0 else 0.03
            rig.step_to(rest)
            rig.spin_for(2.0)
            start = rig.node.get_clock().now().nanoseconds * 1e-9 + 0.2
            rig.target = None           # the trajectory is the goal now
            rig.trajectory.publish(trajectory_message(start, times, strains, stack.rest_length))
            rig.samples.clear()
            rig.spin_for(0.2 + times[-1] + 0.2)
            samples = np.array(rig.samples)
            reference = StrainTrajectory.plan(start - 0.1, strain_alpha(rest), 0.0,
                                              start + times, strains)
            within = (samples[:, 0] >= start) & (samples[:, 0] <= start + times[-1])
            t, measured = samples[within, 0], samples[within, 1]
            wanted = np.array([geometry.strain(reference.at(moment)[0]) for moment in t])
            results.append(np.sqrt(np.mean((measured - wanted) ** 2)) / np.ptp(strains))
        late = t >= start + 1.0
        phasor = np.sum((measured[late] - 0.03) * np.exp(-2j * np.pi * (t[late] - start)))
        lag = -np.degrees(np.angle(phasor / -1j))
    finally:
        rig.close()
    print(f'plant   {preset} trajectory, 5 points over 1 s: RMS error {results[0] * 100:.2f} % '
          f'of its range | sine 1 Hz, 3 +- 1 %: RMS error {results[1] * 100:.2f} % of its range, '
          f'phase lag {lag:.2f} deg', flush=True)
    return results[0], lag


def tracking(plot=None):
    """Print (and plot) sine tracking of the inertial Fig. 3 actuator on the simulator."""
    actuator = Actuator.from_mapping(load_parameters(preset_path('fig3_inertial')))
    gains = {name: value for name, value in load_parameters(preset_path('fig3_inertial')).items()
             if name.endswith('_gain') or name == 'minimum_move_time'}
    rate, rows = 1000.0, []
    for frequency in TRACKING_FREQUENCIES:
        controller = StrainController(actuator, **gains)
        simulator = ActuatorSimulator(actuator)
        duration = 1.0 + 3.0 / frequency
        times = np.arange(int(duration * rate)) / rate
        reference = 0.03 + 0.01 * np.sin(2 * np.pi * frequency * (times - 1.0)) * (times >= 1.0)
        strains = np.empty(times.size)
        state = simulator.state()
        started = time.perf_counter()
        for k, t in enumerate(times):
            strains[k] = state.strain
            voltage = controller.update(t, state.strain, float(reference[k]),
                                        state.velocity / actuator.rest_length)
            state = simulator.advance(1.0 / rate, voltage)
        cost = (time.perf_counter() - started) / times.size
        late = times >= 1.0 + 1.0 / frequency
        basis = np.exp(-2j * np.pi * frequency * times[late])
        gain = np.sum((strains[late] - 0.03) * basis) / np.sum((reference[late] - 0.03) * basis)
        error = np.max(np.abs(strains[late] - reference[late]))
        rows.append((frequency, abs(gain), -np.degrees(np.angle(gain)), error, times, strains,
                     reference))
        print(f'sine {frequency:4.1f} Hz, 3 +- 1 %: amplitude ratio {abs(gain):5.3f}, phase lag '
              f'{rows[-1][2]:6.1f} deg, largest error {error * 100:5.3f} % strain, '
              f'{cost * 1e6:.0f} us per update', flush=True)
    if plot:
        import matplotlib
        matplotlib.use('Agg')
        from matplotlib import pyplot
        figure, (top, left, right) = pyplot.subplots(3, 1, figsize=(7, 8))
        for frequency, _, _, _, times, strains, reference in rows[::2]:
            shown = (times >= 1.0) & (times <= 1.0 + 2.0 / frequency)
            top.plot((times[shown] - 1.0) * frequency, strains[shown] * 100,
                     label=f'{frequency:g} Hz')
        top.plot((times[shown] - 1.0) * frequency, reference[shown] * 100, 'k--',
                 label='setpoint')
        top.set(xlabel='periods', ylabel='strain (%)',
                title='inertial Fig. 3 actuator, sine setpoint')
        top.legend()
        frequencies = [row[0] for row in rows]
        left.plot(frequencies, [row[2] for row in rows], 'o-')
        left.set(xlabel='frequency (Hz)', ylabel='phase lag (deg)')
        right.plot(frequencies, [row[3] * 100 for row in rows], 'o-')
        right.set(xlabel='frequency (Hz)', ylabel='largest error (% strain)')
        figure.tight_layout()
        figure.savefig(plot, dpi=90)
        print(f'plot: {plot}')


def main():
    """Run the benchmarks that the arguments ask for."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--presets', nargs='+', default=list(SETTLING_FACTOR))
    parser.add_argument('--tracking', action='store_true')
    parser.add_argument('--model-errors', action='store_true',
                        help='the steps with the model of the command node off by +-20 %% '
                        '(viscosity, load_mass, relative_permittivity), instead of the goals')
    scheduling = parser.add_mutually_exclusive_group()
    scheduling.add_argument('--realtime', type=int, default=0, metavar='PRIORITY',
                            help='run the three nodes at SCHED_FIFO PRIORITY (doc/realtime.md); '
                            'default 0: normal scheduling')
    scheduling.add_argument('--priorities', type=int, nargs=4,
                            metavar=('PLANT', 'COMMAND', 'OBSERVER', 'LISTENER'),
                            help="SCHED_FIFO priorities of each node and of the bench's "
                            'listener (0: normal scheduling)')
    parser.add_argument('--in-loop', action='store_true',
                        help="setpoints from the bench on the plant's topic beside those "
                        'through the command node, each run, and trajectories through the plant')
    parser.add_argument('--homes', nargs='+', choices=HOMES,
                        help='where the setpoints come from (default: command; both with '
                        '--in-loop)')
    parser.add_argument('--steps', nargs='+', type=step_argument, default=STEPS,
                        metavar='FROM:TO', help='steps in %% strain, e.g. 0:3 1:3 (default: '
                        '0:1 0:3 0:5 1:3)')
    parser.add_argument('--sampler-priority', type=int, default=0, metavar='PRIORITY',
                        help="the plant's sampler_priority: SCHED_FIFO for its sampling thread "
                        'alone (default 0: time-shared)')
    parser.add_argument('--runs', type=int, default=1, help='runs of everything (default 1)')
    parser.add_argument('--busy', type=int, default=0, metavar='PROCESSES',
                        help='CPU-bound processes that run beside the rig')
    parser.add_argument('--plot')
    options = parser.parse_args()
    if options.tracking:
        tracking(options.plot)
        return 0
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(options.busy)]
    try:
        steps = run_all(options)
        tally(steps, options.runs)
        in_loop_goal(steps, options)
    finally:
        for process in busy:
            process.kill()
    return 0


def step_argument(text):
    """Return (from, to) strain of a FROM:TO step in %."""
    start, _, end = text.partition(':')
    return float(start) / 100.0, float(end) / 100.0


def run_all(options):
    """Run every rig that ``options`` ask for; return the steps (over_topics) of all."""
    *nodes, listener = options.priorities or (
        [options.realtime] * len(NODES) + [max(options.realtime - 1, 0)])
    prefixes = {name: realtime_prefix(priority) for name, priority in zip(NODES, nodes)}
    if listener:
        # before rclpy starts the listener's threads, which inherit the policy
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(listener))
    homes = options.homes or (HOMES if options.in_loop else HOMES[:1])
    steps = []
    for run in range(options.runs):
        if options.runs > 1:
            print(f'run {run + 1} of {options.runs}', flush=True)
        for preset in options.presets:
            for home in homes:
                for error in (MODEL_ERRORS if options.model_errors else [None]):
                    steps += over_topics(preset, error, prefixes, home, options.steps,
                                         options.sampler_priority)
            if 'plant' in homes and not options.model_errors:
                rms, lag = trajectories_over_topics(preset, prefixes, options.sampler_priority)
                steps.append((f'plant   {preset} 5-point trajectory', rms <= 0.05))
                steps.append((f'plant   {preset} 1 Hz sine', abs(lag) <= 5.0))
    return steps


def tally(steps, runs):
    """Print, per step, in how many of the ``runs`` it met its goals."""
    if runs < 2:
        return
    print('\nmet the goals (overshoot <= 5 %, 2 % settling <= goal, twice both with the model '
          'off; trajectory RMS <= 5 % of the range; sine lag <= 5 deg):')
    for label in dict.fromkeys(label for label, _ in steps):
        outcomes = [met for name, met in steps if name == label]
        print(f'  {label:55s} {sum(outcomes):3d} of {len(outcomes)}')


IN_LOOP_STEPS = {'plant': 'plant   fig3_inertial 0->3 %',
                 'process': 'process fig3_inertial 0->3 %'}
"""The labels of the in-loop inertial 3 % step (issue 34's goal), per home."""


def in_loop_goal(steps, options):
    """Print the in-loop inertial 3 % step's runs that met its goals, beside issue 34's goal."""
    goal, where = ((27, 'beside two CPU-bound processes') if options.busy >= 2
                   else (29, 'quiet'))
    priority = (f'sampler at SCHED_FIFO {options.sampler_priority}' if options.sampler_priority
                else 'without real-time priority')
    for home, label in IN_LOOP_STEPS.items():
        outcomes = [met for name, met in steps if name == label]
        if outcomes:
            design = ('the loop in a process of its own' if home == 'process'
                      else "the sampling thread in the node's process")
            print(f'in-loop inertial 3 % step, {design}, {priority}, {options.busy} CPU-bound '
                  f'processes beside: {sum(outcomes)} of {len(outcomes)} met the goals '
                  f'(goal {where}: >= {goal} of 30)')


if __name__ == '__main__':
    sys.exit(main())
