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

"""SerialBackend against the device emulator over a real pseudo-terminal."""

import os
import signal
import subprocess
import sys
import time

import emulator_process
import pytest

from hasel_ros.hardware.backend import BackendError
from hasel_ros.hardware.serial_backend import SerialBackend

RATE = 200.0
"""The emulator's default sample rate, Hz."""

WATCHDOG = 0.25
"""The emulator's default watchdog period, s."""

FAULT_START = 1.0
"""Device time at which every injected fault starts, s."""


@pytest.fixture
def emulator(tmp_path):
    yield from emulator_process.running(tmp_path)


def drive(backend, voltage, until, timeout=15.0):
    """Read and apply ``voltage`` until ``until(reading)``; return the readings."""
    readings = []
    deadline = time.monotonic() + timeout
    while not readings or not until(readings[-1]):
        if time.monotonic() > deadline:
            pytest.fail(f'no such reading within {timeout} s; last {readings[-1:]}')
        readings.append(backend.read(0.0))
        backend.apply(voltage)
        time.sleep(0.001)
    return readings


def test_identify_arm_and_a_step_that_matches_the_model(emulator, viscous):
    device = emulator('--max-voltage', '8000', '--max-slew', '2e5', '--watchdog', '0.3')
    backend = SerialBackend(device.path)
    info = backend.configure()
    assert (info.max_voltage, info.max_slew_rate, info.watchdog_period) == (8000.0, 2e5, 0.3)
    assert info.name.startswith('hasel_ros emulator (protocol 1, 200 Hz')
    backend.activate()
    armed_at = backend.sample.time
    device.wait_for(lambda log: ('armed', 1.0) in [(n, v) for _, n, v in log], 'armed=1')
    readings = drive(backend, 6000.0, lambda _: backend.sample.time > armed_at + 3.0)
    final = readings[-1]
    assert final.stroke / viscous.rest_length == pytest.approx(
        viscous.equilibrium_strain(6000.0), rel=0.01)
    assert final.voltage == 6000.0
    assert max(r.velocity for r in readings) > 0.0 and abs(final.velocity) < 1e-4
    with pytest.raises(BackendError, match='refused: the device limit is 8000 V'):
        backend.apply(8000.5)
    backend.cleanup()
    log = device.entries()
    voltages = [v for _, name, v in log if name == 'voltage']
    # The output ramped at the device's slew limit, never past the command.
    assert voltages[:6] == [1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0]
    assert max(voltages) == 6000.0
    assert [(n, v) for _, n, v in log[-2:]] == [('voltage', 0.0), ('armed', 0.0)]


def test_unread_gives_each_sample_a_read_passed_over_once(emulator):
    backend = SerialBackend(emulator().path)
    backend.configure()
    backend.activate()

    def consecutive(before, passed, after):
        """Whether the samples' device times follow each other by one period."""
        times = [before.time] + [float(readings.time[0]) for readings in passed] + [after.time]
        return [round((b - a) * RATE) for a, b in zip(times, times[1:])] == [1] * (len(times) - 1)
    first = backend.read(0.0)
    time.sleep(0.05)                                # about 10 samples at 200 Hz
    latest = backend.read(0.0)
    passed = backend.unread()
    assert len(passed) >= 3 and consecutive(first, passed, latest)
    assert all(readings.voltage[0] == 0.0 and readings.current.shape == (1,)
               for readings in passed)
    repeats = 0
    while (following := backend.read(0.0)).time == latest.time:
        repeats += 1
        assert backend.unread() == ()               # a repeat passed over nothing
        time.sleep(0.001)
    assert repeats and consecutive(latest, backend.unread(), following)
    backend.cleanup()


def test_re_arming_after_a_pause_longer_than_the_sample_timeout_reads_a_fresh_sample(emulator):
    # At 20 Hz the resync and the ARM come back between two samples: the
    # first read after activate() must not see the pause as a dropout.
    backend = SerialBackend(emulator('--rate', '20').path)
    backend.configure()
    for _ in range(3):
        backend.activate()
        armed_at = backend.sample.time
        backend.read(0.0)
        backend.deactivate()
        time.sleep(2.0 * backend.sample_timeout)    # inactive: nobody reads
        backend.activate()
        reading = backend.read(0.0)
        assert reading.time > armed_at and backend.sample.armed
        backend.deactivate()
    backend.cleanup()


BRIDGE = """
import sys, time
from hasel_ros.hardware.serial_backend import SerialBackend
# Generous timeouts: this bridge must live until it is killed, on a loaded machine too.
backend = SerialBackend(sys.argv[1], reply_timeout=2.0, sample_timeout=2.0)
backend.configure()
backend.activate()
seen = None
while True:
    reading = backend.read(0.0)
    backend.apply(6000.0)
    if backend.sample.time != seen:
        seen = backend.sample.time
        print(f'{seen:.6f} {reading.voltage:.1f}', flush=True)
    time.sleep(0.001)
"""


