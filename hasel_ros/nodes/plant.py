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
plant: Peano-HASEL actuators on ROS 2, simulated or on a real amplifier.

Subscribes ``voltage_command`` (std_msgs/Float64, V) and applies the latest
accepted value, through the safety layer, from the next sample on (older ones
are dropped unread, so a flood of commands cannot starve the samples);
publishes ``joint_states`` (position = stroke m, velocity m/s, effort = the
voltage applied at that sample, V: the amplifier's monitored output where
the backend monitors it; header.stamp = the sample's time, on the device's
own clock, offset to ROS time once, where the backend has one),
``amplifier_monitor`` (sensor_msgs/BatteryState: monitored voltage V and
current A, stamped like the sample) where the backend monitors them, REP 107
``/diagnostics`` at 1 Hz and, on simulated time, ``/clock``.  ``~/reset``
(std_srvs/Trigger) puts a simulated actuator back at rest.

A managed (lifecycle) node, as ROS drivers are: configure opens and
identifies the backend (``backend``: simulated, serial or a plug-in of the
``hasel_ros.backends`` entry points), activate arms it, deactivate and
cleanup return it to 0 V.  The simulated actuator, with nothing to arm,
configures and activates itself at start; a hardware backend starts
unconfigured, at 0 V, and waits for the transitions.

``/emergency_stop`` (std_msgs/Bool, reliable, transient local) ``true``
holds 0 V from the next sample on and refuses commands until ``false``; on
hardware it also disarms, and re-arming needs an activate transition after
the release.  A hardware fault (trip, lost device, sensor dropout), the
watchdog or a change of the voltage limits on hardware gives 0 V and disarms
at once, is an ERROR in /diagnostics, and needs an activate transition.
The plant refuses to start when another node already publishes its joint on
``joint_states``, and reports ERROR if one appears later.

