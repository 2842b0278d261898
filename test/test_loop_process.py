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

"""The plant's loop in a process of its own: samples, commands and safety across the split."""

import functools
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from hasel_ros.config.node_settings import PLANT_CONTROL_NAMES
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control.joint_control import JointControl
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.loop_process import LoopProcess, LoopSpec
from hasel_ros.model.actuator import PouchStack
from hasel_ros.safety import GuardLimits

PERIOD_NS = 1_000_000
TIMEOUT = 0.2
"""command_timeout of the loops here, s."""

HOST = r"""
import functools, json, sys, time
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.loop_process import LoopProcess, LoopSpec
from hasel_ros.model.actuator import Actuator
from hasel_ros.safety import GuardLimits
actuator = Actuator(**json.loads(sys.argv[1]))
spec = LoopSpec(('a', 'b'), GuardLimits(6000.0, 0.2, 0.0), 6000.0, 1_000_000,
                functools.partial(SimulatedBackend, [actuator, actuator]))
loop = LoopProcess(spec)
loop.request('configure', 6000.0)
loop.request('activate')
print(loop.process.pid, loop.ring.name, loop.box.name, flush=True)
while True:
    loop.offer([3000.0, 3000.0])
    time.sleep(0.01)
"""


def _segment(name):
    return Path('/dev/shm', name.lstrip('/'))