def test_a_killed_bridge_leaves_the_device_at_0_V_within_its_watchdog(emulator):
    device = emulator()
    bridge = subprocess.Popen([sys.executable, '-c', BRIDGE, device.path],
                              cwd=emulator_process.REPO, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        at_6000 = 0
        while at_6000 < 20:
            line = bridge.stdout.readline()
            assert line, f'the bridge ended before it was killed: {bridge.stderr.read()}'
            at_6000 += line.split()[1] == '6000.0'
    finally:
        os.kill(bridge.pid, signal.SIGKILL)
        bridge.wait(timeout=15)
    last_seen = float((line + bridge.stdout.read()).splitlines()[-1].split()[0])
    bridge.stdout.close()
    bridge.stderr.close()
    device.wait_for(lambda log: any(n == 'watchdog' for _, n, _ in log), 'the watchdog')
    log = device.entries()
    expired = next(t for t, n, _ in log if n == 'watchdog')
    assert (expired, 'voltage', 0.0) in log and (expired, 'armed', 0.0) in log
    assert not any(n == 'voltage' and v == 0.0 for t, n, v in log if t < expired)
    # Its last V came after the last sample it saw, and the watchdog had not expired then.
    delay = expired - last_seen
    print(f'0 V {delay:.3f} s of device time after the last sample the bridge saw')
    assert WATCHDOG - 1.0 / RATE <= delay <= WATCHDOG + 0.1


# kind: (--fault, the cause the BackendError names)
FAULTS = {
    'trip': ('trip@1+0.3', 'amplifier trip reported by the device'),
    'dropout': ('dropout@1+0.3', 'sensor dropout: sample .* flagged invalid'),
    'dropout-absent': ('dropout@1+0.5:absent', 'sensor dropout: no sample'),
    'monitor': ('monitor@1+0.5:2000', 'monitored voltage 5000.0 V departs from the expected '
                                      '3000.0 V by more than 500 V'),
    'latency': ('latency@1+0.3:1.0', 'reply timeout: no reply to V'),
    'drop': ('drop@1+0.1', 'sample counter gap: 2. samples lost'),
    'garble': ('garble@1+0.3', 'garbage from .*: not printable ASCII'),
    'reorder': ('reorder@1+0.3', 'sample counter: sample counter out of order'),
    'disconnect': ('disconnect@1+0.5', 'serial error or disconnect'),
}


@pytest.mark.parametrize('kind', FAULTS)
def test_an_injected_fault_raises_leaves_0_V_and_re_arming_works(emulator, kind):
    fault, cause = FAULTS[kind]
    end = FAULT_START + float(fault.split('+')[1].split(':')[0])
    device = emulator('--fault', fault)
    backend = SerialBackend(str(device.link))
    backend.configure()
    backend.activate()
    if backend.sample.time >= FAULT_START - 0.2:
        pytest.fail(f'armed only at device time {backend.sample.time} s: too late for the fault')
    with pytest.raises(BackendError, match=cause):
        drive(backend, 3000.0, lambda _: False)
    try:
        backend.deactivate()
    except BackendError as error:
        assert kind == 'disconnect', error    # the port is gone: the watchdog acts
    device.wait_for(lambda log: any(t >= FAULT_START and n == 'voltage' and v == 0.0
                                    for t, n, v in log), '0 V after the fault')

    # Re-arm once the fault has cleared, as an operator would.
    deadline = time.monotonic() + 20.0
    while True:
        try:
            backend.activate()
            armed_at = backend.sample.time
            drive(backend, 3000.0, lambda _: backend.sample.time > armed_at + 0.3)
            break
        except BackendError as error:
            if time.monotonic() > deadline:
                pytest.fail(f'could not re-arm after the fault: {error}')
            try:
                backend.deactivate()
            except BackendError:
                pass
            time.sleep(0.05)
    backend.cleanup()
    log = device.entries()
    zero = next(t for t, n, v in log if t >= FAULT_START and n == 'voltage' and v == 0.0)
    rearmed = [t for t, n, v in log if n == 'voltage' and v == 3000.0 and t > zero]
    assert rearmed, log
    if kind in ('trip', 'disconnect'):
        # The device could not be re-armed while the fault lasted.
        assert min(t for t, n, v in log if n == 'armed' and v == 1.0 and t > zero) >= end
    assert [(n, v) for _, n, v in log[-2:]] == [('voltage', 0.0), ('armed', 0.0)]


def test_a_version_mismatch_is_refused(emulator):
    device = emulator('--protocol-version', '2')
    backend = SerialBackend(device.path)
    with pytest.raises(BackendError, match='protocol version mismatch: the device speaks '
                                           'version 2, this bridge speaks version 1'):
        backend.configure()
    with pytest.raises(BackendError, match='before configure'):
        backend.activate()


def test_no_device_on_the_port(tmp_path):
    backend = SerialBackend(str(tmp_path / 'nothing'))
    with pytest.raises(BackendError, match='serial error or disconnect: cannot open'):
        backend.configure()
