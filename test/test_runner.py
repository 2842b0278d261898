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

"""runner.run's guards: start-up objects frozen out of the collector, a bounded teardown."""

import gc
import subprocess
import sys
import time

from rclpy.node import Node

from hasel_ros.nodes import runner

TEARDOWN = '''
import sys, time
from rclpy.node import Node
from hasel_ros.nodes import runner

runner.SHUTDOWN_TIMEOUT = 1.0
events_executor = runner.EventsExecutor


class BrokenExecutor:
    """The EventsExecutor, except that shutdown() hangs or raises (sys.argv[1])."""

    def __init__(self):
        self._executor = events_executor()

    def __getattr__(self, name):
        return getattr(self._executor, name)

    def shutdown(self):
        if sys.argv[1] == 'hang':
            time.sleep(60.0)
        raise RuntimeError('shutdown failed')


class Stopping(Node):
    def __init__(self):
        super().__init__('broken_teardown')

    def stop(self):
        print('stopped at 0 V', flush=True)


runner.EventsExecutor = BrokenExecutor
try:
    runner.run([Stopping], args=['broken_teardown'], until=lambda nodes: True)
except RuntimeError as error:
    print(error, flush=True)
time.sleep(2.0)          # past SHUTDOWN_TIMEOUT
print('alive', flush=True)
'''


def broken_teardown(repo, how):
    """Run TEARDOWN with shutdown() that does ``how`` ('hang', 'raise'); return (result, s)."""
    started = time.monotonic()
    result = subprocess.run([sys.executable, '-c', TEARDOWN, how], cwd=repo,
                            capture_output=True, text=True, timeout=30)
    return result, time.monotonic() - started


def test_a_teardown_that_hangs_after_the_last_zero_volts_is_cut(repo):
    # Seen at SCHED_FIFO: a command node spun a core in executor.shutdown() for good.
    result, elapsed = broken_teardown(repo, 'hang')
    assert result.stdout.strip() == 'stopped at 0 V'    # the nodes stopped first
    assert result.returncode == 1
    assert 'Timeout' in result.stderr and 'shutdown' in result.stderr   # where it hung
    assert elapsed < 20.0


def test_a_teardown_that_raises_leaves_no_bound_behind(repo):
    result, _ = broken_teardown(repo, 'raise')
    assert result.stdout.splitlines() == ['stopped at 0 V', 'shutdown failed', 'alive'], (
        result.stderr)
    assert result.returncode == 0


class Counting(Node):
    """A node that only exists."""

    def __init__(self):
        super().__init__('counting')


def test_start_up_objects_are_frozen_while_spinning_and_thawed_after():
    frozen = []
    status = runner.run([Counting], args=['counting'],
                        until=lambda nodes: frozen.append(gc.get_freeze_count()) or True)
    assert status == 0
    assert frozen and frozen[0] > 10000      # the modules and the node, out of the collector
    assert gc.get_freeze_count() == 0        # the caller (this test process) is as it was