def _running(pid):
    """Whether process ``pid`` runs (a zombie that init has not reaped yet does not)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != 'Z'


def _spec(actuator, **changes):
    now = time.monotonic_ns()
    values = dict(joints=('a', 'b'), limits=GuardLimits(6000.0, TIMEOUT, 0.0),
                  voltage_limit=6000.0, period_ns=PERIOD_NS,
                  backend=functools.partial(SimulatedBackend, [actuator, actuator]),
                  stamp_origin_ns=now, monotonic_ns=now)
    values.update(changes)
    return LoopSpec(**values)


def _samples_until(loop, condition, timeout):
    samples, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        samples += loop.take_samples()
        if condition(samples):
            return samples
        time.sleep(0.01)
    raise AssertionError(f'not within {timeout} s: {len(samples)} samples')


def _commanded(loop, volts=3000.0, seconds=0.3):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        loop.offer([volts, volts])
        time.sleep(0.01)


@pytest.fixture
def loop(inertial):
    loop = LoopProcess(_spec(inertial))
    yield loop
    loop.close()


def test_commands_reach_the_joints_and_the_last_sample_is_0_v_with_nothing_left(loop):
    names = loop.ring.name, loop.box.name
    loop.request('configure', 6000.0)
    loop.request('activate')
    _commanded(loop)
    samples = _samples_until(loop, lambda s: s and s[-1].applied.tolist() == [3000.0] * 2, 5.0)
    assert samples[-1].stroke.min() > 0.0
    status = loop.close()
    assert status['outputs'] == [0.0, 0.0]
    assert not loop.process.is_alive()
    assert not any(_segment(name).exists() for name in names)


def test_an_emergency_stop_reaches_the_output_at_the_next_sample(loop):
    """The sample under way when the stop is latched may still apply; every later one is 0 V."""
    loop.request('configure', 6000.0)
    loop.request('activate')
    _commanded(loop)
    _samples_until(loop, lambda s: s and s[-1].applied[0] == 3000.0, 5.0)
    latched = time.monotonic_ns()
    loop.emergency_stop(True)
    _commanded(loop, seconds=0.1)        # refused: the stop holds
    samples = [s for s in _samples_until(loop, lambda s: len(s) > 50, 5.0)
               if s.stamp_ns >= latched]
    assert len(samples) > 1
    assert [((s.stamp_ns - latched) * 1e-6, s.applied.tolist()) for s in samples[1:]
            if s.applied.tolist() != [0.0, 0.0]] == []
    assert 'emergency stop' in loop.request('status')['holds']


def test_a_host_that_stops_commanding_gets_0_v_within_command_timeout(loop):
    loop.request('configure', 6000.0)
    loop.request('activate')
    _commanded(loop)
    last = time.monotonic_ns()
    loop.offer([3000.0, 3000.0])
    samples = _samples_until(loop, lambda s: s and s[-1].stamp_ns > last + 2 * TIMEOUT * 1e9,
                             5.0)
    # The first sample after the offer takes it (later than ``last`` if the child
    # was descheduled meanwhile); the watchdog counts from that sample.
    taken = next(s.stamp_ns for s in samples if s.stamp_ns > last)
    after = [s for s in samples if s.stamp_ns > taken + (TIMEOUT * 1e9 + 2 * PERIOD_NS)]
    assert after and all(s.applied.tolist() == [0.0, 0.0] for s in after)
    assert loop.request('status')['watchdog_trips'] >= 1


def test_the_read_only_voltage_limit_lives_in_the_loop_process(loop):
    with pytest.raises(ValueError, match='above voltage_limit 6000 V'):
        loop.set_limits(GuardLimits(6000.5, TIMEOUT, 0.0))
    loop.set_limits(GuardLimits(1000.0, TIMEOUT, 0.0))
    loop.request('configure', 6000.0)
    loop.request('activate')
    _commanded(loop)
    samples = _samples_until(loop, lambda s: s and s[-1].applied[0] != 0.0, 5.0)
    assert abs(samples[-1].applied[0]) <= 1000.0


def test_a_loop_process_that_dies_is_a_failure_and_leaves_no_segment(loop):
    names = loop.ring.name, loop.box.name
    assert loop.failure == ''
    loop.request('configure', 6000.0)
    os.kill(loop.process.pid, signal.SIGKILL)
    loop.process.join(5.0)
    assert 'plant loop process ended' in loop.failure
    with pytest.raises(RuntimeError, match='plant loop process ended'):
        loop.request('activate')
    loop.close()
    assert not any(_segment(name).exists() for name in names)


def test_a_killed_host_brings_the_outputs_to_0_v_and_leaves_no_process_or_segment(
        inertial):
    fields = {name: getattr(inertial, name) for name in inertial.__dataclass_fields__}
    host = subprocess.Popen([sys.executable, '-c', HOST, json.dumps(fields)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    child, ring, box = host.stdout.readline().split()
    time.sleep(0.3)
    killed = time.monotonic()
    host.kill()
    host.wait()
    lines = []
    for line in host.stderr:            # to the end: when the child, the last writer, ends
        lines.append((time.monotonic(), line))
    stopped = [at for at, line in lines if 'host gone: stopped at 0 V' in line]
    assert stopped, ''.join(line for _, line in lines)
    assert stopped[0] - killed < TIMEOUT + 0.5
    assert not _running(int(child))
    end = time.monotonic() + 10.0
    while time.monotonic() < end and (_segment(ring).exists() or _segment(box).exists()):
        time.sleep(0.05)
    assert not _segment(ring).exists() and not _segment(box).exists()


def test_sigterm_to_the_loop_process_ends_it_at_0_v_and_ctrl_c_is_left_to_the_host(loop):
    loop.request('configure', 6000.0)
    loop.request('activate')
    _commanded(loop)
    os.kill(loop.process.pid, signal.SIGINT)       # the terminal's Ctrl-C: ignored
    _commanded(loop, seconds=0.2)
    assert loop.failure == '' and loop.request('status')['outputs'] == [3000.0, 3000.0]
    os.kill(loop.process.pid, signal.SIGTERM)
    loop.process.join(5.0)
    assert loop.process.exitcode == 0
    samples = _samples_until(loop, lambda s: s and s[-1].applied.tolist() == [0.0, 0.0], 1.0)
    assert samples[-1].applied.tolist() == [0.0, 0.0]
    assert 'plant loop process ended (exit code 0)' in loop.failure


def _first_move_caches(loop):
    """Return what the loop's process holds of a move's first sample: (shape tables, modules)."""
    from hasel_ros.control.model_inversion import shape_table
    modules = [name for name in ('scipy.linalg', 'scipy.interpolate') if name in sys.modules]
    return shape_table.cache_info().currsize, modules


def test_a_controller_handed_to_the_loop_process_is_ready_for_its_first_move_there(loop):
    """Unpickled in the child, a JointControl fills what its first move would (tens of ms)."""
    values = load_parameters(preset_path('fig3_inertial'))
    settings = dict({name: values[name] for name in PLANT_CONTROL_NAMES if name in values},
                    max_voltage=6000.0)
    stack = PouchStack.from_mapping(values)
    assert loop.request('call', _first_move_caches)[0] == 0
    loop.request('parts', JointControl([stack] * 2, [settings] * 2, TIMEOUT, 1e-3), None)
    assert loop.request('call', _first_move_caches) == (1, ['scipy.linalg', 'scipy.interpolate'])


def _imported(loop, name):
    """Return whether the module ``name`` is imported in the loop's process."""
    return name in sys.modules


def test_the_loop_process_imports_the_spec_modules_before_it_starts(inertial, loop):
    """Modules the host's requests need are imported at the start, not in the first request."""
    assert not loop.request('call', _imported, 'hasel_ros.loop_changes')
    ready = LoopProcess(_spec(inertial, modules=('hasel_ros.loop_changes',)))
    try:
        assert ready.request('call', _imported, 'hasel_ros.loop_changes')
    finally:
        ready.close()
