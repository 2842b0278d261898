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

"""The device emulator as a subprocess on a real pty, and its log, for the tests."""

from pathlib import Path
import select
import signal
import subprocess
import sys
import time

import pytest

REPO = Path(__file__).resolve().parent.parent

START_TIMEOUT = 30.0
"""s to wait for the emulator's first line (imports on a loaded machine)."""


class Emulator:
    """``python -m hasel_ros.cli.emulator`` with a log and a --link in ``directory``."""

    def __init__(self, directory, *options, preset='fig3_viscous'):
        """Start it and read the pty path from its first line."""
        self.log = Path(directory) / 'device.log'
        self.link = Path(directory) / 'device'
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'hasel_ros.cli.emulator', '--preset', preset,
             '--log', str(self.log), '--link', str(self.link), *options],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready = select.select([self.process.stdout], [], [], START_TIMEOUT)[0]
        first = self.process.stdout.readline() if ready else ''
        if not first:
            self.process.kill()
            pytest.fail(f'the emulator did not start: {self.process.communicate()[1]}')
        self.first_line = first.strip()
        self.path = self.first_line.split()[-1]

    def entries(self):
        """Return the log as (device time, name, value) tuples."""
        result = []
        for line in self.log.read_text().splitlines():
            stamp, change = line.split(' ')
            name, value = change.split('=')
            result.append((float(stamp.removeprefix('t=')), name, float(value)))
        return result

    def wait_for(self, condition, what, timeout=15.0):
        """Poll the log until ``condition(entries)`` holds; fail after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not condition(self.entries()):
            if time.monotonic() > deadline:
                pytest.fail(f'timed out after {timeout} s waiting for {what}; log:\n'
                            + self.log.read_text())
            time.sleep(0.02)

    def stop(self):
        """SIGTERM it; return its exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(timeout=15)
        finally:
            self.process.stdout.close()
            self.process.stderr.close()


def running(directory):
    """Yield a function that starts an Emulator; afterwards stop every one it started."""
    started = []

    def start(*options, **kwargs):
        started.append(Emulator(directory, *options, **kwargs))
        return started[-1]
    yield start
    for each in started:
        each.stop()
