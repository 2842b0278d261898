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

"""The device emulator: its logic in device time, and the executable on a real pty."""

import argparse
import io
import os
import subprocess
import time

import emulator_process
import pytest
import serial

from hasel_ros.cli import emulator as emulator_cli
from hasel_ros.hardware import emulated_device, protocol


@pytest.fixture
def emulator(tmp_path):
    yield from emulator_process.running(tmp_path)


def test_fault_syntax():
    assert emulator_cli.parse_fault('trip@2') == emulated_device.Fault('trip', 2.0, 0.5)
    assert emulator_cli.parse_fault('drop@1.5+0.2:0.25') == emulated_device.Fault(
        'drop', 1.5, 0.2, 0.25)
    assert emulator_cli.parse_fault('dropout@3+1:absent').value == 'absent'
    for bad, message in (('boom@1', 'KIND one of drop, garble'), ('trip', 'KIND@START'),
                         ('trip@x', 'KIND@START'), ('trip@1+0', 'DURATION > 0'),
                         ('trip@1:5', 'takes no VALUE'), ('drop@1:2', 'out of range'),
                         ('dropout@1:gone', ':invalid or :absent')):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            emulator_cli.parse_fault(bad)


def device(inertial, *faults, watchdog=0.1, rate=100.0):
    log = io.StringIO()
    identity = protocol.Identity(1, 8000.0, 2e5, rate, watchdog, 'unit')
    return emulated_device.Device(inertial, identity, faults, log), log


def changes(log):
    return [tuple(part.split('=')[1] for part in line.split(' '))
            for line in log.getvalue().splitlines()]


def test_device_limits_slew_and_watchdog_in_device_time(inertial):
    unit, log = device(inertial)
    unit.tick()
    assert unit.handle(b'V 100\n', 0.0) == b'ERR V 4 not armed\n'
    assert unit.handle(b'ARM\n', 0.0) == b'OK ARM\n'
    assert unit.handle(b'V 9000\n', 0.0).startswith(b'ERR V 3 9000.0 V above 8000.0 V')
    assert unit.handle(b'V 4000\n', 0.0) == b'OK V\n'
    samples = [protocol.parse_line(unit.tick()) for _ in range(30)]
    # 2e5 V/s at 100 Hz: 2000 V a sample, then held; the watchdog (0.1 s) ends it.
    assert [s.voltage for s in samples[:3]] == [2000.0, 4000.0, 4000.0]
    first_off = next(s for s in samples if not s.armed)
    assert first_off.time == pytest.approx(0.11) and first_off.watchdog_expired
    assert first_off.voltage == 0.0
    assert changes(log) == [('0.000000', '1'), ('0.010000', '2000.0'),
                            ('0.020000', '4000.0'), ('0.110000', '1'),
                            ('0.110000', '0.0'), ('0.110000', '0')]
    assert [c for c in samples if c.counter == 5][0].time == pytest.approx(0.05)


def test_device_trip_refuses_arm_until_it_clears(inertial):
    unit, log = device(inertial, emulated_device.Fault('trip', 0.05, 0.05), watchdog=1.0)
    unit.tick()
    unit.handle(b'ARM\n', 0.0)
    unit.handle(b'V 3000\n', 0.0)
    samples = [protocol.parse_line(unit.tick()) for _ in range(5)]
    assert samples[-1].tripped and not samples[-1].armed and samples[-1].voltage == 0.0
    assert unit.handle(b'ARM\n', 0.05).startswith(b'ERR ARM 5')
    samples = [protocol.parse_line(unit.tick()) for _ in range(5)]
    assert not samples[-1].tripped
    assert unit.handle(b'ARM\n', 0.1) == b'OK ARM\n'
    assert ('0.050000', '1') in changes(log) and ('0.100000', '0') in changes(log)


def test_device_sensor_dropout_and_monitor_faults(inertial):
    unit, _ = device(inertial, emulated_device.Fault('dropout', 0.02, 0.02, 'invalid'),
                     emulated_device.Fault('dropout', 0.05, 0.02, 'absent'),
                     emulated_device.Fault('monitor', 0.08, 0.01, 700.0))
    lines = [unit.tick() for _ in range(10)]
    assert [line is None for line in lines] == [False] * 5 + [True] * 2 + [False] * 3
    invalid = protocol.parse_line(lines[2])
    assert not invalid.sensor_valid and invalid.flags == protocol.SENSOR_INVALID
    assert protocol.parse_line(lines[8]).voltage == 700.0


def test_the_executable_on_a_pty(emulator):
    started = emulator('--max-voltage', '5000', '--watchdog', '0.2', '--rate', '100')
    assert started.first_line.startswith('emulator: protocol 1, 100 Hz, device /dev/')
    assert os.readlink(started.link) == started.path
    port = serial.Serial(started.path, timeout=0.05)
    port.reset_input_buffer()
    port.write(b'\nID\nFIRE\nV 6000\nARM\nV 4500\nSYNC 7\n' + b'V' * 100 + b'\n')
    replies = []
    deadline = time.monotonic() + 15.0
    while len(replies) < 7 and time.monotonic() < deadline:
        line = port.readline()
        if line.startswith((b'OK', b'ERR', b'ID')):
            replies.append(line)
    assert replies[0] == b'ID 1 5000 1e+06 100 0.2 hasel_ros emulator\n'
    assert replies[1:] == [b'ERR ? 1 unknown command\n',
                           b'ERR V 3 6000.0 V above 5000.0 V\n', b'OK ARM\n', b'OK V\n',
                           b'OK SYNC 7\n', b'ERR ? 1 line too long\n']
    started.wait_for(lambda log: any(n == 'watchdog' for _, n, _ in log), 'the watchdog')
    port.close()
    assert started.stop() == 0
    log = started.entries()
    armed = next(t for t, n, _ in log if n == 'armed')
    expired = next(t for t, n, _ in log if n == 'watchdog')
    assert max(v for _, n, v in log if n == 'voltage') == 4500.0
    # The last command was the V 4500 right after ARM: 0 V one watchdog period later.
    assert 0.2 <= expired - armed <= 0.2 + 0.05
    assert not started.link.exists()


def test_the_installed_executable_and_its_errors(install_tree):
    executable = install_tree / 'lib' / 'hasel_ros' / 'emulator'
    usage = subprocess.run([str(executable), '--help'], capture_output=True, text=True,
                           timeout=60)
    assert usage.returncode == 0
    assert all(kind in usage.stdout for kind in emulated_device.FAULT_KINDS)
    bad = subprocess.run([str(executable), '--preset', 'fig3_viscous', '--fault', 'boom@1'],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'KIND one of drop' in bad.stderr and not bad.stdout


def test_a_host_that_does_not_read_gets_whole_lines_when_it_reads_again():
    terminal = emulator_cli.Terminal()
    try:
        lines = [f'S {k} {k / 1000:.6f} 0.00145712 6000.0 6.45666695e-07 1\n'.encode()
                 for k in range(5000)]             # far more than the pty's buffer holds
        for line in lines:
            terminal.write(line)
        received = b''
        with open(terminal.path, 'rb', buffering=0) as host:
            os.set_blocking(host.fileno(), False)
            for line in lines[:20]:                # the reader is back: the rest flows again
                while True:
                    try:
                        chunk = host.read(65536)
                    except BlockingIOError:
                        chunk = None
                    if not chunk:
                        break
                    received += chunk
                terminal.write(line)
    finally:
        terminal.close()
    got = received.decode().splitlines(keepends=True)
    assert len(got) < len(lines)                   # the full buffer dropped lines
    assert all(line.encode() in lines for line in got)     # but never a part of one