Several simulated actuators (``joints``: their names, each with its own
parameters ``<joint>.<name>``, doc/multi.md): one JointState per sample names
them all, in that order, and ``voltage_commands`` (std_msgs/Float64MultiArray,
V, one per joint in that order, as ros2_control's forward command controller)
replaces voltage_command; each joint has its own guard and watchdog.

Real time (default): a sampling thread on the steady clock at ``sample_rate``,
outside the executor so that callbacks do not delay it (hasel_ros.timing).
Simulated time (``simulated_time: true``, simulated backend only): the plant
owns the clock, starting at 0 s, and runs ``time_scale`` times faster than
real time (0 = as fast as it can), in batches sized by real time; while a
node publishes voltage_command, each batch waits (COMMAND_WAIT at most) for
a command computed on the previous batch's /clock, which applies from the
sample of that clock's time.  It never follows another node's /clock:
``use_sim_time`` without ``simulated_time`` is refused at start.
"""

import math
import sys
import threading
import time

from builtin_interfaces.msg import Time as TimeMessage
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import BatteryState, JointState
from std_msgs.msg import Float64, Float64MultiArray, Header
from std_srvs.srv import Trigger

from hasel_ros import backend_plugins, integrator
from hasel_ros.actuator import Actuator, ParameterError
from hasel_ros.backend import BackendError, SimulatedBackend
from hasel_ros.node_settings import joint_values, PER_JOINT, PLANT, split_joint_parameter
from hasel_ros.nodes import diagnostics, emergency_stop, spin
from hasel_ros.nodes.joint_claim import JointClaim
from hasel_ros.nodes.joint_state_frame import JointStateFrame
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.safety import EMERGENCY_STOP, node_limits, VoltageGuard
from hasel_ros.simulator import SimulationError
from hasel_ros.timing import RealTimeSchedule, scheduling, SimulatedSchedule, TimingWindow

SPECS = specs_from(PLANT)
"""The plant's parameters (hasel_ros.node_settings.PLANT)."""

ACTUATOR_NAMES = frozenset(PER_JOINT['plant'])
"""Parameters of one simulated actuator (each joint's own, with joints)."""

SENSOR_NAMES = frozenset({'noise_stddev', 'quantization', 'seed'})
"""Parameters of the simulated stroke sensors (one per joint, seeds seed, seed + 1, ...)."""

RESETTING = {'width', 'length', 'units_in_series'}
"""Parameters whose change moves the stroke's zero: the actuator is reset."""

LIMITS = {'voltage_limit', 'max_voltage', 'command_timeout', 'slew_rate'}
"""Parameters whose change disarms a hardware backend."""

SIMULATED_TICK = 5e-4
"""Real seconds between two looks at whether the next batch of simulated samples may run."""

BATCH_BUDGET = 5e-3
"""Real seconds that one batch of simulated samples may take (other callbacks wait)."""

BATCH_TIMEOUT_SHARE = 0.5
"""Most simulated time in one batch, as a share of command_timeout: one command per batch
keeps the watchdog quiet."""

CATCH_UP = 0.01
"""Real seconds' worth of samples at time_scale that one batch catches up when behind."""

COMMAND_WAIT = 5e-3
"""Real seconds that a batch waits for a command in answer to the previous batch's /clock."""

GIL_SWITCH_INTERVAL = 1e-4
"""s a thread may hold the GIL while the sampler waits for it (Python's default: 5 ms)."""

FAULT_CHECK_PERIOD = 0.02
"""s between the executor's checks for a fault that the sampler found."""

COMMAND_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
"""voltage_command: only the latest command counts, so DDS drops the stale ones."""

INACTIVE = 'not active'
FAULT = 'fault'
"""Holds of the plant's guard besides the emergency stop."""


class PlantNode(LifecycleNode):
    """Peano-HASEL actuators (one per joint) behind the safety layer, as a managed node."""

    def __init__(self, **kwargs):
        """Declare parameters, create topics, service and timers; a simulated one starts."""
        super().__init__('plant', **kwargs)
        self._started = False           # no transition while it settles (see on_configure)
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      validate=self._validate, per_joint=PER_JOINT['plant'])
        values = self._params.values
        self._hardware = values['backend'] != 'simulated'
        self._simulated = values['simulated_time']
        self._several = bool(values['joints'])
        self._joints = values['joints'] or (values['joint_name'],)
        if self._several and self._hardware:
            raise ParameterError(f'joints needs the simulated backend, not '
                                 f'{values["backend"]!r}: a hardware backend drives one '
                                 'amplifier channel; run one plant per channel')
        if self.get_parameter('use_sim_time').value and not self._simulated:
            raise ParameterError('use_sim_time needs simulated_time: true. The plant does not '
                                 'follow an external /clock; on simulated time it is the '
                                 'clock (it publishes /clock)')
        if self._hardware and self._simulated:
            raise ParameterError(f'simulated_time needs the simulated backend, not '
                                 f'{values["backend"]!r}: a real actuator runs in real time')
        self._joint_guards = [VoltageGuard(self._limits(values)) for _ in self._joints]
        self._hold(INACTIVE)
        self._backend = None
        self._device = None
        self._fault = ''
        self._fault_pending = False
        self._active = False
        self._period_ns = int(round(1e9 / values['sample_rate']))
        self._time = 0.0
        self._readings = None
        self._device_offset_ns = None   # stamp - device time of a backend with a clock
        self._device_time = None        # of the last sample published
        start_ns = time.monotonic_ns()
        self._schedule = (SimulatedSchedule(self._period_ns, start_ns, BATCH_BUDGET * 1e9,
                                            CATCH_UP * 1e9, COMMAND_WAIT * 1e9)
                          if self._simulated
                          else RealTimeSchedule(self._period_ns, start_ns))
        self._window = TimingWindow(start_ns)
        self._scheduling = scheduling()  # of the thread that samples (simulated: this one)
        self._stamp_origin_ns = 0 if self._simulated else self.get_clock().now().nanoseconds
        # The sampling thread and the executor's callbacks share the guard
        # and the backend.
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._sampler = None

        self._published = 0
        self._frame = JointStateFrame(self._names())
        self._joint_publisher = self.create_publisher(
            JointState, 'joint_states',
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self._monitor_publisher = self.create_publisher(BatteryState, 'amplifier_monitor', 100)
        self._clock_publisher = (self.create_publisher(ClockMessage, '/clock', 10)
                                 if self._simulated else None)
        if not self._hardware:
            # Load the model's compiled kernels while the node listens for a latched
            # emergency stop (0.5 s at least); configure then finds them loaded.
            threading.Thread(target=integrator.warm_up_batch_stepper, name='plant warm-up',
                             daemon=True).start()
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        self._claim = JointClaim(self, 'joint_states', self._joints, lambda: self._published)
        taken = self._claim.check_before_start(stop.settled)
        if taken:
            raise ParameterError(f'{taken}: one plant per actuator; give this one another '
                                 'joint_name or namespace')
        self._pending_command = None    # serialized; taken by the next sample
        self._refused_messages = 0      # voltage_commands of the wrong length
        self._reported_messages = 0     # of those, the ones in /diagnostics already
        self._command_type = Float64MultiArray if self._several else Float64
        self.create_subscription(self._command_type,
                                 'voltage_commands' if self._several else 'voltage_command',
                                 self._on_command, COMMAND_QOS, raw=True)
        self.create_service(Trigger, '~/reset', self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self._simulated:
            self.create_timer(SIMULATED_TICK, self._on_simulated_tick, clock=steady)
        self.create_timer(FAULT_CHECK_PERIOD, self._on_fault_check, clock=steady)
        self._diagnostics = diagnostics.Updater(self, lambda: ','.join(self._names()))
        if self._several:
            for index, joint in enumerate(self._joints):
                self._diagnostics.add('actuator', lambda status, index=index:
                                      self._actuator_status(status, index), joint=joint)
        else:
            self._diagnostics.add('actuator', lambda status: self._actuator_status(status, 0))
        self._diagnostics.add('safety', self._safety_status)
        self._diagnostics.add('timing', self._timing_status)
        self._started = True
        if not self._hardware:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS or (
                    self.trigger_activate() != TransitionCallbackReturn.SUCCESS):
                raise spin.StartupError('the simulated actuator did not start (see the log)')
        else:
            self.get_logger().info(
                f'{values["backend"]} backend on {values["device"] or "(no device)"}: '
                'unconfigured at 0 V; configure, then activate to arm')

    @property
    def active(self):
        """Whether the plant samples and may output a voltage (the active lifecycle state)."""
        return self._active

    # lifecycle -------------------------------------------------------------

    def on_configure(self, state):
        """Create the backend, open and identify the device, check its limits."""
        if not self._started:
            self.get_logger().warn('configure refused: the plant is still starting')
            return TransitionCallbackReturn.FAILURE
        values = self._params.values
        backend = None
        try:
            backend = backend_plugins.load(values['backend'])(dict(values))
            device = backend.configure()
        except Exception as error:  # rclpy would turn it into a silent ERROR
            self.get_logger().error(f'configure failed: {type(error).__name__}: {error}')
            if backend is not None:
                self._cleanup_quietly(backend)
            return TransitionCallbackReturn.FAILURE
        if values['max_voltage'] > device.max_voltage:
            self.get_logger().error(
                f'configure failed: max_voltage {values["max_voltage"]:g} V is above the '
                f"device's limit of {device.max_voltage:g} V ({device.name})")
            self._cleanup_quietly(backend)
            return TransitionCallbackReturn.FAILURE
        with self._lock:
            self._backend, self._device = backend, device
        self.get_logger().info(f'configured {device.name}: up to {device.max_voltage:g} V')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Arm the backend and start sampling; hardware is not armed during an emergency stop."""
        if self._hardware and EMERGENCY_STOP in self._holds:
            self.get_logger().error('activate refused: the emergency stop is latched')
            return TransitionCallbackReturn.FAILURE
        try:
            self._backend.activate()
        except BackendError as error:
            self.get_logger().error(f'activate failed, holding 0 V: {error}')
            return TransitionCallbackReturn.FAILURE
        with self._lock:
            self._fault, self._fault_pending = '', False
            self._pending_command = None        # a command from before arming is stale
            self._release(FAULT)
            self._release(INACTIVE)
            self._schedule.index = max(self._schedule.index, self._due_index())
            self._time = self._schedule.index * self._period_ns * 1e-9
            self._active = True
        if not self._simulated:
            self._start_sampling()
        values = self._params.values
        self.get_logger().info(
            f'active: {"simulated" if self._simulated else "real"} time at '
            f'{values["sample_rate"]:g} Hz, max {values["max_voltage"]:g} V, watchdog '
            f'{values["command_timeout"]:g} s')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state):
        """Stop sampling, 0 V and disarm."""
        self._disarm()
        self.get_logger().info('inactive: 0 V, disarmed')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state):
        """0 V and close the device."""
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state):
        """0 V, disarm and close, from any state."""
        self._disarm()
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state):
        """Leave the device at 0 V and closed after a transition raised."""
        self._disarm()
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def _disarm(self):
        self._stop_sampling()
        with self._lock:
            self._active = False
            self._hold(INACTIVE)
            if self._backend is not None:
                try:
                    self._backend.deactivate()
                except BackendError as error:
                    self.get_logger().error(f'disarming failed: {error}')

    def _close(self):
        with self._lock:
            backend, self._backend = self._backend, None
        if backend is not None:
            self._cleanup_quietly(backend)

    def _cleanup_quietly(self, backend):
        """Close ``backend`` at 0 V; a failure is logged, not raised."""
        try:
            backend.cleanup()
        except (BackendError, OSError) as error:
            self.get_logger().error(f'closing the device failed: {error}')

    def _due_index(self):
        if self._simulated:
            return self._schedule.index
        return (time.monotonic_ns() - self._schedule.start_ns) // self._period_ns

    # holds ---------------------------------------------------------------

    @property
    def _holds(self):
        """The holds latched on every joint's guard (they are held and released together)."""
        return self._joint_guards[0].holds

    def _hold(self, reason):
        for guard in self._joint_guards:
            guard.hold(reason)

    def _release(self, reason):
        for guard in self._joint_guards:
            guard.release(reason)

    def _names(self):
        """Return the joints' names, in the order of joint_states."""
        values = self._params.values
        return list(values['joints']) or [values['joint_name']]

    # parameters ----------------------------------------------------------

    @staticmethod
    def _per_joint(values):
        """Each joint's parameter values, in order (one for a plant without joints)."""
        return [joint_values(values, joint) for joint in values['joints']] or [values]

    @staticmethod
    def _actuator(values):
        return Actuator.from_mapping(values)

    @staticmethod
    def _limits(values):
        try:
            return node_limits(values, values['sample_rate'], 'sample periods')
        except ValueError as error:
            raise ParameterError(str(error))

    def _validate(self, values):
        for own in self._per_joint(values):
            try:
                self._actuator(own)
            except ParameterError as error:
                raise ParameterError(f'joint {own["joint_name"]!r}: {error}'
                                     if values['joints'] else str(error))
        self._limits(values)
        device = getattr(self, '_device', None)
        if device is not None and values['max_voltage'] > device.max_voltage:
            raise ParameterError(f'max_voltage {values["max_voltage"]:g} V is above the '
                                 f"device's limit of {device.max_voltage:g} V")

    def _on_parameters_changed(self, names):
        with self._lock:
            self._apply_parameters(names)

    def _apply_parameters(self, names):
        values = self._params.values
        names = set(names)
        limits = self._limits(values)
        for guard in self._joint_guards:
            guard.set_limits(limits)
        if 'joint_name' in names:
            self._frame = JointStateFrame(self._names())
        if self._hardware and names & LIMITS and self._active:
            self._raise_fault(f'voltage limits changed ({", ".join(sorted(names & LIMITS))}): '
                              'disarmed; activate to re-arm')
        reset = []
        if isinstance(self._backend, SimulatedBackend):
            if names & SENSOR_NAMES:
                self._backend.sensors = backend_plugins.simulated_sensors(values,
                                                                          len(self._joints))
            per_joint = self._per_joint(values)
            for index, own in self._changed_per_joint(names).items():
                joint = per_joint[index]
                if own & RESETTING:
                    self._backend.set_units_in_series(index, joint['units_in_series'])
                    reset.append(self._joints[index])
                self._backend.set_actuator(self._actuator(joint), reset=bool(own & RESETTING),
                                           index=index)
        self.get_logger().info('parameters changed: ' + ', '.join(sorted(names))
                               + (f' (reset: {", ".join(reset)})' if reset else ''))

    def _changed_per_joint(self, names):
        """Return {joint index: the actuator parameters of that joint among ``names``}."""
        changed = {}
        for name in names:
            joint, own = split_joint_parameter(name) or (None, name)
            if self._several and joint in self._joints:
                changed.setdefault(self._joints.index(joint), set()).add(own)
            elif not self._several and own in ACTUATOR_NAMES:
                changed.setdefault(0, set()).add(own)
        return changed

    # commands, emergency stop, service ------------------------------------------

    def _on_command(self, serialized):
        # Only the latest command counts: keep it for the next sample, unread, so
        # that a flood of commands costs the executor almost nothing.
        self._pending_command = serialized

    def _take_command(self):
        """Offer the latest command to the guards, at the latest sample's time."""
        serialized, self._pending_command = self._pending_command, None
        if serialized is None:
            return
        data = deserialize_message(serialized, self._command_type).data
        if not self._several:
            data = (data,)
        elif len(data) != len(self._joint_guards):
            self._refused_messages += 1
            self.get_logger().warn(f'refused voltage_commands: {len(data)} values for '
                                   f'{len(self._joint_guards)} joints', throttle_duration_sec=1.0)
            return
        elif not all(map(math.isfinite, data)):
            data = [math.nan] * len(data)      # all or none: each guard refuses it
        refusals = [guard.counters.last_refusal for guard, voltage in zip(self._joint_guards, data)
                    if not guard.command(voltage, self._time)]
        if refusals:
            self.get_logger().warn(f'refused voltage command: {refusals[0]}',
                                   throttle_duration_sec=1.0)

    def _on_emergency_stop(self, stop):
        with self._lock:
            latched = EMERGENCY_STOP in self._holds
            if stop:
                self._hold(EMERGENCY_STOP)
                if self._hardware and self._active:
                    self._raise_fault('emergency stop: disarmed; activate to re-arm after '
                                      'it is released')
            else:
                self._release(EMERGENCY_STOP)
        if stop and not latched:
            self.get_logger().error(
                f'emergency stop on {emergency_stop.TOPIC} (published by '
                f'{emergency_stop.senders(self)}): holding 0 V, refusing commands until it '
                'is released')
        elif not stop and latched:
            self.get_logger().warn('emergency stop released: commands are accepted again'
                                   + (' once activated' if self._hardware else ''))

    def _on_reset(self, _request, response):
        with self._lock:
            if isinstance(self._backend, SimulatedBackend):
                self._backend.reset()
                response.success = True
                response.message = (f'{"actuators" if self._several else "actuator"} at rest at '
                                    f't = {self._time:.6f} s')
            else:
                response.success = False
                response.message = 'only a simulated actuator can be reset'
        return response

    # faults --------------------------------------------------------------------

    def _raise_fault(self, cause):
        """0 V and disarm now (the lock is held); the executor deactivates the node."""
        if self._fault:
            return
        self._fault, self._fault_pending = cause, True
        self._hold(FAULT)
        if self._backend is not None:
            try:
                self._backend.deactivate()
            except BackendError as error:
                cause = f'{cause}; disarming failed too: {error}'
        self.get_logger().error(f'{cause}: holding 0 V')

    def _on_fault_check(self):
        if self._fault_pending and self._active:
            self._fault_pending = False
            self.trigger_deactivate()

    # sampling ----------------------------------------------------------------

    def _sample(self, index):
        """Read the actuator at sample ``index``, publish it, apply the next voltage."""
        sample_time = index * self._period_ns * 1e-9
        self._take_command()
        if self._fault or not self._active:
            return
        try:
            readings = self._backend.read_all(sample_time)
            trips = self._watchdog_trips()
            voltages = [guard.update(sample_time) for guard in self._joint_guards]
            if self._watchdog_trips() > trips:
                message = (f'no voltage command for over '
                           f'{self._joint_guards[0].limits.command_timeout:g} s at t = '
                           f'{sample_time:.3f} s: watchdog holds 0 V')
                if self._hardware:
                    self._raise_fault(message + ', disarmed; activate to re-arm')
                    return
                self.get_logger().warn(message)
            self._backend.apply_all(voltages)
        except (BackendError, SimulationError) as error:
            self._raise_fault(f'{"backend" if self._hardware else "simulation"} failed: '
                              f'{error}')
            return
        self._time, self._readings = sample_time, readings
        stamp_ns = self._stamp_ns(index)
        device_time = float(readings.time[0])   # a backend with a clock has one actuator
        if math.isfinite(device_time):
            # A device with a clock: stamp its samples on its time, each once.
            if device_time == self._device_time:
                return
            device_ns = round(device_time * 1e9)
            if self._device_offset_ns is None:
                self._device_offset_ns = stamp_ns - device_ns
            stamp_ns, self._device_time = self._device_offset_ns + device_ns, device_time
        self._publish_sample(stamp_ns, readings, voltages)

    def _watchdog_trips(self):
        return sum(guard.counters.watchdog_trips for guard in self._joint_guards)

    def _stamp_ns(self, index):
        return self._stamp_origin_ns + index * self._period_ns

    def _publish_sample(self, stamp_ns, readings, voltages):
        """Publish one JointState (effort: the monitored voltage, else the applied one)."""
        effort = np.where(np.isfinite(readings.voltage), readings.voltage, voltages)
        self._joint_publisher.publish(self._frame.serialize(stamp_ns, readings.stroke,
                                                            readings.velocity, effort))
        self._published += 1
        voltage, current = float(readings.voltage[0]), float(readings.current[0])
        if math.isfinite(voltage) or math.isfinite(current):  # a monitor: one actuator
            self._monitor_publisher.publish(BatteryState(
                header=Header(stamp=_time_message(stamp_ns)), voltage=voltage,
                current=current, charge=math.nan, capacity=math.nan,
                design_capacity=math.nan, percentage=math.nan, present=True))

    def _last_stamp_ns(self, index, reading):
        """Stamp the last sample after every one before it, on the device's time if any."""
        if self._device_offset_ns is None or not math.isfinite(reading.time):
            return self._stamp_ns(index)
        return self._device_offset_ns + max(round(reading.time * 1e9),
                                            round(self._device_time * 1e9) + 1)

    def _start_sampling(self):
        # The sampler must get the GIL within a small part of a period, even
        # while the executor thread is busy (a flood of commands).
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL))
        self._stopping.clear()
        self._sampler = threading.Thread(target=self._sample_in_real_time,
                                         name='plant sampler', daemon=True)
        self._sampler.start()

    def _sample_in_real_time(self):
        """Sample at every deadline of the steady clock until stopped (sampling thread)."""
        self._scheduling = scheduling()
        while not self._stopping.is_set():
            wait = self._schedule.wait_ns(time.monotonic_ns())
            if wait > 0 and self._stopping.wait(wait * 1e-9):
                break
            with self._lock:
                due = self._schedule.take(time.monotonic_ns())
                self._window.count(1, due.missed, due.lag_ns)
                self._sample(due.index)

    def _on_simulated_tick(self):
        """
        Simulate the next batch of samples; publish /clock at the time of the sample after it.

        While a node publishes voltage_command, a batch starts only once a
        command came after the previous /clock, or COMMAND_WAIT after it: so a
        command computed on that clock applies from the sample of its time.
        """
        with self._lock:
            if not self._active or (
                    not self._schedule.ready(time.monotonic_ns(),
                                             self._pending_command is not None)
                    and self._command_publishers()):
                return
            values = self._params.values
            most = values['command_timeout'] * BATCH_TIMEOUT_SHARE * values['sample_rate']
            count = 0
            for index in self._schedule.batch(time.monotonic_ns, values['time_scale'], most):
                self._sample(index)
                count += 1
            self._window.count(count)
            if count:
                self._clock_publisher.publish(ClockMessage(
                    clock=_time_message(self._stamp_ns(self._schedule.index + 1))))

    def _command_publishers(self):
        """Return how many nodes publish on the (remapped) voltage_command topic."""
        topic = next(subscription.topic_name for subscription in self.subscriptions
                     if subscription.callback == self._on_command)
        return self.count_publishers(topic)

    # diagnostics and exit ------------------------------------------------------

    def _actuator_status(self, status, index):
        reading = None if self._readings is None else self._readings.reading(index)
        guard = self._joint_guards[index]
        if self._fault:
            status.summary(diagnostics.ERROR, self._fault)
        elif not self._active:
            status.summary(diagnostics.OK, 'inactive: 0 V, disarmed')
        else:
            status.summary(diagnostics.OK, 'hardware' if self._hardware else 'simulating')
        status.add('backend', self._params.values['backend'])
        status.add('device', self._device.name if self._device else 'not configured')
        status.add('applied voltage (V)', guard.output)
        status.add('commanded voltage (V)', guard.target)
        if reading is not None:
            status.add('stroke (m)', reading.stroke)
            status.add('monitored voltage (V)', reading.voltage)
            status.add('monitored current (A)', reading.current)

    def _safety_status(self, status):
        values = self._params.values
        conflict = self._claim.poll()
        counters = [guard.counters for guard in self._joint_guards]
        refusals = [c.last_refusal for c in counters if c.refused]
        tripped = [joint for joint, guard in zip(self._joints, self._joint_guards)
                   if guard.watchdog_tripped]
        status.summary(diagnostics.OK, 'commands accepted')
        if EMERGENCY_STOP in self._holds:
            status.summary(diagnostics.ERROR, 'emergency stop: holding 0 V, refusing commands')
        elif conflict:
            status.summary(diagnostics.ERROR, conflict)
        elif tripped:
            status.summary(diagnostics.WARN, 'watchdog: no command, holding 0 V'
                           + (f' ({", ".join(tripped)})' if self._several else ''))
        elif self._refused_messages > self._reported_messages:
            status.summary(diagnostics.WARN, f'{self._refused_messages - self._reported_messages}'
                           f' voltage_commands of the wrong length (not {len(self._joints)} '
                           'values)')
        elif refusals:
            status.summary(diagnostics.WARN, refusals[-1])
        self._reported_messages = self._refused_messages
        if self._several:
            status.add('refused voltage_commands of the wrong length', self._refused_messages)
        for key, value in (('accepted commands', sum(c.accepted for c in counters)),
                           ('refused commands', sum(c.refused for c in counters)),
                           ('clamped commands', sum(c.clamped for c in counters)),
                           ('watchdog trips', sum(c.watchdog_trips for c in counters)),
                           ('emergency stop', EMERGENCY_STOP in self._holds),
                           ('voltage limit (V)', values['voltage_limit']),
                           ('max voltage (V)', values['max_voltage']),
                           ('command timeout (s)', values['command_timeout'])):
            status.add(key, value)

    def _timing_status(self, status):
        with self._lock:
            scale = self._params.values['time_scale'] if self._simulated else None
            warn, message, values = self._window.close(time.monotonic_ns(), self._period_ns,
                                                       scale)
        status.summary(diagnostics.WARN if warn else diagnostics.OK, message)
        status.add('mode', 'simulated' if self._simulated else 'real time')
        status.add('scheduling', self._scheduling)
        status.add('sample time (s)', self._time)
        for key, value in values.items():
            status.add(key, value)

    def stop(self):
        """Stop sampling, bring the actuator to 0 V and publish that as one last sample."""
        self._stop_sampling()
        with self._lock:
            for guard in self._joint_guards:
                guard.shutdown()
            self._active = False
            if self._backend is not None and not self._fault:
                try:
                    zeros = [0.0] * len(self._joints)
                    self._backend.apply_all(zeros)
                    index = self._schedule.index + 1
                    readings = self._backend.read_all(index * self._period_ns * 1e-9)
                    self._publish_sample(self._last_stamp_ns(index, readings.reading(0)),
                                         readings, zeros)
                except (BackendError, SimulationError) as error:
                    self.get_logger().error(f'last sample failed: {error}')
        self._disarm()
        self._close()
        # Let the subscribers have the last, 0 V sample before the node goes.
        spin.deliver_last_message(self._joint_publisher)
        self.get_logger().info('stopped at 0 V')

    def destroy_node(self):
        """Stop sampling and release the device (0 V, closed) before the node goes."""
        self._disarm()
        self._close()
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
