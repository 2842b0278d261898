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
Benchmark of the plant node on this machine.

    python bench/bench_plant.py [--seconds 60]

Runs the installed plant at 1 kHz on real time for ``--seconds`` and prints
its achieved rate, lag p50/p99 (how late the sampling thread took each sample
after its deadline), missed deadlines per 10,000 samples and CPU share, beside
baselines measured in the same run, each doing nothing but recording its lag:
a plain Python sleep loop on the steady clock (the floor this machine
allows), the same loop busy-waiting instead of sleeping (a full core: what it
still misses, the machine's stalls take) and a bare rclpy node with a 1 kHz
steady-clock timer.  Then runs the plant on simulated time as fast as it can
and prints its speed as a multiple of real time, and the plant's loop of the
same actuator in this process, taking and publishing samples in runs of the
model (hasel_ros.sample_span) and, the design before it, one by one.  Goals
(issue 3): < 1 missed deadline per 10,000 samples, p99 jitter < 0.5 ms;
(issue 34) >= 200x real time on simulated time.

Needs the environment of tools/env.sh (source it first).
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time
from unittest.mock import patch

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rosgraph_msgs.msg import Clock

from hasel_ros import sampler
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.model.actuator import Actuator
from hasel_ros.nodes import plant
from hasel_ros.nodes.plant_samples import SampleTopics
from hasel_ros.plant_loop import PlantLoop, SimulatedTime
from hasel_ros.safety import GuardLimits
from hasel_ros.sampler import Sampler

REPO = Path(__file__).resolve().parent.parent
PLANT = REPO / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / 'plant'

BARE_LOOP = r"""
import sys, time
import numpy as np
start, index, missed, lags = time.monotonic_ns(), 0, 0, []
end = start + int(float(sys.argv[1]) * 1e9)
sleeps = sys.argv[2] == 'sleep'
while time.monotonic_ns() < end:
    deadline = start + (index + 1) * 1_000_000
    wait = deadline - time.monotonic_ns()
    if wait > 0 and sleeps:
        time.sleep(wait * 1e-9)
    while time.monotonic_ns() < deadline:
        pass
    elapsed = time.monotonic_ns() - start
    now_index = elapsed // 1_000_000
    missed += now_index - index - 1
    index = now_index
    lags.append((elapsed - index * 1_000_000) * 1e-9)
lags = np.array(lags)
print(len(lags), missed, np.percentile(lags, 50), np.percentile(lags, 99), lags.max())
"""

BARE_TIMER = r"""
import sys, time
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
rclpy.init()
node = rclpy.create_node('bare_timer')
steady = Clock(clock_type=ClockType.STEADY_TIME)
start = steady.now().nanoseconds
lags, state = [], {'index': -1, 'missed': 0}
def tick():
    elapsed = steady.now().nanoseconds - start
    index = elapsed // 1_000_000
    if index <= state['index']:
        return
    if state['index'] >= 0:
        state['missed'] += index - state['index'] - 1
    state['index'] = index
    lags.append((elapsed - index * 1_000_000) * 1e-9)
node.create_timer(1e-3, tick, clock=steady)
deadline = time.monotonic() + float(sys.argv[1])
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
lags = np.array(lags)
print(len(lags), state['missed'], np.percentile(lags, 50), np.percentile(lags, 99), lags.max())
"""


def cpu_seconds(pid):
    """User plus system CPU time of a process, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def realtime_prefix(priority):
    """
    Return the command prefix that runs a process at SCHED_FIFO ``priority`` (0: none).

    Exits with a message if this machine does not allow it (CAP_SYS_NICE, or
    an rtprio limit, is needed; doc/realtime.md).
    """
    if not priority:
        return []
    prefix = ['chrt', '--fifo', str(priority)]
    try:
        subprocess.run([*prefix, 'true'], check=True, stderr=subprocess.PIPE)
    except (OSError, subprocess.CalledProcessError) as error:
        sys.exit(f'--realtime {priority}: cannot run at real-time priority here ({error}); '
                 'see doc/realtime.md')
    return prefix


def run_baseline(code, seconds, *arguments, prefix=()):
    """Lag statistics of a bare 1 kHz loop after ``prefix``: samples, missed, p50, p99, worst."""
    start_cpu = time.monotonic()
    process = subprocess.Popen([*prefix, sys.executable, '-c', code, str(seconds), *arguments],
                               stdout=subprocess.PIPE, text=True)
    output, _ = process.communicate()
    wall = time.monotonic() - start_cpu
    samples, missed, p50, p99, worst = output.split()
    return {'samples': int(samples), 'missed': int(missed), 'p50': float(p50),
            'p99': float(p99), 'worst': float(worst), 'wall': wall}


def last_timing(node, seconds, process):
    """Spin ``node`` for ``seconds``; return the plant's last timing key-values and CPU share."""
    latest = {}

    def on_diagnostics(message):
        for status in message.status:
            if status.name.endswith(': timing'):
                latest.clear()
                latest.update({pair.key: pair.value for pair in status.values})

    subscription = node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    time.sleep(2.0)  # let the plant start
    cpu_start, wall_start = cpu_seconds(process.pid), time.monotonic()
    while time.monotonic() - wall_start < seconds:
        rclpy.spin_once(node, timeout_sec=0.1)
    share = (cpu_seconds(process.pid) - cpu_start) / (time.monotonic() - wall_start)
    node.destroy_subscription(subscription)
    return dict(latest), share


def simulated_speed(node, seconds):
    """Return the plant's simulated seconds per real second, as fast as it can run."""
    process = subprocess.Popen([str(PLANT), '--ros-args', '-p', 'simulated_time:=true'],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    clock = []
    subscription = node.create_subscription(
        Clock, '/clock', lambda m: clock.append((time.monotonic(),
                                                 m.clock.sec + 1e-9 * m.clock.nanosec)), 100)
    try:
        deadline = time.monotonic() + seconds + 3.0
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        process.terminate()
        process.wait(timeout=10)
        node.destroy_subscription(subscription)
    measured = [entry for entry in clock if entry[0] >= clock[0][0] + 1.0]
    (wall0, sim0), (wall1, sim1) = measured[0], measured[-1]
    return (sim1 - sim0) / (wall1 - wall0)


def loop_speed(node, spans, seconds=40.0):
    """
    Return simulated s per real s of the plant's loop (1 kHz) here, publishing on ``node``.

    The plant's default actuator (the viscous Fig. 3) under a 6 kV square
    wave of 4 s, a command each batch, in the plant's batches as fast as
    possible (no waiting for a commander); ``spans``
    False takes every sample by PlantLoop.step, as the plant did before
    hasel_ros.sample_span.
    """
    loop = PlantLoop(('hasel',), GuardLimits(max_voltage=10000.0, command_timeout=0.5),
                     1_000_000, Quiet(), simulated=SimulatedTime(
                         plant.BATCH_BUDGET, plant.CATCH_UP, plant.COMMAND_WAIT,
                         plant.COMMAND_STALL))
    loop.configure(SimulatedBackend(Actuator.from_mapping(
        load_parameters(preset_path('fig3_viscous')))), 10000.0)
    loop.activate()
    topics, runner = SampleTopics(node, ('hasel',)), Sampler(loop)
    taken, target = 0, int(seconds * 1000)
    with patch.object(sampler, 'step_span', sampler.step_span if spans else
                      (lambda loop, first, most: None)):
        start = time.perf_counter()
        while taken < target:     # a command for each batch, as a commander on /clock
            loop.offer([6000.0 * ((taken // 2000) % 2)])
            taken += runner.run_batch(0.0, 250, topics.publish, lambda: False,
                                      topics.publish_span)
        return taken / 1000 / (time.perf_counter() - start)


class Quiet:
    """A log that keeps nothing."""

    def info(self, message, throttle=False):
        """Drop ``message`` (and warnings and errors)."""

    warning = error = info


def main():
    """Run the benchmarks and print the numbers."""
    parser = argparse.ArgumentParser(description='Benchmark the plant node.')
    parser.add_argument('--seconds', type=float, default=60.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('bench_plant')

    baselines = {'sleep loop, no ROS': run_baseline(BARE_LOOP, args.seconds, 'sleep'),
                 'busy loop, no ROS': run_baseline(BARE_LOOP, args.seconds, 'spin'),
                 'bare rclpy timer': run_baseline(BARE_TIMER, args.seconds)}
    process = subprocess.Popen([str(PLANT)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    try:
        timing, share = last_timing(node, args.seconds, process)
    finally:
        process.send_signal(subprocess.signal.SIGINT)
        process.wait(timeout=10)
    samples = int(timing['samples'])
    missed = int(timing['missed deadlines'])
    plant_p50 = float(timing['lag p50 (s)'])
    plant_p99 = float(timing['lag p99 (s)'])
    print(f'real time, 1 kHz, {args.seconds:g} s (lag percentiles over the last 10,000 samples)')
    print(f'  {"":22s} {"rate (Hz)":>10s} {"p50 lag":>9s} {"p99 lag":>9s} '
          f'{"missed/10k":>11s} {"CPU":>6s}')
    for label, baseline in baselines.items():
        base_rate = baseline['samples'] / baseline['wall']
        print(f'  {label:22s} {base_rate:10.1f} {baseline["p50"] * 1e3:7.3f}ms '
              f'{baseline["p99"] * 1e3:7.3f}ms '
              f'{1e4 * baseline["missed"] / (baseline["samples"] + baseline["missed"]):11.2f}')
    print(f'  {"plant":22s} {float(timing["achieved rate (samples/s of real time)"]):10.1f} '
          f'{plant_p50 * 1e3:7.3f}ms {plant_p99 * 1e3:7.3f}ms '
          f'{1e4 * missed / max(samples + missed, 1):11.2f} {100 * share:5.1f}%')
    floor = baselines['sleep loop, no ROS']
    plant_missed_share = missed / max(samples + missed, 1)
    floor_missed_share = max(floor['missed'] / (floor['samples'] + floor['missed']), 1e-9)
    print(f'  plant / sleep loop: p99 lag {plant_p99 / floor["p99"]:.2f}x, missed deadlines '
          f'{plant_missed_share / floor_missed_share:.2f}x; goals: p99 < 0.5 ms, '
          '< 1 missed per 10,000')
    speed = simulated_speed(node, min(args.seconds, 10.0))
    print(f'simulated time, as fast as possible: {speed:.1f}x real time (goal >= 200x)')
    in_runs, one_by_one = (loop_speed(node, spans) for spans in (True, False))
    print(f'  its loop in this process, 40 s of square wave: in runs of the model '
          f'{in_runs:.0f}x, one by one {one_by_one:.0f}x ({in_runs / one_by_one:.1f}x)')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
