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
command: voltage commands for actuators, open loop or closed loop.

Publishes ``voltage_command`` (std_msgs/Float64, V) at ``publish_rate`` on the node's
clock (so it follows /clock with use_sim_time).  With ``joints`` (doc/multi.md)
it drives several actuators, each with its own signal or setpoint
(``<joint>.<name>`` parameters, ``<joint>/strain_setpoint``), and publishes
``voltage_commands`` (std_msgs/Float64MultiArray, V, one per joint, in the
order of ``joints``) instead.

- ``mode: open_loop`` plays a waveform of hasel_ros.control.waveforms (square with
  polarity reversal, ramped_square, sine, triangle, chirp, sequence,
  constant), from the first tick after the node's start, an ``~/enable``, or
  a change of its parameters (on sim time: once /clock runs); when a finite
  signal ends it publishes 0 V and says so.
- ``mode: closed_loop`` tracks a strain setpoint (``strain_setpoint`` topic,
  std_msgs/Float64, or the parameter of that name) on the plant's
  ``joint_states`` (strain = stroke / l0 of one pouch, its rate from the
  velocity, and the sample's stamp, from which the controller predicts over
  the delay and the diagnostics report it) with hasel_ros.control.strain_control.StrainController;
  with ``feedback: capacitance`` on the plant's ``electrical_states`` instead (the
  strain of the capacitance, hasel_ros.sensing.capacitance_map, its rate by
  difference; a sample without a capacitance is no measurement).

Every value passes a VoltageGuard (hasel_ros.safety) before it is published:
never above ``max_voltage`` (itself at most the read-only ``voltage_limit``),
never NaN or infinite, optionally slew-limited.  ``~/enable``
(std_srvs/SetBool) false means 0 V.  ``/emergency_stop`` (std_msgs/Bool,
reliable, transient local) ``true`` means 0 V and refuses ``~/enable``;
after ``false`` the node stays disabled until ``~/enable true``.  Every stop
(disable, emergency stop, end of the signal, shutdown) publishes 0 V at
once, whatever the slew limit; 0 V on every exit path.
"""

from array import array
from dataclasses import replace
import math

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool

from hasel_ros.analysis.recording import joint_entry, JointIndex
from hasel_ros.config.node_settings import (
    COMMAND,
    CONTROL_NAMES,
    PER_JOINT,
    SIGNAL_NAMES,
)
from hasel_ros.control import strain_control, waveforms
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.nodes import diagnostics, emergency_stop, runner
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.safety import EMERGENCY_STOP, GuardBank, node_limits, VoltageGuard
from hasel_ros.sensing.capacitance_map import CapacitanceMap
from hasel_ros.sensing.self_sensing import calibration_of
from hasel_ros.settings import per_joint_values

DISABLED = 'disabled'
FINISHED = 'signal finished'
SIGNAL_FAULT = 'signal fault'
"""Holds of the command node's guards besides the emergency stop."""

SPECS = specs_from(COMMAND)
"""The command's parameters (hasel_ros.config.node_settings.COMMAND)."""


