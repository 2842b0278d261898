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
command: voltage commands for one actuator, open loop or closed loop.

Publishes ``voltage_command`` (std_msgs/Float64, V) at ``publish_rate`` on the node's
clock (so it follows /clock with use_sim_time).

- ``mode: open_loop`` plays a waveform of hasel_ros.waveforms (square with
  polarity reversal, ramped_square, sine, triangle, chirp, sequence,
  constant), from the first tick after the node's start, an ``~/enable``, or
  a change of its parameters (on sim time: once /clock runs); when a finite
  signal ends it publishes 0 V and says so.
- ``mode: closed_loop`` tracks a strain setpoint (``strain_setpoint`` topic,
  std_msgs/Float64, or the parameter of that name) on the plant's
  ``joint_states`` (strain = stroke / l0 of one pouch, its rate from the
  velocity, and the sample's stamp, from which the controller predicts over
  the delay and the diagnostics report it) with hasel_ros.control.StrainController.

Every value passes a VoltageGuard (hasel_ros.safety) before it is published:
never above ``max_voltage`` (itself at most the read-only ``voltage_limit``),
never NaN or infinite, optionally slew-limited.  ``~/enable``
(std_srvs/SetBool) false means 0 V.  ``/emergency_stop`` (std_msgs/Bool,
reliable, transient local) ``true`` means 0 V and refuses ``~/enable``;
after ``false`` the node stays disabled until ``~/enable true``.  Every stop
(disable, emergency stop, end of the signal, shutdown) publishes 0 V at
once, whatever the slew limit; 0 V on every exit path.
"""

from dataclasses import replace

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from hasel_ros import control, waveforms
from hasel_ros.actuator import Actuator, ParameterError
from hasel_ros.node_settings import COMMAND, CONTROL_NAMES, SIGNAL_NAMES
from hasel_ros.nodes import diagnostics, emergency_stop, spin
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.recording import stamp_seconds
from hasel_ros.safety import EMERGENCY_STOP, node_limits, VoltageGuard

DISABLED = 'disabled'
FINISHED = 'signal finished'
SIGNAL_FAULT = 'signal fault'
"""Holds of the command node's guard besides the emergency stop."""

SPECS = specs_from(COMMAND)
"""The command's parameters (hasel_ros.node_settings.COMMAND)."""


