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
cleanup return it to 0 V.  joint_states, amplifier_monitor,
electrical_states and /clock flow while it is configured: inactive (also
after a fault) the backend is only read, at 0 V and disarmed, at the same
rate, as ros2_control reads a hardware component's states while it is
inactive.  A failed configure or activate is one ERROR line with the
cause.  With ``autostart`` (default: true for the simulated backend, false
for hardware) the node configures and activates itself once the executor
spins it, as nav2's lifecycle manager would, and a failure ends the
process with status 1; otherwise it waits, unconfigured at 0 V, for the
transitions.

The path of a voltage to the amplifier is hasel_ros.plant_loop's PlantLoop,
without ROS; this node hosts it: parameters, topics, services, lifecycle
transitions and diagnostics (hasel_ros.nodes.plant_diagnostics).

``/emergency_stop`` (std_msgs/Bool, reliable, transient local) ``true``
holds 0 V from the next sample on and refuses commands until ``false``; on
hardware it also disarms, and re-arming needs an activate transition after
the release.  A hardware fault (trip, lost device, sensor dropout), the
watchdog or a change of the voltage limits on hardware gives 0 V and disarms
at once, is an ERROR in /diagnostics, and needs an activate transition.
The plant refuses to start when another plant on this machine holds its
joint's lock, or another node already publishes the joint on
``joint_states``, and reports ERROR if one appears later
(hasel_ros.nodes.joint_claim).