class JointCommand:
    """One joint's signal or controller, its guard, setpoint and latest measurement."""

    def __init__(self, values):
        """Build from the joint's parameter values; ParameterError (naming the joint) if bad."""
        self.name = values['joint_name']
        self.values = values
        try:
            if values['amplitude'] > values['max_voltage']:
                raise ParameterError(f'amplitude {values["amplitude"]:g} V is above max_voltage '
                                     f'{values["max_voltage"]:g} V')
            # The command node has no watchdog of its own: its guard has none.
            self.limits = replace(node_limits(values, values['publish_rate'], 'publish periods'),
                                  command_timeout=None)
            self.signal = waveforms.Signal(amplitude=values['amplitude'],
                                           **{name: values[name] for name in SIGNAL_NAMES})
            self.signal.value(0.0)  # imports what the waveform needs now, not at the first tick
            # Joints with the same signal share one evaluation per tick (next_value).
            self.signal_key = tuple(sorted(self.signal.settings.items()))
            self.stack = PouchStack.from_mapping(values)
            self.controller = strain_control.StrainController(
                self.stack.model_pouch, max_voltage=values['max_voltage'],
                **{name: values[name] for name in CONTROL_NAMES})
            self.capacitance_map = (
                CapacitanceMap(self.stack.pouch, self.stack.units_in_series,
                               calibration_of(values))
                if values['feedback'] == 'capacitance' else None)
        except ValueError as error:
            joint = f'joint {self.name!r}: ' if values['joints'] else ''
            raise ParameterError(joint + str(error))
        self.guard = VoltageGuard(self.limits)
        self.setpoint = values['strain_setpoint']
        self.measurement = None         # (stamp s, strain, strain rate 1/s, applied V)
        self.feedback_delays = []

    @property
    def closed_loop(self):
        """Whether this joint tracks a strain setpoint."""
        return self.values['mode'] == 'closed_loop'

    @property
    def feedback_topic(self):
        """The topic its closed loop measures: joint_states or electrical_states (None: open)."""
        if not self.closed_loop:
            return None
        return 'joint_states' if self.capacitance_map is None else 'electrical_states'

    @property
    def finished(self):
        """Whether its finite open-loop signal has ended (0 V from then on)."""
        return FINISHED in self.guard.holds

    def adopt(self, previous):
        """Carry on from ``previous`` (the same joint, rebuilt): its guard, its setpoint."""
        self.guard = previous.guard
        self.guard.set_limits(self.limits)
        if self.values['strain_setpoint'] == previous.values['strain_setpoint']:
            self.setpoint = previous.setpoint

    def restart(self):
        """Start the signal or the move again."""
        self.guard.release(FINISHED)
        self.guard.release(SIGNAL_FAULT)
        self.controller.reset()

    def take_measurement(self, message, index):
        """Keep (stamp s, strain, strain rate 1/s, applied V) of joint_states entry ``index``."""
        stamp, position, velocity, applied = joint_entry(message, index, missing=None)
        if position is not None:
            rest_length = self.stack.rest_length     # the model's: the strain of each pouch
            rate = None if velocity is None else velocity / rest_length
            self.measurement = (stamp, position / rest_length, rate, applied)

    def take_capacitance(self, message, index):
        """
        Keep the measurement of electrical_states entry ``index``: the strain of its capacitance.

        Its rate by difference; its pouch voltage stands for the applied one.
        A sample without a capacitance is no measurement (a stale one stops).
        """
        stamp, capacitance, _, pouch = joint_entry(message, index, missing=None)
        if capacitance is not None and math.isfinite(capacitance):
            self.measurement = (stamp, float(self.capacitance_map.strain(capacitance)), None,
                                pouch)

    def next_value(self, now, elapsed, logger, signal_values):
        """
        Offer this tick's value to the guard and return the guard's output, V.

        ``signal_values`` maps signal_key to this tick's signal value, for the
        joints with the same signal to share.
        """
        if not self.guard.holds:
            if self.closed_loop:
                measurement, self.measurement = self.measurement, None
                taken, strain, rate, applied = measurement or (None, None, None, None)
                voltage = self.controller.update(now, strain, self.setpoint, rate, taken,
                                                 applied)
                if taken is not None:
                    self.feedback_delays.append(now - taken)
                if voltage == 0.0 and self.controller.status.stale:
                    self.guard.stop(now)            # the fallback is a stop: not slewed
                    voltage = None
            else:
                end = self.signal.end_time
                voltage = signal_values.get(self.signal_key)
                if voltage is None:
                    voltage = signal_values[self.signal_key] = self.signal.value(elapsed)
                if end is not None and elapsed >= end:
                    voltage = None
                    self.guard.hold(FINISHED)
                    logger.info(f'{self._label}{self.values["waveform"]} signal finished after '
                                f'{self.values["cycles"]} cycles: holding 0 V')
            if voltage is not None and not self.guard.command(voltage, now):
                self.guard.hold(SIGNAL_FAULT)
                logger.error(f'{self._label}signal gave {voltage!r}: holding 0 V until the '
                             'signal restarts')
        return self.guard.update(now)

    @property
    def _label(self):
        return f'{self.name}: ' if self.values['joints'] else ''

    def status(self, elapsed):
        """Return (level, message, key-values) of this joint's signal or controller."""
        values = self.values
        counters = self.guard.counters
        state = {'mode': values['mode'], 'last value (V)': self.guard.output,
                 'clamped values': counters.clamped, 'refused values': counters.refused}
        level, message = diagnostics.OK, 'publishing'
        if not self.closed_loop:
            cycle = self.signal.cycle(elapsed)
            state.update({'waveform': values['waveform'], 'finished': self.finished,
                          'cycle': 'n/a' if cycle is None else cycle + 1,
                          'cycles': values['cycles'] or 'forever'})
            if self.finished:
                message = f'{values["waveform"]} finished: holding 0 V'
        else:
            status = self.controller.status
            delays = self.feedback_delays or [float('nan')]
            state.update({'setpoint': self.setpoint, 'controller': status.mode,
                          'error': 'n/a' if status.error is None else status.error,
                          'gain correction': status.gain_correction,
                          'saturated': status.saturated, 'polarity': status.polarity,
                          'move duration (s)': status.move_duration,
                          'feedback delay mean (s)': sum(delays) / len(delays),
                          'feedback delay max (s)': max(delays)})
            self.feedback_delays = []
            message = status.message
            if status.stale:
                level = diagnostics.WARN
        if counters.clamped or counters.refused:
            level, message = diagnostics.WARN, f'limits hit: {message}'
        self.guard.reset_counters()
        return level, message, state


