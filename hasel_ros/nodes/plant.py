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
plant: the Peano-HASEL actuator on ROS 2 (simulated backend).

Subscribes ``voltage_command`` (std_msgs/Float64, V) and applies the latest
accepted value, through the safety layer, from the next sample on (older ones
are dropped unread, so a flood of commands cannot starve the samples);
publishes ``joint_states`` (position = stroke m, velocity m/s, effort = the voltage
applied from that sample on, V; header.stamp = the sample's time), REP 107
``/diagnostics`` at 1 Hz and, on simulated time, ``/clock``.  ``~/reset``
(std_srvs/Trigger) puts the actuator back at rest.

``/emergency_stop`` (std_msgs/Bool, reliable, transient local) ``true``
holds 0 V from the next sample on and refuses commands until ``false``.
The plant refuses to start when another node already publishes its joint on
``joint_states``, and reports ERROR if one appears later.

Real time (default): a sampling thread on the steady clock at ``rate``,
outside the executor so that callbacks do not delay it; a sample whose
deadline passed by a whole period is not published late but counted as
missed, and the model still advances over the gap.  Simulated time (``simulated_time: true``): the
plant owns the clock, starting at 0 s, and runs ``time_scale`` times faster
than real time (0 = as fast as it can).
"""

from collections import deque
import sys
import threading
import time

from builtin_interfaces.msg import Time as TimeMessage
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from hasel_ros.actuator import Actuator, ParameterError
from hasel_ros.backend import SimulatedBackend
from hasel_ros.node_settings import PLANT
from hasel_ros.nodes import diagnostics, emergency_stop, spin
from hasel_ros.nodes.joint_claim import JointClaim
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.safety import EMERGENCY_STOP, GuardLimits, VoltageGuard
from hasel_ros.sensor import StrokeSensor
from hasel_ros.simulator import SimulationError

RESETTING = {'width', 'length', 'units_in_series'}
"""Parameters whose change moves the stroke's zero: the actuator is reset."""

SPECS = specs_from(PLANT)
"""The plant's parameters (hasel_ros.node_settings.PLANT)."""

SIMULATED_TICK = 0.002
"""Real seconds between two batches of samples on simulated time."""

MAX_BATCH = 50
"""Most samples simulated in one batch, so commands are taken between batches."""

CATCH_UP = 2.0
"""On a time scale, a batch simulates at most this many ticks' worth of samples, so a
plant that fell behind catches up gradually and leaves the executor time for commands."""

LAG_WINDOW = 10000
"""Samples over which the lag percentiles in the diagnostics are computed."""

GIL_SWITCH_INTERVAL = 1e-4
"""s a thread may hold the GIL while the sampler waits for it (Python's default: 5 ms)."""

COMMAND_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
"""voltage_command: only the latest command counts, so DDS drops the stale ones."""


class PlantNode(Node):
    """The simulated Peano-HASEL actuator behind the safety layer."""

    def __init__(self, **kwargs):
        """Declare parameters, create the backend, topics, service and timers."""
        super().__init__('plant', **kwargs)
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      validate=self._validate)
        values = self._params.values
        self._guard = VoltageGuard(self._limits(values))
        self._backend = SimulatedBackend(self._actuator(values), values['units_in_series'],
                                         self._sensor(values))
        self._fault = ''
        self._period_ns = int(round(1e9 / values['rate']))
        self._index = -1
        self._time = 0.0
        self._simulated = values['simulated_time']
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._start_ns = time.monotonic_ns()
        self._stamp_origin_ns = 0 if self._simulated else self.get_clock().now().nanoseconds
        self._missed = 0
        self._lags = deque(maxlen=LAG_WINDOW)
        self._window = {'samples': 0, 'missed': 0, 'start_ns': self._start_ns}
        # The sampling thread and the executor's callbacks share the guard
        # and the backend.
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._sampler = None

        self._published = 0
        self._joint_publisher = self.create_publisher(
            JointState, 'joint_states',
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        self._claim = JointClaim(self, 'joint_states', values['joint_name'],
                                 lambda: self._published)
        taken = self._claim.check_before_start(stop.settled)
        if taken:
            raise ParameterError(f'{taken}: one plant per actuator; give this one another '
                                 'joint_name or namespace')
        self._diagnostics_publisher = self.create_publisher(
            diagnostics.DiagnosticArray, '/diagnostics', 10)
        self._clock_publisher = (self.create_publisher(ClockMessage, '/clock', 10)
                                 if self._simulated else None)
        self._pending_command = None    # serialized; taken by the next sample
        self.create_subscription(Float64, 'voltage_command', self._on_command, COMMAND_QOS,
                                 raw=True)
        self.create_service(Trigger, '~/reset', self._on_reset)
        if self._simulated:
            self.create_timer(SIMULATED_TICK, self._on_simulated_tick, clock=self._steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        if not self._simulated:
            # The sampler must get the GIL within a small part of a period, even
            # while the executor thread is busy (a flood of commands).
            sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL))
            self._sampler = threading.Thread(target=self._sample_in_real_time,
                                             name='plant sampler', daemon=True)
            self._sampler.start()
        self.get_logger().info(
            f'{"simulated" if self._simulated else "real"} time at {values["rate"]:g} Hz, '
            f'max {values["max_voltage"]:g} V, watchdog {values["command_timeout"]:g} s')

    # parameters ----------------------------------------------------------

    @staticmethod
    def _actuator(values):
        return Actuator.from_mapping(values)

    @staticmethod
    def _limits(values):
        if values['max_voltage'] > values['voltage_limit']:
            raise ParameterError(f'max_voltage {values["max_voltage"]:g} V is above '
                                 f'voltage_limit {values["voltage_limit"]:g} V')
        if values['command_timeout'] < 2.0 / values['rate']:
            raise ParameterError(f'command_timeout {values["command_timeout"]:g} s is shorter '
                                 f'than 2 sample periods ({2.0 / values["rate"]:g} s at '
                                 f'{values["rate"]:g} Hz)')
        try:
            return GuardLimits(values['max_voltage'], values['command_timeout'],
                               values['slew_rate'])
        except ValueError as error:
            raise ParameterError(str(error))

    @staticmethod
    def _sensor(values):
        return StrokeSensor(values['noise_stddev'], values['quantization'], values['seed'])

    def _validate(self, values):
        self._actuator(values)
        self._limits(values)

    def _on_parameters_changed(self, names):
        with self._lock:
            self._apply_parameters(names)

    def _apply_parameters(self, names):
        values = self._params.values
        names = set(names)
        self._guard.set_limits(self._limits(values))
        if names & {'noise_stddev', 'quantization', 'seed'}:
            self._backend.sensor = self._sensor(values)
        if names & RESETTING:
            self._backend.units_in_series = values['units_in_series']
        self._backend.set_actuator(self._actuator(values), reset=bool(names & RESETTING))
        self.get_logger().info('parameters changed: ' + ', '.join(sorted(names))
                               + (' (actuator reset)' if names & RESETTING else ''))

    # commands and service --------------------------------------------------

    def _on_command(self, serialized):
        # Only the latest command counts: keep it for the next sample, unread, so
        # that a flood of commands costs the executor almost nothing.
        self._pending_command = serialized

    def _take_command(self):
        """Offer the latest command to the guard, at the latest sample's time."""
        serialized, self._pending_command = self._pending_command, None
        if serialized is None:
            return
        if not self._guard.command(deserialize_message(serialized, Float64).data, self._time):
            self.get_logger().warn(f'refused voltage command: {self._guard.counters.last_refusal}',
                                   throttle_duration_sec=1.0)

    def _on_emergency_stop(self, stop):
        with self._lock:
            latched = EMERGENCY_STOP in self._guard.holds
            if stop:
                self._guard.hold(EMERGENCY_STOP)
            else:
                self._guard.release(EMERGENCY_STOP)
        if stop and not latched:
            self.get_logger().error(
                f'emergency stop on {emergency_stop.TOPIC} (published by '
                f'{emergency_stop.senders(self)}): holding 0 V, refusing commands until it '
                'is released')
        elif not stop and latched:
            self.get_logger().warn('emergency stop released: commands are accepted again')

    def _on_reset(self, _request, response):
        with self._lock:
            self._backend.reset()
        response.success = True
        response.message = f'actuator at rest at t = {self._time:.6f} s'
        return response

    # sampling ----------------------------------------------------------------

    def _sample(self, index):
        """Read the actuator at sample ``index``, publish it, apply the next voltage."""
        time = index * self._period_ns * 1e-9
        self._take_command()
        if self._fault:
            voltage = self._guard.shutdown()
            reading = None
        else:
            try:
                reading = self._backend.read(time)
            except SimulationError as error:
                self._fault = str(error)
                self.get_logger().error(f'simulation failed, holding 0 V: {error}')
                reading = None
            trips = self._guard.counters.watchdog_trips
            voltage = self._guard.update(time) if reading is not None else self._guard.shutdown()
            if self._guard.counters.watchdog_trips > trips:
                self.get_logger().warn(f'no voltage command for over '
                                       f'{self._guard.limits.command_timeout:g} s at t = '
                                       f'{time:.3f} s: watchdog holds 0 V')
        self._backend.apply(voltage)
        self._index, self._time = index, time
        if reading is not None:
            self._publish_sample(index, reading.stroke, reading.velocity, voltage)

    def _stamp(self, index):
        return _time_message(self._stamp_origin_ns + index * self._period_ns)

    def _publish_sample(self, index, stroke, velocity, voltage):
        message = JointState()
        message.header.stamp = self._stamp(index)
        message.name = [self._params.values['joint_name']]
        message.position = [stroke]
        message.velocity = [velocity]
        message.effort = [voltage]
        self._joint_publisher.publish(message)
        self._published += 1

    def _sample_in_real_time(self):
        """Sample at every deadline of the steady clock until stop() (sampling thread)."""
        while not self._stopping.is_set():
            deadline = self._start_ns + (self._index + 1) * self._period_ns
            wait = deadline - time.monotonic_ns()
            if wait > 0 and self._stopping.wait(wait * 1e-9):
                break
            elapsed = time.monotonic_ns() - self._start_ns
            index = elapsed // self._period_ns
            with self._lock:
                missed = index - self._index - 1 if self._index >= 0 else 0
                self._missed += missed
                self._window['missed'] += missed
                self._window['samples'] += 1
                self._lags.append((elapsed - index * self._period_ns) * 1e-9)
                self._sample(index)

    def _on_simulated_tick(self):
        with self._lock:
            self._simulate_batch()

    def _simulate_batch(self):
        scale = self._params.values['time_scale']
        if scale > 0.0:
            elapsed = time.monotonic_ns() - self._start_ns
            due = min(int(elapsed * scale) // self._period_ns, self._index + max(1, int(
                CATCH_UP * scale * SIMULATED_TICK * 1e9) // self._period_ns))
        else:
            due = self._index + MAX_BATCH
        first, last = self._index + 1, min(due, self._index + MAX_BATCH)
        for index in range(first, last + 1):
            self._sample(index)
        self._window['samples'] += max(last - first + 1, 0)
        if last >= first:
            self._clock_publisher.publish(ClockMessage(clock=self._stamp(last)))

    # diagnostics and exit ------------------------------------------------------

    def _publish_diagnostics(self):
        conflict = self._claim.poll()
        with self._lock:
            array = self._diagnostics(conflict)
        self._diagnostics_publisher.publish(array)

    def _diagnostics(self, conflict):
        values = self._params.values
        hardware = diagnostics.hardware_id(self, values['joint_name'])
        counters = self._guard.counters
        state = self._backend.simulator.state()
        now_ns = time.monotonic_ns()
        window_s = max((now_ns - self._window['start_ns']) * 1e-9, 1e-9)
        if self._fault:
            actuator_level, actuator_message = diagnostics.ERROR, self._fault
        else:
            actuator_level, actuator_message = diagnostics.OK, 'simulating'
        safety_level, safety_message = diagnostics.OK, 'commands accepted'
        if EMERGENCY_STOP in self._guard.holds:
            safety_level = diagnostics.ERROR
            safety_message = 'emergency stop: holding 0 V, refusing commands'
        elif conflict:
            safety_level, safety_message = diagnostics.ERROR, conflict
        elif self._guard.watchdog_tripped:
            safety_level, safety_message = diagnostics.WARN, 'watchdog: no command, holding 0 V'
        elif counters.refused:
            safety_level, safety_message = diagnostics.WARN, counters.last_refusal
        timing = {'mode': 'simulated' if self._simulated else 'real time',
                  'sample time (s)': self._time,
                  'achieved rate (samples/s of real time)': self._window['samples'] / window_s}
        timing_level, timing_message = diagnostics.OK, 'on time'
        if not self._simulated:
            lags = np.array(self._lags) if self._lags else np.zeros(1)
            timing.update({'samples': self._index + 1 - self._missed,
                           'missed deadlines': self._missed,
                           'missed deadlines, last period': self._window['missed'],
                           'lag p50 (s)': float(np.percentile(lags, 50)),
                           'lag p99 (s)': float(np.percentile(lags, 99)),
                           'worst lag (s)': float(lags.max())})
            if self._window['missed']:
                timing_level = diagnostics.WARN
                timing_message = f'{self._window["missed"]} missed deadlines'
        else:
            timing['time scale (simulated s per real s)'] = (
                self._window['samples'] * self._period_ns * 1e-9 / window_s)
        self._window = {'samples': 0, 'missed': 0, 'start_ns': now_ns}
        return diagnostics.array(self, [
            diagnostics.status(self, 'actuator', hardware, actuator_level, actuator_message, {
                'applied voltage (V)': self._guard.output,
                'commanded voltage (V)': self._guard.target,
                'stroke (m)': state.stroke * self._backend.units_in_series,
                'strain': state.strain}),
            diagnostics.status(self, 'safety', hardware, safety_level, safety_message, {
                'accepted commands': counters.accepted,
                'refused commands': counters.refused,
                'clamped commands': counters.clamped,
                'watchdog trips': counters.watchdog_trips,
                'emergency stop': EMERGENCY_STOP in self._guard.holds,
                'voltage limit (V)': values['voltage_limit'],
                'max voltage (V)': values['max_voltage'],
                'command timeout (s)': values['command_timeout']}),
            diagnostics.status(self, 'timing', hardware, timing_level, timing_message, timing),
        ])

    def stop(self):
        """Stop sampling, bring the actuator to 0 V and publish that as one last sample."""
        self._stop_sampling()
        with self._lock:
            self._guard.shutdown()
            self._backend.cleanup()
            if not self._fault:
                index = self._index + 1
                reading = self._backend.read(index * self._period_ns * 1e-9)
                self._publish_sample(index, reading.stroke, reading.velocity, 0.0)
        # Let the subscribers have the last, 0 V sample before the node goes.
        spin.deliver_last_message(self._joint_publisher)
        self.get_logger().info('stopped at 0 V')

    def destroy_node(self):
        """Join the sampling thread before the publishers go away."""
        self._stop_sampling()
        super().destroy_node()

    def _stop_sampling(self):
        self._stopping.set()
        if self._sampler is not None and self._sampler.is_alive():
            self._sampler.join()


def _time_message(nanoseconds):
    seconds, remainder = divmod(nanoseconds, 1_000_000_000)
    return TimeMessage(sec=seconds, nanosec=remainder)


def main(args=None):
    """Entry point of the plant executable."""
    return spin.run([PlantNode], args=args)