class CommandNode(Node):
    """Voltage waveforms and closed-loop strain control for one actuator."""

    def __init__(self, **kwargs):
        """Declare parameters, build signal and controller, create topics and timers."""
        super().__init__('command', **kwargs)
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      validate=self._build)
        self._signal, self._controller, self._limits = self._build(self._params.values)
        self._guard = VoltageGuard(self._limits)
        self._refused_enables = 0
        self._origin = None             # the signal starts at the next tick
        self._setpoint = self._params.values['strain_setpoint']
        self._strain = None
        self._last_publish = None
        self._longest_gap = 0.0
        self._publisher = self.create_publisher(Float64, 'voltage_command', 10)
        self._diagnostics_publisher = self.create_publisher(
            diagnostics.DiagnosticArray, '/diagnostics', 10)
        self._strain_subscription = None
        self._follow_mode()
        self.create_subscription(Float64, 'strain_setpoint', self._on_setpoint, 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        emergency_stop.settle(self, stop.settled)    # a latched stop arrives before any tick
        self.create_timer(1.0 / self._params.values['publish_rate'], self._on_tick)
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._clock_warned = False
        values = self._params.values
        signal = (f'{values["waveform"]} {values["amplitude"]:g} V at {values["frequency"]:g} Hz'
                  if values['mode'] == 'open_loop'
                  else f'strain setpoint {values["strain_setpoint"]:g}')
        self.get_logger().info(
            f'{values["mode"]}: {signal}, {values["publish_rate"]:g} Hz, max '
            f'{values["max_voltage"]:g} V (limit {values["voltage_limit"]:g} V), slew '
            f'{values["slew_rate"] or "unlimited"} V/s'
            + (', on /clock' if self.get_parameter('use_sim_time').value else ''))

    @property
    def finished(self):
        """Whether a finite open-loop signal has ended (0 V from then on)."""
        return FINISHED in self._guard.holds

    @property
    def enabled(self):
        """Whether the node publishes its signal (not disabled, no emergency stop)."""
        return not {DISABLED, EMERGENCY_STOP} & set(self._guard.holds)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # parameters ------------------------------------------------------------------

    @staticmethod
    def _build(values):
        """Return (Signal, StrainController, GuardLimits) for ``values``; ParameterError if bad."""
        if values['amplitude'] > values['max_voltage']:
            raise ParameterError(f'amplitude {values["amplitude"]:g} V is above max_voltage '
                                 f'{values["max_voltage"]:g} V')
        try:
            # The command node has no watchdog of its own: its guard has none.
            limits = replace(node_limits(values, values['publish_rate'], 'publish periods'),
                             command_timeout=None)
            signal = waveforms.Signal(amplitude=values['amplitude'],
                                      **{name: values[name] for name in SIGNAL_NAMES})
            signal.value(0.0)   # imports what the waveform needs now, not at the first tick
            controller = control.StrainController(
                Actuator.from_mapping(values), max_voltage=values['max_voltage'],
                **{name: values[name] for name in CONTROL_NAMES})
        except ValueError as error:
            raise ParameterError(str(error))
        return signal, controller, limits

    def _on_parameters_changed(self, names):
        self._signal, self._controller, self._limits = self._build(self._params.values)
        self._guard.set_limits(self._limits)
        if 'strain_setpoint' in names:
            self._setpoint = self._params.values['strain_setpoint']
        self._follow_mode()
        self._restart()
        self.get_logger().info('parameters changed (' + ', '.join(sorted(names))
                               + '): signal restarted')

    def _follow_mode(self):
        """Subscribe to the plant's joint_states only in closed loop (they come at 1 kHz)."""
        closed = self._params.values['mode'] == 'closed_loop'
        self._feedback_delays = []
        if closed and self._strain_subscription is None:
            self._strain_subscription = self.create_subscription(
                JointState, 'joint_states', self._on_strain, 10)
        elif not closed and self._strain_subscription is not None:
            self.destroy_subscription(self._strain_subscription)
            self._strain_subscription = None
            self._strain = None

    def _restart(self):
        """Start the signal again at the next tick (on sim time: once /clock runs)."""
        self._origin = None
        self._guard.release(FINISHED)
        self._guard.release(SIGNAL_FAULT)
        self._controller.reset()

    # inputs ----------------------------------------------------------------------

    def _on_enable(self, request, response):
        if not request.data:
            self._stop_output(DISABLED)
            response.success, response.message = True, 'disabled: 0 V'
            self.get_logger().info('disabled: 0 V')
        elif EMERGENCY_STOP in self._guard.holds:
            self._refused_enables += 1
            response.success = False
            response.message = 'emergency stop latched: release /emergency_stop first'
            self.get_logger().warn(f'refused ~/enable: {response.message}')
        else:
            self._guard.release(DISABLED)
            self._restart()
            response.success, response.message = True, 'enabled, signal restarted'
            self.get_logger().info(response.message)
        return response

    def _on_emergency_stop(self, stop):
        latched = EMERGENCY_STOP in self._guard.holds
        if stop and not latched:
            self._guard.hold(DISABLED)
            self._stop_output(EMERGENCY_STOP)
            self.get_logger().error(
                f'emergency stop on {emergency_stop.TOPIC} (published by '
                f'{emergency_stop.senders(self)}): 0 V, disabled')
        elif not stop and latched:
            self._guard.release(EMERGENCY_STOP)
            self.get_logger().warn('emergency stop released: still disabled until ~/enable true')

    def _stop_output(self, reason):
        """Latch the hold ``reason`` and publish 0 V now, not at the next tick."""
        self._guard.hold(reason)
        self._publish(self._guard.update(self._now()))

    def _on_strain(self, message):
        """Keep (stamp s, strain, strain rate 1/s, applied V) of the joint from joint_states."""
        names = list(message.name)
        joint = self._params.values['joint_name']
        if joint in names and (k := names.index(joint)) < len(message.position):
            rest_length = self._controller.actuator.rest_length
            rate = message.velocity[k] / rest_length if k < len(message.velocity) else None
            applied = message.effort[k] if k < len(message.effort) else None
            self._strain = (stamp_seconds(message.header.stamp),
                            message.position[k] / rest_length, rate, applied)

    def _on_setpoint(self, message):
        try:
            self._setpoint = control.check_setpoint(message.data)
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
        values = self._params.values
        if not self._guard.holds:
            if values['mode'] == 'closed_loop':
                measurement, self._strain = self._strain, None
                taken, strain, rate, applied = measurement or (None, None, None, None)
                voltage = self._controller.update(now, strain, self._setpoint, rate, taken,
                                                  applied)
                if taken is not None:
                    self._feedback_delays.append(now - taken)
                if voltage == 0.0 and self._controller.status.stale:
                    self._guard.stop(now)           # the fallback is a stop: not slewed
                    voltage = None
            else:
                elapsed = now - self._origin
                end = self._signal.end_time
                voltage = self._signal.value(elapsed)
                if end is not None and elapsed >= end:
                    voltage = None
                    self._guard.hold(FINISHED)
                    self.get_logger().info(f'{values["waveform"]} signal finished after '
                                           f'{values["cycles"]} cycles: holding 0 V')
            if voltage is not None and not self._guard.command(voltage, now):
                self._guard.hold(SIGNAL_FAULT)
                self.get_logger().error(f'signal gave {voltage!r}: holding 0 V until the '
                                        'signal restarts')
        self._publish(self._guard.update(now))

    def _publish(self, voltage):
        now = self._now()
        if self._last_publish is not None:
            self._longest_gap = max(self._longest_gap, now - self._last_publish)
        self._last_publish = now
        self._publisher.publish(Float64(data=voltage))

    # diagnostics and exit ------------------------------------------------------------

    def _publish_diagnostics(self):
        values = self._params.values
        counters = self._guard.counters
        elapsed = 0.0 if self._origin is None else self._now() - self._origin
        state = {'mode': values['mode'], 'enabled': self.enabled,
                 'emergency stop': EMERGENCY_STOP in self._guard.holds,
                 'refused enable requests': self._refused_enables,
                 'last value (V)': self._guard.output,
                 'voltage limit (V)': values['voltage_limit'],
                 'max voltage (V)': values['max_voltage'],
                 'clamped values': counters.clamped, 'refused values': counters.refused,
                 'longest gap between commands (s)': self._longest_gap}
        level, message = diagnostics.OK, 'publishing'
        if values['mode'] == 'open_loop':
            cycle = self._signal.cycle(elapsed)
            state.update({'waveform': values['waveform'], 'finished': self.finished,
                          'cycle': 'n/a' if cycle is None else cycle + 1,
                          'cycles': values['cycles'] or 'forever'})
            if self.finished:
                message = f'{values["waveform"]} finished: holding 0 V'
        else:
            status = self._controller.status
            delays = self._feedback_delays or [float('nan')]
            state.update({'setpoint': self._setpoint, 'controller': status.mode,
                          'error': 'n/a' if status.error is None else status.error,
                          'gain correction': status.gain_correction,
                          'saturated': status.saturated, 'polarity': status.polarity,
                          'move duration (s)': status.move_duration,
                          'feedback delay mean (s)': sum(delays) / len(delays),
                          'feedback delay max (s)': max(delays)})
            self._feedback_delays = []
            message = status.message
            if status.stale:
                level = diagnostics.WARN
        if not self.enabled:
            message = 'disabled: 0 V'
        if self.get_parameter('use_sim_time').value and self.get_clock().now().nanoseconds == 0:
            level = diagnostics.WARN
            message = 'waiting for /clock (use_sim_time): publishing nothing'
            if not self._clock_warned:
                self._clock_warned = True
                self.get_logger().warn(message)
        timeout = values['command_timeout']
        if counters.clamped or counters.refused:
            level, message = diagnostics.WARN, f'limits hit: {message}'
        if self._longest_gap > timeout:
            level = diagnostics.WARN
            message = f'a gap of {self._longest_gap:.3f} s between commands: {message}'
        if EMERGENCY_STOP in self._guard.holds:
            level, message = diagnostics.ERROR, 'emergency stop: 0 V, disabled'
        self._guard.reset_counters()
        self._longest_gap = 0.0
        self._diagnostics_publisher.publish(diagnostics.array(self, [diagnostics.status(
            self, 'signal', diagnostics.hardware_id(self, values['joint_name']), level,
            message, state)]))

    def stop(self):
        """Publish 0 V as the last command and make sure it was delivered."""
        self._guard.shutdown()
        self._publisher.publish(Float64(data=0.0))
        spin.deliver_last_message(self._publisher)
        self.get_logger().info('stopped at 0 V')


def main(args=None):
    """Entry point of the command executable."""
    return spin.run([CommandNode], args=args)
