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
Closed-loop control over topics in real time, and sine tracking in the core.

    python bench/bench_control.py [--presets fig3_inertial fig3_viscous] [--model-errors]
        [--realtime 50 | --priorities PLANT COMMAND OBSERVER LISTENER]
    python bench/bench_control.py --tracking [--plot doc/control_tracking.png]

Over topics: plant, command (mode closed_loop, the preset's gains) and
observer run as three processes on real time; for steps to 1, 3 and 5 %
strain from rest it prints the overshoot and the 2 % settling time (from
the first sample with a voltage, on the plant's stamps), then, with the
setpoint held, the same after the plant's load_mass goes up by 20 % (from
the stamp of the plant's parameter event: when it took the new load), the
settling after it goes back (still with the setpoint held, so that the next
step starts from a loop adapted to the preset's load), and the command
node's measured feedback delay (its diagnostics: from the joint_states
stamp to the voltage's publication).  Each step's line also gives, over
its first 2 goals, the longest time between two samples received (a
deadline the plant missed, or a sample the listener lost) and the longest
time the applied voltage did not change (no new command reached the
plant), and, over the diagnostics periods around it, the deadlines that
the plant missed and the largest feedback delay.  ``--realtime PRIORITY``
runs the three nodes at that SCHED_FIFO priority (doc/realtime.md) and the
bench's own listener one below them: time-shared, it lost whole steps'
samples to them (which read as "no voltage was applied").
``--priorities`` gives each node, and the listener, a priority of its own
(0: time-shared).  A line says what share of the plant's samples the
listener got when it missed more than
MISSED_SHARE of them.  ``--model-errors``: the
steps only, with the command node's model off by +-20 % (viscosity, load,
permittivity), the plant as the preset says.  ``--tracking`` runs the
controller on the simulator (no ROS) with sine setpoints of 0.5-5 Hz on the
inertial Fig. 3 actuator and prints the tracking error and phase lag.
Needs the environment of tools/env.sh (source it first).
"""

import argparse
import math
import os
import subprocess
import sys
import time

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

from hasel_ros.config.node_settings import PLANT
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control.strain_control import StrainController
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.model.prediction import predict
from hasel_ros.model.simulator import ActuatorSimulator
from hasel_ros.testing.domain import claim_isolated_domain

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_plant import realtime_prefix  # noqa: E402

SETPOINTS = (0.01, 0.03, 0.05)
BAND = 0.02
SETTLING_FACTOR = {'fig3_inertial': 5.0, 'fig3_viscous': 2.0}
MODEL_ERRORS = [(name, factor) for name in ('viscosity', 'load_mass', 'relative_permittivity')
                for factor in (0.8, 1.2)]
"""--model-errors: the command node's model parameter and its factor."""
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
    """Plant, command and observer as processes, and a node that listens and commands."""

    def __init__(self, preset, command_overrides=(), prefixes=None):
        """
        Start the three processes on a domain of their own; await samples.

        ``prefixes``: node name -> the command that runs it (chrt), if any.
        """
        _domain, self._domain_lock = claim_isolated_domain()
        binary = os.path.join(os.environ['HASEL_ROS_BIN'], '{}')
        params = str(preset_path(preset))
        prefixes = prefixes or {}
        self.processes = [subprocess.Popen(
            [*prefixes.get(name, ()), binary.format(name), '--ros-args', '--params-file', params,
             *extra],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for name, extra in (('plant', []), ('observer', []),
                                ('command', ['-p', 'mode:=closed_loop', *command_overrides]))]
        rclpy.init()
        self.node = rclpy.create_node('bench_control')
        # Taking 1 kHz joint_states, rclpy.spin_once(node) took 46 % of a core and
        # this executor 15 %: the former, at SCHED_FIFO below the nodes, lost samples.
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        self.samples, self.delays, self.missed = [], [], []
        self.node.create_subscription(JointState, 'joint_states', self._on_sample, 1000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.load_changes = []
        self.node.create_subscription(ParameterEvent, '/parameter_events',
                                      self._on_parameter_event, qos_profile_parameter_events)
        self.setpoint = self.node.create_publisher(Float64, 'strain_setpoint', 10)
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
            if 'feedback delay mean (s)' in values:         # a closed-loop command node
                self.delays.append((stamp, float(values['feedback delay mean (s)']),
                                    float(values['feedback delay max (s)'])))
            elif status.name == 'plant: timing':
                self.missed.append((stamp, int(values['missed deadlines'])))

    def timing_around(self, start, seconds):
        """
        Return (missed deadlines, largest feedback delay s) around [start, start + seconds].

        Over the diagnostics periods (1 s) that hold that span: the plant's
        count from its last timing status before the span to its first one
        after it, and the command node's statuses up to its first one after it
        (all since the span's start, if that one has not come yet).
        """
        end = start + seconds
        before = [total for stamp, total in self.missed if stamp <= start]
        after = [total for stamp, total in self.missed if stamp >= end]
        closing = min((stamp for stamp, _, _ in self.delays if stamp >= end), default=math.inf)
        delays = [largest for stamp, _, largest in self.delays if start < stamp <= closing]
        missed = after[0] - before[-1] if before and after else math.nan
        return missed, max(delays, default=math.nan)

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

    def _on_parameter_event(self, event):
        if event.node == '/plant' and any(parameter.name == 'load_mass'
                                          for parameter in event.changed_parameters):
            self.load_changes.append(event.stamp.sec + 1e-9 * event.stamp.nanosec)

    def set_load(self, load_mass):
        """Set the plant's load_mass, kg; return the stamp of its parameter event, s."""
        changes = len(self.load_changes)
        future = self.plant.set_parameters([Parameter('load_mass', value=load_mass)])
        self.spin_until(lambda: future.done() and len(self.load_changes) > changes)
        return self.load_changes[-1]

    def close(self):
        """Stop the processes and the node."""
        for process in self.processes:
            process.send_signal(subprocess.signal.SIGINT)
        for process in self.processes:
            process.wait(timeout=20)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def over_topics(preset, error=None, prefixes=None):
    """
    Print the steps and the load disturbances of ``preset`` over topics.

    ``error`` (name, factor): the command node's model has that actuator
    parameter off by the factor (the plant keeps the preset's); then only
    the steps run.  ``prefixes``: node name -> the command that runs it (chrt).
    """
    values = load_parameters(preset_path(preset))
    actuator = Actuator.from_mapping(values)
    sample_rate = values.get('sample_rate', PLANT['sample_rate'].default)
    goal = SETTLING_FACTOR[preset] * predict(actuator).t_rise
    window = max(1.0, 4.0 * goal)
    overrides, label = (), preset
    if error:
        name, factor = error
        overrides = ('-p', f'{name}:={getattr(actuator, name) * factor!r}')
        label = f'{preset} model {name} {factor:g}x'
    rig = Rig(preset, overrides, prefixes)
    try:
        for setpoint in SETPOINTS:
            rig.setpoint.publish(Float64(data=0.0))
            rig.spin_for(max(2.0, 3.0 * goal))
            rig.samples.clear()
            rig.setpoint.publish(Float64(data=setpoint))
            rig.spin_for(window)
            if error:
                disturbed = restored = math.inf
            else:
                disturbed = rig.set_load(1.2 * actuator.load_mass)
                rig.spin_for(window)
                # The load back, with the setpoint held: the next step then starts
                # from a loop adapted to the preset's load, not to the heavier one.
                restored = rig.set_load(actuator.load_mass)
                rig.spin_for(window)
            samples = np.array(rig.samples)
            applied = np.flatnonzero(samples[:, 2] != 0.0) if samples.size else []
            if not len(applied):
                print(f'{label:14s} {setpoint * 100:4.0f} % | no voltage was applied', flush=True)
                continue
            start = samples[applied[0], 0]
            before = samples[samples[:, 0] < disturbed]
            missed, delay = rig.timing_around(start, 2.0 * goal)
            step = settling(before[:, 0], before[:, 1], setpoint, start)
            gap = largest_gap(before[:, 0], start, 2.0 * goal)
            hold = longest_hold(before, start, 2.0 * goal)
            line = (f'{label:14s} {setpoint * 100:4.0f} % | step: overshoot '
                    f'{step[0] * 100:6.1f} % settling {step[1] * 1e3:7.1f} ms (largest gap '
                    f'{gap * 1e3:.0f} ms, voltage unchanged up to {hold * 1e3:.0f} ms; around '
                    f'it: {missed:g} missed deadlines, feedback delay up to {delay * 1e3:.1f} ms)')
            if not error:
                loaded = samples[samples[:, 0] < restored]
                load = settling(loaded[:, 0], loaded[:, 1], setpoint, disturbed)
                back = settling(samples[:, 0], samples[:, 1], setpoint, restored)
                line += (f' | load +20 %: overshoot {load[0] * 100:6.1f} % settling '
                         f'{load[1] * 1e3:7.1f} ms | load back: settling {back[1] * 1e3:6.1f} ms')
            received = len(samples) / (sample_rate * (samples[-1, 0] - samples[0, 0]) + 1.0)
            if received < 1.0 - MISSED_SHARE:
                line += f' | received {received:.0%} of the samples'
            print(f'{line} | goal {goal * 1e3:.0f} ms', flush=True)
    finally:
        rig.close()
    if rig.delays:
        _, means, maxima = np.array(rig.delays).T
        print(f'{label:14s} feedback delay (joint_states stamp to publication): mean '
              f'{means.mean() * 1e3:.2f} ms, largest {maxima.max() * 1e3:.2f} ms')


def tracking(plot=None):
    """Print (and plot) sine tracking of the inertial Fig. 3 actuator on the simulator."""
    actuator = Actuator.from_mapping(load_parameters(preset_path('fig3_inertial')))
    gains = {name: value for name, value in load_parameters(preset_path('fig3_inertial')).items()
             if name.endswith('_gain') or name == 'setpoint_transition_time'}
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
    parser.add_argument('--plot')
    options = parser.parse_args()
    if options.tracking:
        tracking(options.plot)
        return 0
    *nodes, listener = options.priorities or (
        [options.realtime] * len(NODES) + [max(options.realtime - 1, 0)])
    prefixes = {name: realtime_prefix(priority) for name, priority in zip(NODES, nodes)}
    if listener:
        # before rclpy starts the listener's threads, which inherit the policy
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(listener))
    for preset in options.presets:
        if options.model_errors:
            for error in MODEL_ERRORS:
                over_topics(preset, error, prefixes)
        else:
            over_topics(preset, prefixes=prefixes)
    return 0


if __name__ == '__main__':
    sys.exit(main())