Several simulated actuators (``joints``: their names, each with its own
parameters ``<joint>.<name>``, doc/multi.md): one JointState per sample names
them all, in that order, and ``voltage_commands`` (std_msgs/Float64MultiArray,
V, one per joint in that order, as ros2_control's forward command controller)
replaces voltage_command; each joint has its own guard and watchdog.

Real time (default): a sampling thread on the steady clock at ``sample_rate``,
outside the executor so that callbacks do not delay it (hasel_ros.hardware.timing).
Simulated time (``simulated_time: true``, simulated backend only): the plant
owns the clock, starting at 0 s, and runs ``time_scale`` times faster than
real time (0 = as fast as it can), in batches sized by real time; while a
node publishes voltage_command or joint_commands (in strain mode:
strain_setpoint or joint_commands), each batch waits (COMMAND_WAIT at most)
for a command computed on the previous batch's /clock, which applies from
the sample of that clock's time; another node that publishes /clock already
when the plant starts refuses the start.  An outside clock (``use_sim_time:
true`` without ``simulated_time``, simulated backend only): the plant
follows the /clock that another node publishes (a simulator's), taking the
samples as it advances, each stamped with the clock's time of it, from the
clock's first time heard; a paused clock takes none, and the watchdog counts
the clock's time (OUTSIDE_CLOCK).

``control_mode: strain`` runs the strain controller in the plant's loop,
on each sample, towards the goals of hasel_ros.nodes.plant_commands
(strain setpoints, trajectories, joint commands); voltage commands are
then refused (doc/control.md).
"""

import functools
import math

from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMessage
from std_srvs.srv import Trigger

from hasel_ros.config.node_settings import (
    PER_JOINT,
    PLANT,
    PLANT_CONTROL_NAMES,
    PLANT_SENSING_NAMES,
    split_joint_parameter,
)
from hasel_ros.control.joint_control import JointControl
from hasel_ros.hardware import plugins
from hasel_ros.hardware.backend import BackendError
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.model.charging import CannotMove, check_can_move
from hasel_ros.nodes import emergency_stop, plant_diagnostics, runner
from hasel_ros.nodes.joint_claim import JointClaim
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.nodes.plant_commands import CommandTopics, decode_voltages
from hasel_ros.nodes.plant_samples import SampleTopics, time_message
from hasel_ros.plant_loop import OutsideClock, PlantLoop, Sampler, SimulatedTime
from hasel_ros.safety import EMERGENCY_STOP, node_limits
from hasel_ros.sensing.electrode import electrode_of, SensingElectrode
from hasel_ros.sensing.probe import Probe, probe_problem
from hasel_ros.sensing.self_sensing import calibration_of, JointSensing, SelfSensing
from hasel_ros.settings import per_joint_values

SPECS = specs_from(PLANT)
"""The plant's parameters (hasel_ros.config.node_settings.PLANT)."""

ACTUATOR_NAMES = frozenset(PER_JOINT['plant'])
"""Parameters of one simulated actuator (each joint's own, with joints)."""

SENSOR_NAMES = frozenset({'noise_stddev', 'quantization', 'seed'})
"""Parameters of the simulated stroke sensors (one per joint, seeds seed, seed + 1, ...)."""

MONITOR_NAMES = frozenset({'current_noise', 'current_offset', 'current_full_scale',
                           'current_bandwidth', 'seed'})
"""Parameters of the simulated current monitors (each joint's own)."""

SENSING_CHANGES = frozenset({*PLANT_SENSING_NAMES, 'series_resistance', 'current_limit',
                             'leakage_resistance', 'units_in_series', 'width', 'length',
                             'film_thickness', 'relative_permittivity'}) - {'current_noise',
                                                                           'current_offset'}
"""Parameters whose change rebuilds self-sensing (the charge is unknown until the next rest)."""

RESETTING = {'width', 'length', 'units_in_series'}
"""Parameters whose change moves the stroke's zero: the actuator is reset."""

LIMITS = {'voltage_limit', 'max_voltage', 'command_timeout', 'slew_rate'}
"""Parameters whose change disarms a hardware backend."""

CONTROL_CHANGES = ('control_mode', 'feedback', *PLANT_CONTROL_NAMES)
"""Parameters (besides each joint's own) that change only at 0 V: they rebuild the controllers."""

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

COMMAND_STALL = 1.0
"""Real seconds that a batch waits for a late command before it lets the watchdog trip."""

OUTSIDE_CLOCK = OutsideClock(most=1.0)
"""Following another node's /clock: a step of it up to 1 s is sampled period by period, a
longer one (a jump) is one sample at its end, the model advanced over the gap."""

CLOCK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
"""The plant's subscription to an outside /clock: best effort takes reliable publishers too."""

AUTOSTART_DELAY = 1e-3
"""s after start-up that autostart configures and activates (once the executor spins)."""

FAULT_CHECK_PERIOD = 0.02
"""s between the executor's checks for a fault that the sampler found."""


class NodeLog:
    """
    PlantLoop's log on a node's logger; a throttled line at most once a second.

    rclpy keys its throttle by call site and refuses one site with and
    without it, hence two calls in each method.
    """

    def __init__(self, logger):
        """Write to ``logger`` (rclpy's)."""
        self._logger = logger

    def info(self, message, throttle=False):
        """Log ``message`` at INFO."""
        if throttle:
            self._logger.info(message, throttle_duration_sec=1.0)
        else:
            self._logger.info(message)

    def warning(self, message, throttle=False):
        """Log ``message`` at WARN."""
        if throttle:
            self._logger.warning(message, throttle_duration_sec=1.0)
        else:
            self._logger.warning(message)

    def error(self, message, throttle=False):
        """Log ``message`` at ERROR."""
        if throttle:
            self._logger.error(message, throttle_duration_sec=1.0)
        else:
            self._logger.error(message)


class PlantNode(LifecycleNode):
    """Peano-HASEL actuators (one per joint) behind the safety layer, as a managed node."""

    def __init__(self, **kwargs):
        """Declare parameters, check the joint's claim, create topics, service and timers."""
        super().__init__('plant', **kwargs)
        self._started = False           # no transition while it settles (see on_configure)
        self._params = NodeParameters(
            self, SPECS, self._on_parameters_changed, validate=self._validate,
            per_joint=PER_JOINT['plant'],
            defaults=lambda given: {'autostart': given.get('backend', 'simulated')
                                    == 'simulated'})
        values = self._params.values
        self.hardware = values['backend'] != 'simulated'
        self.several = bool(values['joints'])
        self.joints = values['joints'] or (values['joint_name'],)
        use_sim_time = self.get_parameter('use_sim_time').value
        _check_combination(values, self.hardware, use_sim_time)
        simulated = (SimulatedTime(BATCH_BUDGET, CATCH_UP, COMMAND_WAIT, COMMAND_STALL)
                     if values['simulated_time'] else None)
        self.loop = PlantLoop(
            self.joints, plant_limits(values), int(round(1e9 / values['sample_rate'])),
            NodeLog(self.get_logger()), hardware=self.hardware,
            simulated=simulated or (OUTSIDE_CLOCK if use_sim_time else None),
            stamp_origin_ns=0 if simulated else self.get_clock().now().nanoseconds,
            decode=functools.partial(decode_voltages, self.several))
        self.sampler = Sampler(self.loop, values['sampler_priority'])
        self._samples = SampleTopics(self, self._names())
        self._clock_publisher = (self.create_publisher(ClockMessage, '/clock', 10)
                                 if simulated else None)
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        self.claim = JointClaim(self, 'joint_states', self.joints, lambda: self._samples.published)
        taken = self.claim.check_before_start(stop.settled)
        if taken:
            raise ParameterError(f'{taken}: one plant per actuator; give this one another '
                                 'joint_name or namespace')
        clocks = _other_clocks(self) if simulated else []
        if clocks:
            self.claim.release()
            raise ParameterError(f'simulated_time: the plant would publish a second /clock '
                                 f'(published by {", ".join(clocks)}); to follow that clock, '
                                 'give use_sim_time: true without simulated_time')
        if self.loop.follows_clock:
            self.create_subscription(ClockMessage, '/clock', self._on_clock, CLOCK_QOS)
        self.commands = CommandTopics(self)
        self.create_service(Trigger, '~/reset', self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if simulated:
            self.create_timer(SIMULATED_TICK, self._on_simulated_tick, clock=steady)
        self.create_timer(FAULT_CHECK_PERIOD, self._on_fault_check, clock=steady)
        self._diagnostics = plant_diagnostics.create(self)
        self._started = True
        if values['autostart']:
            self._autostarted = False
            self._autostart_timer = self.create_timer(AUTOSTART_DELAY, self._autostart,
                                                      clock=steady)
        else:
            self.get_logger().info(
                f'{values["backend"]} backend on {values["device"] or "(no device)"}: '
                'unconfigured at 0 V; configure, then activate to arm')

    @property
    def active(self):
        """Whether the plant samples and may output a voltage (the active lifecycle state)."""
        return self.loop.active

    @property
    def values(self):
        """The parameters' validated values."""
        return self._params.values

    def _autostart(self):
        """Configure and activate once (autostart); StartupError, exit 1, if either fails."""
        self._autostart_timer.cancel()
        if self._autostarted:           # an event of the timer was queued already
            return
        self._autostarted = True
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS or (
                self.trigger_activate() != TransitionCallbackReturn.SUCCESS):
            raise runner.StartupError(f'the {self.values["backend"]} actuator did not start '
                                      '(autostart; see the log)')

    # lifecycle -------------------------------------------------------------

    def on_configure(self, state):
        """Create the backend, open and identify the device, check its limits; sample at 0 V."""
        if not self._started:
            self.get_logger().warn('configure refused: the plant is still starting')
            return TransitionCallbackReturn.FAILURE
        values = self.values
        try:
            backend = plugins.load(values['backend'])(dict(values))
            device = self.loop.configure(backend, values['max_voltage'])
        except Exception as error:  # rclpy would turn it into a silent ERROR
            self.get_logger().error(f'configure failed: {type(error).__name__}: {error}')
            return TransitionCallbackReturn.FAILURE
        own = (f"the device's own limit {device.max_voltage:g} V"
               if math.isfinite(device.max_voltage) else 'the device has no limit of its own')
        self.get_logger().info(f'configured {device.name}: up to {values["max_voltage"]:g} V '
                               f'(max_voltage; {own}); inactive: read at 0 V, disarmed')
        if not self.loop.simulated:
            self.sampler.start(self._samples.publish)
        return super().on_configure(state)

    def on_activate(self, state):
        """Arm the backend (it samples since configure); not hardware during an emergency stop."""
        try:
            with self.loop.lock:        # no sample between the new parts and the activation
                self.loop.control = joint_control(self.values)
                self.loop.sensing = joint_sensing(self.values)
                self.loop.activate()
        except (BackendError, ParameterError) as error:
            self.get_logger().error(f'activate failed, holding 0 V: {error}')
            return TransitionCallbackReturn.FAILURE
        result = super().on_activate(state)
        values = self.values
        self.get_logger().info(
            f'active: {"simulated" if self.loop.simulated else "real"} time at '
            f'{values["sample_rate"]:g} Hz, max {values["max_voltage"]:g} V, watchdog '
            f'{values["command_timeout"]:g} s')
        return result

    def on_deactivate(self, state):
        """0 V and disarm; the samples go on, read at 0 V."""
        self.loop.deactivate()
        self.get_logger().info('inactive: 0 V, disarmed; the samples go on, read at 0 V')
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Stop sampling, 0 V and close the device."""
        self.sampler.stop()
        self.loop.cleanup()
        return super().on_cleanup(state)

    def on_shutdown(self, state):
        """0 V, disarm and close, from any state."""
        self._disarm()
        self.loop.cleanup()
        return super().on_shutdown(state)

    def on_error(self, state):
        """Leave the device at 0 V and closed after a transition raised."""
        self._disarm()
        self.loop.cleanup()
        return TransitionCallbackReturn.SUCCESS

    def _disarm(self):
        self.sampler.stop()
        self.loop.deactivate()

    def _names(self):
        """Return the joints' names, in the order of joint_states."""
        return list(self.values['joints']) or [self.values['joint_name']]

    # parameters ----------------------------------------------------------

    def _validate(self, values):
        loop = getattr(self, 'loop', None)     # None while the parameters are declared
        check_values(values, loop.device if loop is not None else None)
        if loop is not None:
            changed = [name for name in values if _own_name(name) in CONTROL_CHANGES
                       and values[name] != self.values.get(name)]
            output = max(abs(guard.output) for guard in loop.guards)
            if changed and output > 0.0:
                raise ParameterError(f'{changed[0]} changes only at 0 V; the output is '
                                     f'{output:g} V')

    def _on_parameters_changed(self, names):
        names = set(names)
        values = self.values
        reset = []
        with self.loop.lock:
            self.loop.guards.set_limits(plant_limits(values))
            if 'joint_name' in names:
                self._samples.rename(self._names())
                self.claim.watch(self._names())
            if self.hardware and names & LIMITS and self.loop.active:
                self.loop.raise_fault(f'voltage limits changed '
                                      f'({", ".join(sorted(names & LIMITS))}): disarmed; '
                                      'activate to re-arm')
            backend = self.loop.backend
            if backend is not None and backend.live_parameters:
                reset = change_actuators(backend, values, names, self.joints)
            if self.loop.active and any(_own_name(name) in CONTROL_CHANGES for name in names):
                self.loop.control = joint_control(values)
            if self.loop.active and any(_own_name(name) in SENSING_CHANGES for name in names):
                self.loop.sensing = joint_sensing(values)
        self.get_logger().info('parameters changed: ' + ', '.join(sorted(names))
                               + (f' (reset: {", ".join(reset)})' if reset else ''))

    # emergency stop, service ----------------------------------------------------

    def _on_emergency_stop(self, stop):
        latched = EMERGENCY_STOP in self.loop.guards.holds
        self.loop.emergency_stop(stop)
        if stop and not latched:
            self.get_logger().error(
                f'emergency stop on {emergency_stop.TOPIC} (published by '
                f'{emergency_stop.senders(self)}): holding 0 V, refusing commands until it '
                'is released')
        elif not stop and latched:
            self.get_logger().warn('emergency stop released: commands are accepted again'
                                   + (' once activated' if self.hardware else ''))

    def _on_reset(self, _request, response):
        response.success, response.message = reset(self.loop)
        return response

    def _on_fault_check(self):
        if self.loop.take_fault():
            self.trigger_deactivate()

    # samples -----------------------------------------------------------------

    def _on_simulated_tick(self):
        """Simulate the next batch of samples; publish /clock at the time of the one after it."""
        values = self.values
        most = values['command_timeout'] * BATCH_TIMEOUT_SHARE * values['sample_rate']
        if self.sampler.run_batch(values['time_scale'], most, self._samples.publish,
                                  self.commands.commanded):
            self._clock_publisher.publish(ClockMessage(
                clock=time_message(self.loop.stamp_ns(self.loop.schedule.index + 1))))

    def _on_clock(self, message):
        """Take the samples that another node's /clock makes due (an outside clock)."""
        self.sampler.follow(Time.from_msg(message.clock).nanoseconds, self._samples.publish)

    # exit ------------------------------------------------------------------------

    def stop(self):
        """Stop sampling, bring the actuator to 0 V and publish that as one last sample."""
        self.sampler.stop()
        last = self.loop.last_sample()
        if last is not None:
            self._samples.publish(last)
        self._disarm()
        self.loop.cleanup()
        # Let the subscribers have the last, 0 V sample before the node goes.
        runner.deliver_last_message(self._samples.joint_states)
        self.get_logger().info('stopped at 0 V')

    def destroy_node(self):
        """Stop sampling, release the device (0 V, closed) and the joints' locks, then go."""
        self._disarm()
        self.loop.cleanup()
        self.claim.release()
        super().destroy_node()


def joint_control(values):
    """
    Return the JointControl of the plant's parameter ``values`` (control_mode strain), else None.

    Its model is the actuators' parameters as they are now: a later change
    of them reaches the simulated actuator (a disturbance), and the
    controllers when they are built again (activation, or a change of
    CONTROL_CHANGES).
    """
    if values['control_mode'] != 'strain':
        return None
    per_joint = per_joint_values(values)
    settings = [dict({name: own[name] for name in PLANT_CONTROL_NAMES},
                     max_voltage=values['max_voltage']) for own in per_joint]
    try:
        return JointControl([PouchStack.from_mapping(own) for own in per_joint], settings,
                            values['command_timeout'], 1.0 / values['sample_rate'])
    except ValueError as error:
        raise ParameterError(str(error)) from None


def joint_sensing(values):
    """
    Return the JointSensing of the plant's parameter ``values``, or None if no joint charges.

    A joint is self-sensed if its model charges (series_resistance or
    current_limit): its current is measurable.  ParameterError for
    ``feedback: capacitance`` on a joint that is not.
    """
    sensings, feedback = [], []
    for own in per_joint_values(values):
        stack = PouchStack.from_mapping(own)
        wanted = own['feedback'] == 'capacitance'
        if not stack.pouch.charging:
            if wanted:
                raise ParameterError(f'joint {own["joint_name"]!r}: feedback: capacitance '
                                     'needs self-sensing, which needs series_resistance or '
                                     'current_limit > 0 (doc/self_sensing.md)')
            sensings.append(None)
        else:
            sensings.append(SelfSensing(stack, 1.0 / values['sample_rate'], calibration_of(own),
                                        own['current_full_scale'] or math.inf,
                                        own['sensing_tolerance'], joint_probe(own),
                                        own['current_bandwidth'], electrode_of(own)))
        feedback.append(wanted)
    return JointSensing(sensings, feedback) if any(sensings) else None


def joint_probe(own):
    """Return the Probe of a joint's parameter values ``own``, or None (amplitude 0)."""
    if not own['sensing_probe_amplitude']:
        return None
    return Probe(own['sensing_probe_amplitude'], own['sensing_probe_frequency'],
                 own['sensing_probe_window'])


def reset(loop):
    """Put the actuators of ``loop`` (a PlantLoop) back at rest; return (success, message)."""
    with loop.lock:
        backend = loop.backend
        if backend is None or not backend.can_reset:
            return False, ('only a simulated actuator can be reset' if backend
                           else 'not configured')
        backend.reset()
        return True, (f'{"actuators" if len(loop.joints) > 1 else "actuator"} at rest at '
                      f't = {loop.time:.6f} s')


def electrode_problem(own, backend):
    """Return why a joint's separate sensing electrode pair is refused ('' if it is good)."""
    if backend != 'simulated':
        return ('sensing_electrode: separate needs the simulated backend (a device has no '
                'sensing pair output)')
    if not own['sensing_probe_amplitude']:
        return ('sensing_electrode: separate needs sensing_probe_amplitude > 0: nothing else '
                'drives it')
    try:
        SensingElectrode(own['sensing_electrode_share'],
                         own['sensing_electrode_resistance']).resistance_of(
                             PouchStack.from_mapping(own).pouch)
    except ValueError as error:
        return str(error)
    return ''


def plant_limits(values):
    """Return the GuardLimits of the plant's parameter ``values``; ParameterError if unsafe."""
    try:
        return node_limits(values, values['sample_rate'], 'sample periods')
    except ValueError as error:
        raise ParameterError(str(error))


def check_values(values, device=None):
    """
    Raise ParameterError unless every joint's actuator, its probe and the limits are good.

    An actuator that the model's extensions hold still at max_voltage is
    refused, and a probe above a tenth of max_voltage, above a quarter of
    the sample rate or with fewer than 2 periods per analysis window.
    """
    for own in per_joint_values(values):
        try:
            stack = PouchStack.from_mapping(own)
            try:
                check_can_move(stack.model_pouch, values['max_voltage'])
            except CannotMove as error:
                raise ParameterError(f'{error} (at max_voltage)') from None
            problem = probe_problem(own['sensing_probe_amplitude'],
                                    own['sensing_probe_frequency'],
                                    own['sensing_probe_window'], values['max_voltage'],
                                    1.0 / values['sample_rate'])
            if not problem and own['sensing_probe_amplitude'] and not stack.pouch.charging:
                problem = ('sensing_probe_amplitude needs self-sensing, which needs '
                           'series_resistance or current_limit > 0')
            if not problem and own['sensing_electrode'] == 'separate':
                problem = electrode_problem(own, values['backend'])
            if problem:
                raise ParameterError(f'{problem} (doc/self_sensing.md)')
        except ParameterError as error:
            raise ParameterError(f'joint {own["joint_name"]!r}: {error}'
                                 if values['joints'] else str(error))
    plant_limits(values)
    if device is not None and values['max_voltage'] > device.max_voltage:
        raise ParameterError(f'max_voltage {values["max_voltage"]:g} V is above the '
                             f"device's limit of {device.max_voltage:g} V")


def change_actuators(backend, values, names, joints):
    """
    Give a ``backend`` with live_parameters the changed ``names`` of ``values``.

    Return the joints whose actuator was reset (a change that moves the
    stroke's zero: RESETTING).
    """
    if names & SENSOR_NAMES:
        backend.sensors = plugins.simulated_sensors(values, len(joints))
    if {_own_name(name) for name in names} & MONITOR_NAMES:
        backend.monitors = plugins.simulated_monitors(values)
    per_joint = per_joint_values(values)
    reset = []
    for index, own in changed_per_joint(names, joints, bool(values['joints'])).items():
        stack = PouchStack.from_mapping(per_joint[index])
        if own & RESETTING:
            backend.set_units_in_series(index, stack.units_in_series)
            reset.append(joints[index])
        backend.set_actuator(stack.pouch, reset=bool(own & RESETTING), index=index)
    return reset


def changed_per_joint(names, joints, several):
    """Return {joint index: the actuator parameters of that joint among ``names``}."""
    changed = {}
    for name in names:
        joint, own = split_joint_parameter(name) or (None, name)
        if several and joint in joints:
            changed.setdefault(joints.index(joint), set()).add(own)
        elif not several and own in ACTUATOR_NAMES:
            changed.setdefault(0, set()).add(own)
    return changed


def _check_combination(values, hardware, use_sim_time):
    """Raise ParameterError for settings that do not go together."""
    if values['joints'] and hardware:
        raise ParameterError(f'joints needs the simulated backend, not {values["backend"]!r}: '
                             'a hardware backend drives one amplifier channel; run one plant '
                             'per channel')
    for name, wanted in (('simulated_time', values['simulated_time']),
                         ('use_sim_time', use_sim_time)):
        if hardware and wanted:
            raise ParameterError(f'{name} needs the simulated backend, not '
                                 f'{values["backend"]!r}: a real actuator runs in real time')


def _other_clocks(node):
    """Return the nodes besides the plant ``node`` that publish /clock, by name."""
    return sorted(f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                  for info in node.get_publishers_info_by_topic('/clock')
                  if (info.node_name, info.node_namespace)
                  != (node.get_name(), node.get_namespace()))


def _own_name(name):
    """Return the parameter ``name`` without its joint (``<joint>.<name>``)."""
    joint_parameter = split_joint_parameter(name)
    return joint_parameter[1] if joint_parameter else name


def main(args=None):
    """Entry point of the plant executable."""
    return runner.run([PlantNode], args=args)
