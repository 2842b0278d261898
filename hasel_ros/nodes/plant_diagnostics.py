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
The plant's REP 107 diagnostics: per joint and for the whole plant.

``actuator``, ``control`` and ``self-sensing`` per joint; ``safety`` and ``timing``.

Each part reads the plant's PlantLoop (hasel_ros.plant_loop) and its
Sampler; see doc/nodes.md for what each reports.
"""

import math
import time

from hasel_ros.nodes import diagnostics
from hasel_ros.safety import EMERGENCY_STOP


def create(plant):
    """Return the diagnostics.Updater of ``plant`` (a PlantNode) with its parts."""
    updater = diagnostics.Updater(plant, lambda: ','.join(plant.joints))
    for index, joint in enumerate(plant.joints):
        joint = joint if plant.several else None
        updater.add('actuator', lambda status, index=index:
                    actuator_status(plant, status, index), joint=joint)
        updater.add('control', ControlStatus(plant, index), joint=joint)
        updater.add('self-sensing', lambda status, index=index:
                    sensing_status(plant, status, index), joint=joint)
    safety = SafetyStatus(plant)
    updater.add('safety', safety)
    updater.add('timing', lambda status: timing_status(plant, status))
    return updater


def actuator_status(plant, status, index):
    """Fill ``status`` for joint ``index``: the backend, its device, voltages and reading."""
    loop = plant.loop
    reading = None if loop.readings is None else loop.readings.reading(index)
    guard = loop.guards[index]
    holding = loop.fault or not loop.active
    if loop.fault:
        status.summary(diagnostics.ERROR, loop.fault)
    elif holding and loop.read_failure and loop.device is not None:
        status.summary(diagnostics.WARN, f'inactive: 0 V, disarmed; reading fails: '
                                         f'{loop.read_failure}')
    elif holding:
        status.summary(diagnostics.OK, 'inactive: 0 V, disarmed')
    else:
        status.summary(diagnostics.OK, 'hardware' if plant.hardware else 'simulating')
    status.add('backend', plant.values['backend'])
    status.add('device', loop.device.name if loop.device else 'not configured')
    status.add('applied voltage (V)', 0.0 if holding else guard.output)
    status.add('commanded voltage (V)', guard.target)
    if reading is not None:
        status.add('stroke (m)', reading.stroke)
        status.add('monitored voltage (V)', reading.voltage)
        status.add('monitored current (A)', reading.current)


def sensing_status(plant, status, index):
    """
    Fill ``status`` for joint ``index``: the capacitance estimate and the monitor behind it.

    WARN while the charge is unknown after a dropout, a saturation or NaN,
    or when the charge and the voltage disagree: no strain is given then.
    """
    loop = plant.loop
    with loop.lock:
        sensing = None if loop.sensing is None else loop.sensing.sensings[index]
        sensed = None if sensing is None else sensing.latest
        feedback = loop.sensing is not None and loop.sensing.feedback[index]
    if sensing is None:
        status.summary(diagnostics.OK, 'off: the model has no series_resistance or '
                       'current_limit' if loop.active else 'off: inactive')
        return
    estimator = sensing.estimator
    if sensed is None:
        status.summary(diagnostics.OK, 'no sample yet')
    elif sensed.valid:
        status.summary(diagnostics.OK, f'C {sensed.estimate.capacitance * 1e9:.4g} nF, strain '
                       f'{sensed.strain:.4g}' + (' (frozen hold)' if estimator.frozen
                                                 and sensing.observer is None else ''))
    else:
        lost = (sensing.electrode is None and math.isnan(sensed.estimate.charge)
                and estimator.counts['rests'] > 0)
        disagree = 'disagree' in sensed.reason
        status.summary(diagnostics.WARN if lost or disagree else diagnostics.OK,
                       f'no strain: {sensed.reason}')
    if sensed is not None:
        for key, value in (('strain', sensed.strain), ('strain standard error', sensed.error),
                           ('capacitance (F)', sensed.estimate.capacitance),
                           ('charge (C)', sensed.estimate.charge),
                           ('pouch voltage (V)', sensed.estimate.pouch_voltage)):
            status.add(key, value)
    status.add('feedback', 'capacitance' if feedback else 'stroke')
    if sensing.electrode is not None:
        status.add('sensing electrode', f'a separate strip of {sensing.electrode.share:g} of '
                   'the width')
    if sensing.probe is not None:
        lock_in = sensing.lock_in_latest
        status.add('probe', f'{sensing.probe.amplitude:g} V at {sensing.probe.frequency:g} Hz')
        status.add('lock-in capacitance (F)', math.nan if lock_in is None else lock_in.capacitance)
        status.add('lock-in series resistance (Ohm)',
                   math.nan if lock_in is None else lock_in.resistance)
        status.add('lock-in', 'no window' if lock_in is None else lock_in.reason or 'measuring')
    if sensing.observer is not None:    # what the current says the model has wrong
        for name, factor in zip(('force', 'viscosity', 'capacitance'), sensing.observer.factors):
            status.add(f'model observer: {name} factor', float(factor))
    status.add('current offset (A)', estimator.offset)
    status.add('current noise (A)', estimator.noise)
    status.add('frozen hold', estimator.frozen)
    for key, value in estimator.counts.items():
        status.add(key, value)


class ControlStatus:
    """The ``control`` part of one joint: the control mode and, in strain mode, its goal."""

    def __init__(self, plant, index):
        """Report on joint ``index`` of ``plant`` (a PlantNode)."""
        self._plant, self._index = plant, index
        self._reported = 0              # refused goals reported

    def __call__(self, status):
        """Fill ``status``; WARN for refused goals since the last report (of any joint)."""
        refused = self._plant.commands.counters.refused
        fill_control_status(self._plant, status, self._index, refused > self._reported)
        self._reported = refused


def fill_control_status(plant, status, index, refusals):
    """Fill ``status`` for joint ``index``; ``refusals``: whether goals were refused lately."""
    loop, counters = plant.loop, plant.commands.counters
    with loop.lock:
        control = loop.control
        state = {} if control is None else control.status(index, loop.time)
        missed = plant.sampler.window.missed_total
    status.summary(diagnostics.OK, 'voltage commands' if control is None else
                   f'strain control: {state["goal"]}')
    status.add('control mode', 'voltage' if control is None else 'strain')
    for key, value in state.items():
        status.add(key, value)
    if control is not None:
        status.add('missed deadlines (since start)', missed)
        if state['saturated']:
            status.summary(diagnostics.WARN, 'strain control: output limited to max_voltage')
        elif state['controller'] != 'closed_loop' and state['goal'] != 'none':
            status.summary(diagnostics.WARN, f'strain control: {state["controller"]} '
                           '(no fresh strain measurement)')
    status.add('accepted goals', counters.accepted)
    status.add('refused goals', counters.refused)
    if counters.last_refusal:
        status.add('last refusal', counters.last_refusal)
    if refusals:
        status.summary(diagnostics.WARN, f'refused goal: {counters.last_refusal}')


class SafetyStatus:
    """The ``safety`` part: the emergency stop, the joint's claim, the watchdog, refusals."""

    def __init__(self, plant):
        """Report on ``plant`` (a PlantNode)."""
        self._plant = plant
        self._reported_messages = 0     # refused commands (wrong length, strain mode) reported

    def __call__(self, status):
        """Fill ``status``."""
        plant, loop = self._plant, self._plant.loop
        values = plant.values
        conflict = plant.claim.poll()
        counters = [guard.counters for guard in loop.guards]
        refusals = [c.last_refusal for c in counters if c.refused]
        tripped = [joint for joint, guard in zip(plant.joints, loop.guards)
                   if guard.watchdog_tripped]
        status.summary(diagnostics.OK, 'commands accepted')
        if EMERGENCY_STOP in loop.guards.holds:
            status.summary(diagnostics.ERROR, 'emergency stop: holding 0 V, refusing commands')
        elif conflict:
            status.summary(diagnostics.ERROR, conflict)
        elif tripped:
            status.summary(diagnostics.WARN, 'watchdog: no command, holding 0 V'
                           + (f' ({", ".join(tripped)})' if plant.several else ''))
        elif loop.refused_messages > self._reported_messages:
            status.summary(diagnostics.WARN, f'{loop.refused_messages - self._reported_messages}'
                           f' voltage commands refused: {loop.refused_reason}')
        elif refusals:
            status.summary(diagnostics.WARN, refusals[-1])
        self._reported_messages = loop.refused_messages
        if plant.several:
            status.add('refused voltage_commands of the wrong length', loop.refused_messages)
        for key, value in (('accepted commands', sum(c.accepted for c in counters)),
                           ('refused commands', sum(c.refused for c in counters)),
                           ('clamped commands', sum(c.clamped for c in counters)),
                           ('watchdog trips', loop.guards.watchdog_trips),
                           ('emergency stop', EMERGENCY_STOP in loop.guards.holds),
                           ('voltage limit (V)', values['voltage_limit']),
                           ('max voltage (V)', values['max_voltage']),
                           ('command timeout (s)', values['command_timeout'])):
            status.add(key, value)


def timing_status(plant, status):
    """Fill ``status`` with how the samples kept their deadlines (or the time scale)."""
    loop, sampler = plant.loop, plant.sampler
    with loop.lock:
        # an outside clock's pace is its publisher's: nothing to fall short of
        scale = (0.0 if loop.follows_clock else plant.values['time_scale'] if loop.simulated
                 else None)
        warn, message, values = sampler.window.close(time.monotonic_ns(), loop.period_ns, scale)
        if loop.follows_clock and loop.schedule.clock_ns is None:
            warn, message = True, 'waiting for /clock (use_sim_time): no sample yet'
    status.summary(diagnostics.WARN if warn else diagnostics.OK, message)
    status.add('mode', 'outside /clock' if loop.follows_clock
               else 'simulated' if loop.simulated else 'real time')
    status.add('scheduling', sampler.scheduling)
    status.add('sample time (s)', loop.time)
    for key, value in values.items():
        status.add(key, value)
