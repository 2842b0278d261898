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
Where the plant's 1 kHz sample loop keeps its deadlines while the host's interpreter is busy.

    python bench/bench_loop_designs.py [--joints 50] [--seconds 10] [--load 0] [--stops 20]

Three designs of the loop of N simulated fig3_inertial joints at 1 kHz, each
beside a host thread that never stops running Python (an executor that
always has work: the worst case of the plant node's executor), and
``--load`` CPU-bound processes besides (time-shared, no real-time
priority):

- thread: today's plant, hasel_ros.plant_loop's PlantLoop and Sampler in a
  thread of the host's interpreter (the executor and the sampler share the
  GIL);
- process: the same PlantLoop and Sampler in a process of their own, each
  sample written to a multiprocessing.shared_memory ring that the host
  drains (hasel_ros.loop_transport's SampleRing);
- compiled: a numba loop that releases the GIL (nogil), sleeping to each
  deadline with clock_nanosleep and stepping the joints with the
  integrator's advance_each, in a thread of the host (without guards,
  watchdog or controller: those would have to be compiled too).

Beside a bare 1 kHz sleep loop in a process of its own, run in the same
session.  Prints, per design, the samples taken per second, the missed
deadlines per 10,000 and the longest gap between two samples, then each
beside the goals of issue 34 (every joint >= 95 % of its samples, missed
deadlines <= 2x the sleep loop's); then the start-up to the first sample of
the thread and of the process, and the time from latching the emergency stop
in the host to the host holding the loop process's first sample at 0 V.

Needs the environment of tools/env.sh (source it first).
"""

import argparse
import ctypes
import functools
import multiprocessing
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_plant import BARE_LOOP  # noqa: E402

PERIOD_NS = 1_000_000
"""The sample period, ns (1 kHz)."""


def _actuators(count):
    from hasel_ros.config.paramfile import load_parameters, preset_path
    from hasel_ros.model.actuator import PouchStack
    values = load_parameters(preset_path('fig3_inertial'))
    return [PouchStack.from_mapping(values).pouch] * count


class _Log:
    def info(self, message, throttle=False):
        pass

    warning = error = info


def _loop(count):
    """Return an active PlantLoop of ``count`` simulated joints, commanded at 3 kV."""
    from hasel_ros.hardware.backend import SimulatedBackend
    from hasel_ros.plant_loop import PlantLoop
    from hasel_ros.safety import GuardLimits
    loop = PlantLoop([f'j{i}' for i in range(count)], GuardLimits(6000.0, 2.0, 0.0),
                     PERIOD_NS, _Log())
    loop.configure(SimulatedBackend(_actuators(count)), 6000.0)
    loop.activate()
    loop.offer([3000.0] * count)
    return loop


def _stamps_gap(stamps):
    stamps = np.asarray(stamps)
    return float(np.diff(stamps).max() * 1e-6) if len(stamps) > 1 else float('nan')


def busy_host(seconds, drain=None):
    """Run Python without pause for ``seconds`` (calling ``drain()`` every ms, if given)."""
    end = time.monotonic() + seconds
    next_drain = 0.0
    while (now := time.monotonic()) < end:
        sum(i * i for i in range(200))
        if drain is not None and now >= next_drain:
            drain()
            next_drain = now + 1e-3


def run_thread(count, seconds):
    """Run today's design: the Sampler in a thread of the busy host."""
    from hasel_ros.sampler import Sampler
    loop = _loop(count)
    sampler = Sampler(loop)
    stamps = []
    sampler.start(lambda sample: stamps.append(sample.stamp_ns))
    busy_host(seconds)
    sampler.stop()
    return sampler.window.samples_total, sampler.window.missed_total, _stamps_gap(stamps)


def _loop_process(count, seconds, ring_name, result):
    """Run the Sampler for run_process(), writing each sample into the ring."""
    from hasel_ros.loop_transport import SampleRing
    from hasel_ros.sampler import Sampler
    ring = SampleRing.attach(ring_name)
    loop = _loop(count)
    sampler = Sampler(loop)

    def publish(sample):
        ring.write(sample.stamp_ns, sample.readings.stroke, sample.readings.velocity,
                   sample.applied)

    sampler.start(publish)
    time.sleep(seconds)
    sampler.stop()
    result.put((sampler.window.samples_total, sampler.window.missed_total))
    ring.close()


def run_process(count, seconds):
    """Run the Sampler in a process of its own; the busy host drains the shared-memory ring."""
    from hasel_ros.loop_transport import SampleRing
    ring = SampleRing.create(count)
    context = multiprocessing.get_context('spawn')
    result = context.Queue()
    child = context.Process(target=_loop_process, args=(count, seconds, ring.name, result))
    child.start()
    stamps = []

    def drain():
        stamps.extend(sample.stamp_ns for sample in ring.read_new())

    while result.empty():               # busy from the child's start to its end
        busy_host(0.05, drain)
    samples, missed = result.get()
    child.join()
    ring.close()
    ring.unlink()
    return samples, missed, _stamps_gap(stamps)


def _compiled_loop():
    import numba

    from hasel_ros.model import integrator
    libc = ctypes.CDLL(None, use_errno=True)
    gettime = libc.clock_gettime
    gettime.argtypes, gettime.restype = [ctypes.c_int, ctypes.c_void_p], ctypes.c_int
    sleep = libc.clock_nanosleep
    sleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    sleep.restype = ctypes.c_int
    monotonic, absolute = 1, 1      # CLOCK_MONOTONIC, TIMER_ABSTIME
    advance_each = integrator.advance_each

    @numba.njit(nogil=True)
    def run(states, params, voltages, period_ns, samples, stamps, stop):
        ts = np.zeros(2, np.int64)
        gettime(monotonic, ts.ctypes.data)
        start = ts[0] * 1_000_000_000 + ts[1]
        index, taken, missed = -1, 0, 0
        while stop[0] == 0 and taken < samples:
            deadline = start + (index + 1) * period_ns
            ts[0], ts[1] = deadline // 1_000_000_000, deadline % 1_000_000_000
            sleep(monotonic, absolute, ts.ctypes.data, 0)
            gettime(monotonic, ts.ctypes.data)
            now = ts[0] * 1_000_000_000 + ts[1]
            due = max((now - start) // period_ns, index + 1)
            if index >= 0:
                missed += due - index - 1
            index = due
            advance_each(states, params, period_ns * 1e-9, voltages)
            stamps[taken] = now
            taken += 1
        return taken, missed

    return run


def run_compiled(count, seconds):
    """
    Run a numba loop without the GIL (no guards) in a thread of the busy host.

    With the ahead-of-time kernels (the install tree), whose entry points
    numba cannot call, in a process on the source tree, where numba
    compiles them.
    """
    from hasel_ros.model import ensemble, integrator
    if integrator.AHEAD_OF_TIME:
        environment = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(REPO), os.environ.get('PYTHONPATH', '')]))
        out = subprocess.run([sys.executable, __file__, '--compiled-only', '--joints', str(count),
                              '--seconds', str(seconds)], env=environment, capture_output=True,
                             text=True, check=True).stdout.split()
        return int(out[0]), int(out[1]), float(out[2])
    run = _compiled_loop()
    actuators = _actuators(count)
    simulator = ensemble.BatchSimulator(actuators)
    states, params = simulator._states.copy(), simulator._params
    voltages = np.full(count, 3000.0)
    samples = int(seconds * 1e9 // PERIOD_NS)
    stamps = np.zeros(samples, np.int64)
    stop = np.zeros(1, np.int64)
    run(states.copy(), params, voltages, PERIOD_NS, 2, stamps, stop)    # compile
    integrator.warm_up_batch_stepper()
    result = {}
    worker = threading.Thread(target=lambda: result.update(
        out=run(states, params, voltages, PERIOD_NS, samples, stamps, stop)))
    worker.start()
    busy_host(seconds)
    stop[0] = 1
    worker.join()
    taken, missed = result['out']
    return taken, missed, _stamps_gap(stamps[:taken])


def run_sleep_loop(seconds):
    """Run the bare 1 kHz sleep loop in a process of its own: (samples, missed, gap ms)."""
    out = subprocess.run([sys.executable, '-c', BARE_LOOP, str(seconds), 'sleep'],
                         capture_output=True, text=True, check=True).stdout.split()
    samples, missed, worst_lag = int(out[0]), int(out[1]), float(out[4])
    return samples, missed, 1.0 + worst_lag * 1e3


def startup_and_stop(count, stops):
    """
    Return (thread s, process s, e-stop latencies s): start-up to the first sample, each design.

    The latencies, through the loop process, ``stops`` times, (s, s): from
    latching the emergency stop in the host to the deadline of the first
    sample at 0 V, and to the host holding that sample.
    """
    from hasel_ros.hardware.backend import SimulatedBackend
    from hasel_ros.loop_process import LoopProcess, LoopSpec
    from hasel_ros.safety import GuardLimits
    from hasel_ros.sampler import Sampler
    start = time.monotonic()
    first = threading.Event()
    sampler = Sampler(_loop(count))
    sampler.start(lambda sample: first.set())
    first.wait()
    thread = time.monotonic() - start
    sampler.stop()
    start = time.monotonic()
    loop = LoopProcess(LoopSpec(tuple(f'j{i}' for i in range(count)),
                                GuardLimits(6000.0, 2.0, 0.0), 6000.0, PERIOD_NS,
                                functools.partial(SimulatedBackend, _actuators(count))))
    try:
        loop.request('configure', 6000.0)
        loop.request('activate')
        while not loop.take_samples():
            time.sleep(1e-4)
        process = time.monotonic() - start
        latencies = []
        for _ in range(stops):
            loop.emergency_stop(False)
            while not any(sample.applied[0] for sample in loop.take_samples()):
                loop.offer([3000.0] * count)
                time.sleep(1e-3)
            latched = time.monotonic_ns()
            loop.emergency_stop(True)
            stopped = []
            while not stopped:
                time.sleep(1e-4)            # the host polls, leaving the cores to the loop
                stopped = [sample for sample in loop.take_samples() if sample.applied[0] == 0.0]
            latencies.append(((stopped[0].stamp_ns - latched) * 1e-9,
                              (time.monotonic_ns() - latched) * 1e-9))
    finally:
        loop.close()
    return thread, process, latencies


def main():
    """Measure each design and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--joints', type=int, default=50)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--load', type=int, default=0, metavar='N',
                        help='CPU-bound processes running beside (default 0)')
    parser.add_argument('--stops', type=int, default=20,
                        help='emergency stops timed through the loop process (default 20)')
    parser.add_argument('--compiled-only', action='store_true', help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.compiled_only:
        print(*run_compiled(arguments.joints, arguments.seconds))
        return 0
    load = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(arguments.load)]
    try:
        print(f'{os.cpu_count()} cores, {arguments.load} CPU-bound processes beside, '
              f'{arguments.joints} joints at 1 kHz for {arguments.seconds:g} s, host busy')
        print(f'{"design":>10s} {"samples/s":>10s} {"missed/10k":>11s} {"longest gap":>12s}')
        results = {}
        for name, run in (('sleep', lambda n, s: run_sleep_loop(s)), ('thread', run_thread),
                          ('process', run_process), ('compiled', run_compiled)):
            samples, missed, gap = results[name] = run(arguments.joints, arguments.seconds)
            print(f'{name:>10s} {samples / arguments.seconds:10.1f} '
                  f'{1e4 * missed / max(samples + missed, 1):11.2f} {gap:10.2f}ms', flush=True)
        due = arguments.seconds * 1e9 / PERIOD_NS
        floor = results['sleep'][1]
        for name in ('thread', 'process', 'compiled'):
            samples, missed, _ = results[name]
            print(f'{name}: every joint {100 * samples / due:.1f} % of its samples (goal >= 95), '
                  f"missed deadlines {missed / max(floor, 1):.1f}x the sleep loop's (goal <= 2)")
        thread, process, latencies = startup_and_stop(arguments.joints, arguments.stops)
        print(f'start-up to the first sample: thread {thread * 1e3:.0f} ms, process '
              f'{process * 1e3:.0f} ms ({process / thread:.0f}x)')
        output, host = np.array(latencies).T * 1e3
        print(f'emergency stop, {len(output)} stops, latched in the host -> the first 0 V '
              f"sample's deadline: median {np.median(output):.2f} ms, worst {output.max():.2f} "
              f'ms (goal: one sample, {PERIOD_NS * 1e-6:g} ms, plus the transport); -> that '
              f'sample in the host: median {np.median(host):.2f} ms, worst {host.max():.2f} ms')
    finally:
        for process in load:
            process.kill()
            process.wait()
    return 0


if __name__ == '__main__':
    sys.exit(main())