class CommandNode(Node):
    """Voltage waveforms and closed-loop strain control for one actuator or several."""

    def __init__(self, **kwargs):
        """Declare parameters, build signals and controllers, create topics and timers."""
        super().__init__('command', **kwargs)
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      validate=self._build, per_joint=PER_JOINT['command'])
        values = self._params.values
        self._several = bool(values['joints'])
        self._joints = self._build(values)
        self._voltage_guards = GuardBank.of(joint.guard for joint in self._joints)
        self._refused_enables = 0
        self._origin = None             # the signals start at the next tick
        self._last_publish = None
        self._longest_gap = 0.0
        self._publisher = (self.create_publisher(Float64MultiArray, 'voltage_commands', 10)
                           if self._several
                           else self.create_publisher(Float64, 'voltage_command', 10))
        self._clock_warned = False
        self._diagnostics = diagnostics.Updater(
            self, lambda: ','.join(joint.name for joint in self._joints))
        for index, joint in enumerate(self._joints):
            self._diagnostics.add('signal', lambda status, index=index:
                                  self._signal_status(status, index),
                                  joint=joint.name if self._several else None)
        self._feedback_subscriptions = {}   # topic -> subscription
        self._follow_mode()
        for index, joint in enumerate(self._joints):
            topic = f'{joint.name}/strain_setpoint' if self._several else 'strain_setpoint'
            self.create_subscription(Float64, topic, lambda message, index=index:
                                     self._on_setpoint(index, message), 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        emergency_stop.settle(self, stop.settled)    # a latched stop arrives before any tick
        self.create_timer(1.0 / values['publish_rate'], self._on_tick)
        self.get_logger().info(
            f'{self._describe()}, {values["publish_rate"]:g} Hz, max '
            f'{values["max_voltage"]:g} V (limit {values["voltage_limit"]:g} V), slew '
            f'{values["slew_rate"] or "unlimited"} V/s'
            + (', on /clock' if self.get_parameter('use_sim_time').value else ''))

    @property
    def finished(self):
        """Whether every joint's finite open-loop signal has ended (0 V from then on)."""
        return all(joint.finished for joint in self._joints)

    @property
    def enabled(self):
        """Whether the node publishes its signals (not disabled, no emergency stop)."""
        return not {DISABLED, EMERGENCY_STOP} & set(self._voltage_guards.holds)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _describe(self):
        joints = self._joints
        if self._several:
            modes = [joint.values['mode'] for joint in joints]
            return (f'{len(joints)} joints ({", ".join(joint.name for joint in joints)}): '
                    f'{modes.count("open_loop")} open loop, {modes.count("closed_loop")} '
                    'closed loop')
        values = joints[0].values
        signal = (f'{values["waveform"]} {values["amplitude"]:g} V at {values["frequency"]:g} Hz'
                  if values['mode'] == 'open_loop'
                  else f'strain setpoint {values["strain_setpoint"]:g}')
        return f'{values["mode"]}: {signal}'

    # parameters ------------------------------------------------------------------

    @staticmethod
    def _build(values):
        """Return a JointCommand per joint for ``values``; ParameterError if one is bad."""
        return [JointCommand(own) for own in per_joint_values(values)]

    def _on_parameters_changed(self, names):
        joints = self._build(self._params.values)
        for joint, previous in zip(joints, self._joints):
            joint.adopt(previous)
        self._joints = joints
        self._follow_mode()
        self._restart()
        self.get_logger().info('parameters changed (' + ', '.join(sorted(names))
                               + '): signal restarted')

    def _follow_mode(self):
        """Subscribe to the plant's feedback topics only in closed loop (they come at 1 kHz)."""
        self._feedback_index = JointIndex(joint.name for joint in self._joints)
        for topic, callback in (('joint_states', self._on_joint_states),
                                ('electrical_states', self._on_electrical_states)):
            wanted = any(joint.feedback_topic == topic for joint in self._joints)
            subscription = self._feedback_subscriptions.get(topic)
            if wanted and subscription is None:
                self._feedback_subscriptions[topic] = self.create_subscription(
                    JointState, topic, callback, 10)
            elif not wanted and subscription is not None:
                self.destroy_subscription(self._feedback_subscriptions.pop(topic))

    def _restart(self):
        """Start the signals again at the next tick (on sim time: once /clock runs)."""
        self._origin = None
        for joint in self._joints:
            joint.restart()

    # inputs ----------------------------------------------------------------------

    def _on_enable(self, request, response):
        if not request.data:
            self._stop_output(DISABLED)
            response.success, response.message = True, 'disabled: 0 V'
            self.get_logger().info('disabled: 0 V')
        elif EMERGENCY_STOP in self._voltage_guards.holds:
            self._refused_enables += 1
            response.success = False
            response.message = 'emergency stop latched: release /emergency_stop first'
            self.get_logger().warn(f'refused ~/enable: {response.message}')
        else:
            self._voltage_guards.release(DISABLED)
            self._restart()
            response.success, response.message = True, 'enabled, signal restarted'
            self.get_logger().info(response.message)
        return response

    def _on_emergency_stop(self, stop):
        latched = EMERGENCY_STOP in self._voltage_guards.holds
        if stop and not latched:
            self._voltage_guards.hold(DISABLED)
            self._stop_output(EMERGENCY_STOP)
            self.get_logger().error(
                f'emergency stop on {emergency_stop.TOPIC} (published by '
                f'{emergency_stop.senders(self)}): 0 V, disabled')
        elif not stop and latched:
            self._voltage_guards.release(EMERGENCY_STOP)
            self.get_logger().warn('emergency stop released: still disabled until ~/enable true')

    def _stop_output(self, reason):
        """Latch the hold ``reason`` and publish 0 V now, not at the next tick."""
        self._voltage_guards.hold(reason)
        now = self._now()
        self._publish([joint.guard.update(now) for joint in self._joints])

    def _on_joint_states(self, message):
        """Give each closed-loop joint on stroke feedback its entry of a joint_states sample."""
        for joint, index in zip(self._joints, self._feedback_index.indices(message)):
            if index is not None and joint.feedback_topic == 'joint_states':
                joint.take_measurement(message, index)

    def _on_electrical_states(self, message):
        """Give each closed-loop joint on capacitance feedback its entry of electrical_states."""
        for joint, index in zip(self._joints, self._feedback_index.indices(message)):
            if index is not None and joint.feedback_topic == 'electrical_states':
                joint.take_capacitance(message, index)

    def _on_setpoint(self, index, message):
        try:
            self._joints[index].setpoint = strain_control.check_setpoint(message.data)
        except ValueError as error:
            self.get_logger().warn(f'refused strain setpoint: {error}',
                                   throttle_duration_sec=1.0)

    # output ----------------------------------------------------------------------

    def _on_tick(self):
        now = self._now()
        if self._origin is not None and now < self._origin:
            self._restart()             # the clock went back: a restarted simulation
        if self._origin is None:
            self._origin = now
        elapsed = now - self._origin
        logger, signal_values = self.get_logger(), {}
        self._publish([joint.next_value(now, elapsed, logger, signal_values)
                       for joint in self._joints])

    def _publish(self, voltages):
        now = self._now()
        if self._last_publish is not None:
            self._longest_gap = max(self._longest_gap, now - self._last_publish)
        self._last_publish = now
        self._publisher.publish(Float64MultiArray(data=array('d', voltages)) if self._several
                                else Float64(data=voltages[0]))

    # diagnostics and exit ------------------------------------------------------------

    def _signal_status(self, status, index):
        """Fill in joint ``index``'s part 'signal' (the last one starts the next gap)."""
        values = self._params.values
        elapsed = 0.0 if self._origin is None else self._now() - self._origin
        estop = EMERGENCY_STOP in self._voltage_guards.holds
        waiting = (self.get_parameter('use_sim_time').value
                   and self.get_clock().now().nanoseconds == 0)
        if waiting and not self._clock_warned:
            self._clock_warned = True
            self.get_logger().warn('waiting for /clock (use_sim_time): publishing nothing')
        level, message, state = self._joints[index].status(elapsed)
        if not self.enabled:
            message = 'disabled: 0 V'
        if waiting:
            level = diagnostics.WARN
            message = 'waiting for /clock (use_sim_time): publishing nothing'
        if self._longest_gap > values['command_timeout']:
            level = diagnostics.WARN
            message = f'a gap of {self._longest_gap:.3f} s between commands: {message}'
        if estop:
            level, message = diagnostics.ERROR, 'emergency stop: 0 V, disabled'
        status.summary(level, message)
        status.values.update({'enabled': self.enabled, 'emergency stop': estop,
                              'refused enable requests': self._refused_enables,
                              'voltage limit (V)': values['voltage_limit'],
                              'max voltage (V)': values['max_voltage'],
                              'longest gap between commands (s)': self._longest_gap, **state})
        if index == len(self._joints) - 1:
            self._longest_gap = 0.0

    def stop(self):
        """Publish 0 V as the last command and make sure it was delivered."""
        self._voltage_guards.shutdown()
        self._publish([0.0] * len(self._joints))
        runner.deliver_last_message(self._publisher)
        self.get_logger().info('stopped at 0 V')


def main(args=None):
    """Entry point of the command executable."""
    return runner.run([CommandNode], args=args)
