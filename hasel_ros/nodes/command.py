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
- ``mode: closed_loop`` sends a strain setpoint (``strain_setpoint`` topic,
  std_msgs/Float64, or the parameter of that name) to the plant's strain
  controller, which runs in the plant's loop (control_mode strain,
  doc/control.md): ``joint_commands`` (sensor_msgs/JointState, per
  closed-loop joint its name and the setpoint as a stroke in ``position``,
  m: the strain times the stack's rest length), at ``publish_rate`` and at
  once on a new setpoint; 0 while disabled or stopped, which the plant's
  controller holds at 0 V.  hasel_ros.nodes.plant_controller asks the
  subscribing plants for their control_mode and says (log, diagnostics)
  when none runs the controller.  Joints in closed loop publish no voltage;
  with open-loop joints beside them their entry of voltage_commands is 0 V.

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

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool

from hasel_ros.config.node_settings import COMMAND, PER_JOINT, SIGNAL_NAMES
from hasel_ros.control import strain_control, waveforms
from hasel_ros.control.trajectory import reachable_strain
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.nodes import diagnostics, emergency_stop, runner
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.nodes.plant_commands import GOAL_QOS
from hasel_ros.nodes.plant_controller import PlantController
from hasel_ros.safety import EMERGENCY_STOP, GuardBank, node_limits, VoltageGuard
from hasel_ros.settings import per_joint_values

DISABLED = 'disabled'
FINISHED = 'signal finished'
SIGNAL_FAULT = 'signal fault'
"""Holds of the command node's guards besides the emergency stop."""

GOAL_PERIOD = 0.05
"""s between two publications of the same setpoints on joint_commands (a new one: at once),
at most a quarter of command_timeout."""

SPECS = specs_from(COMMAND)
"""The command's parameters (hasel_ros.config.node_settings.COMMAND)."""


class JointCommand:
    """One joint's signal or strain setpoint, and its guard."""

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
            stack = PouchStack.from_mapping(values)
            self.rest_length = stack.rest_length
            """m: the plant's strain is the stroke over it."""
            self.reachable = reachable_strain(stack.model_pouch, values['max_voltage'])
            """The largest strain the joint holds at max_voltage: setpoints beyond are refused."""
            self.setpoint = (self.check_setpoint(values['strain_setpoint'])
                             if values['mode'] == 'closed_loop' else values['strain_setpoint'])
        except ValueError as error:
            joint = f'joint {self.name!r}: ' if values['joints'] else ''
            raise ParameterError(joint + str(error))
        self.guard = VoltageGuard(self.limits)

    @property
    def closed_loop(self):
        """Whether this joint tracks a strain setpoint."""
        return self.values['mode'] == 'closed_loop'

    def check_setpoint(self, strain):
        """Return ``strain`` as a float; ValueError unless within [0, the reachable strain]."""
        strain = strain_control.check_setpoint(strain)
        if strain > self.reachable:
            raise ValueError(f'strain setpoint {strain:g} is beyond {self.reachable:.4g}, the '
                             f'equilibrium at max_voltage {self.values["max_voltage"]:g} V')
        return strain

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
        """Start the signal again."""
        self.guard.release(FINISHED)
        self.guard.release(SIGNAL_FAULT)

    def goal_stroke(self):
        """Return the stroke setpoint, m, for joint_commands: 0 while the guard holds."""
        return 0.0 if self.guard.holds else self.setpoint * self.rest_length

    def next_value(self, now, elapsed, logger, signal_values):
        """
        Offer this tick's value to the guard and return the guard's output, V.

        ``signal_values`` maps signal_key to this tick's signal value, for the
        joints with the same signal to share.
        """
        if self.closed_loop:
            return 0.0                  # the plant's controller makes the voltage
        if not self.guard.holds:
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

    def status(self, elapsed, plant):
        """Return (level, message, key-values) of this joint's signal or setpoint.

        ``plant``: the PlantController of the plant that takes the setpoints.
        """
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
            level, message = plant.describe()
            state.update({'setpoint': self.setpoint, 'stroke setpoint (m)': self.goal_stroke(),
                          "plant's control_mode": plant.state})
        if counters.clamped or counters.refused:
            level, message = diagnostics.WARN, f'limits hit: {message}'
        self.guard.reset_counters()
        return level, message, state


class GoalStream:
    """The closed-loop joints' stroke setpoints on joint_commands, for the plant's controller."""

    def __init__(self, node):
        """Publish on ``node`` while follow(True)."""
        self._node = node
        self.publisher = None
        self._last = None               # (time s, stroke setpoints m) of the last publication

    def follow(self, closed):
        """Create the publisher if ``closed`` (a joint is in closed loop), else destroy it."""
        if closed and self.publisher is None:
            self.publisher = self._node.create_publisher(JointState, 'joint_commands', GOAL_QOS)
        elif not closed and self.publisher is not None:
            self._node.destroy_publisher(self.publisher)
            self.publisher = None

    def publish(self, joints, now=None, period=None):
        """
        Publish each closed-loop joint's stroke setpoint (0 while its guard holds).

        New setpoints at once; the same ones again from 0.9 ``period`` (s)
        after their last publication on; every time without ``now`` (s).
        """
        if self.publisher is None:
            return
        closed = [joint for joint in joints if joint.closed_loop]
        strokes = [joint.goal_stroke() for joint in closed]
        if (now is not None and self._last is not None and strokes == self._last[1]
                and 0.0 <= now - self._last[0] < 0.9 * period):
            return
        stamp = self._node.get_clock().now()
        self._last = (stamp.nanoseconds * 1e-9, strokes)
        message = JointState(name=[joint.name for joint in closed], position=array('d', strokes))
        message.header.stamp = stamp.to_msg()
        self.publisher.publish(message)


class CommandNode(Node):
    """Voltage waveforms, and strain setpoints for the plant's controller, for joints."""

    def __init__(self, **kwargs):
        """Declare parameters, build signals and setpoints, create topics and timers."""
        super().__init__('command', **kwargs)
        self._validated = None          # (values, joints) of the last accepted parameters
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      validate=self._validate, per_joint=PER_JOINT['command'])
        values = self._params.values
        self._several = bool(values['joints'])
        self._joints = self._built(values)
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
        self._plant = PlantController(self, 'joint_commands')
        self._goals = GoalStream(self)
        for index, joint in enumerate(self._joints):
            topic = f'{joint.name}/strain_setpoint' if self._several else 'strain_setpoint'
            self.create_subscription(Float64, topic, lambda message, index=index:
                                     self._on_setpoint(index, message), 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        emergency_stop.settle(self, stop.settled)    # a latched stop arrives before any tick
        self._tick_timer = None
        self._follow_mode()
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

    def _validate(self, values):
        """Build a JointCommand per joint for ``values``; ParameterError if one is bad."""
        self._validated = (dict(values), [JointCommand(own) for own in per_joint_values(values)])

    def _built(self, values):
        """Return the JointCommands that _validate built for ``values`` (or build them)."""
        if self._validated is None or self._validated[0] != values:
            self._validate(values)
        return self._validated[1]

    def _on_parameters_changed(self, names):
        joints = self._built(self._params.values)
        for joint, previous in zip(joints, self._joints):
            joint.adopt(previous)
        self._joints = joints
        self._follow_mode()
        self._restart()
        self.get_logger().info('parameters changed (' + ', '.join(sorted(names))
                               + '): signal restarted')

    def _goal_period(self):
        """Return the period, s, of the same setpoints on joint_commands."""
        return min(GOAL_PERIOD, 0.25 * self._params.values['command_timeout'])

    def _follow_mode(self):
        """
        Tick at publish_rate with an open-loop joint, else at the goal period.

        Publish joint_commands, and ask the plant for its controller, only in closed loop.
        """
        closed = any(joint.closed_loop for joint in self._joints)
        period = (self._goal_period() if all(joint.closed_loop for joint in self._joints)
                  else 1.0 / self._params.values['publish_rate'])
        if self._tick_timer is None or self._tick_timer.timer_period_ns != round(period * 1e9):
            if self._tick_timer is not None:
                self.destroy_timer(self._tick_timer)
            self._tick_timer = self.create_timer(period, self._on_tick)
        self._plant.active = closed
        self._goals.follow(closed)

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
        """Latch the hold ``reason`` and publish 0 V (and zero setpoints) now, not at a tick."""
        self._voltage_guards.hold(reason)
        now = self._now()
        self._publish([joint.guard.update(now) for joint in self._joints])

    def _on_setpoint(self, index, message):
        joint = self._joints[index]
        try:
            joint.setpoint = joint.check_setpoint(message.data)
        except ValueError as error:
            self.get_logger().warn(f'refused strain setpoint: {error}',
                                   throttle_duration_sec=1.0)
            return
        if joint.closed_loop:
            self._goals.publish(self._joints)   # at once: the plant's move starts on arrival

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
        """Publish the voltages if a joint is in open loop, the goals if one is in closed loop."""
        now = self._now()
        if self._last_publish is not None:
            self._longest_gap = max(self._longest_gap, now - self._last_publish)
        self._last_publish = now
        if not all(joint.closed_loop for joint in self._joints):
            self._publisher.publish(Float64MultiArray(data=array('d', voltages))
                                    if self._several else Float64(data=voltages[0]))
        self._goals.publish(self._joints, now, self._goal_period())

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
        level, message, state = self._joints[index].status(elapsed, self._plant)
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
        """Publish 0 V (and zero setpoints) as the last command and make sure it was delivered."""
        self._voltage_guards.shutdown()
        self._publish([0.0] * len(self._joints))
        for publisher in (self._publisher, self._goals.publisher):
            if publisher is not None:
                runner.deliver_last_message(publisher)
        self.get_logger().info('stopped at 0 V')


def main(args=None):
    """Entry point of the command executable."""
    return runner.run([CommandNode], args=args)
