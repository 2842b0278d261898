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

A managed (lifecycle) node, as ROS drivers are: configure makes, opens and
identifies the backend (``backend``: simulated, serial or a plug-in of the
``hasel_ros.backends`` entry points; its class says whether it is hardware,
and declares its own parameters, the node's ``<backend>.<name>``), activate
arms it, deactivate and cleanup return it to 0 V.  joint_states, amplifier_monitor,
electrical_states and /clock flow while it is configured: inactive (also
after a fault) the backend is only read, at 0 V and disarmed, at the same
rate, as ros2_control reads a hardware component's states while it is
inactive.  A failed configure or activate is one ERROR line with the
cause.  With ``autostart`` (default: false for a hardware backend, true for
others) the node configures and activates itself once the executor
spins it, as nav2's lifecycle manager would, and a failure ends the
process with status 1; otherwise it waits, unconfigured at 0 V, for the
transitions.

The path of a voltage to the amplifier is hasel_ros.plant_loop's PlantLoop,
without ROS; this node hosts it: parameters, topics, services, lifecycle
transitions and diagnostics (hasel_ros.nodes.plant_diagnostics).  The
parameters are checked as a whole into typed settings once per start and
per accepted change (hasel_ros.config.plant_settings.PlantSettings), which
the node hands to the loop, the backend, the guards and the sensing.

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
outside the executor so that callbacks do not delay it (hasel_ros.hardware.timing);
with ``loop_process: true`` the loop runs in a process of its own, out of the
executor's interpreter (hasel_ros.nodes.plant_host, doc/realtime.md).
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
    backend_section,
    PER_JOINT,
    PLANT,
    PLANT_CONTROL_NAMES,
    PLANT_SENSING_NAMES,
)
from hasel_ros.config.plant_settings import joint_control, joint_sensing, PlantSettings
from hasel_ros.hardware import plugins
from hasel_ros.hardware.backend import BackendError
from hasel_ros.loop_changes import change_actuators, own_name, reset
from hasel_ros.model import terms
from hasel_ros.model.actuator import ParameterError
from hasel_ros.nodes import emergency_stop, plant_diagnostics, runner
from hasel_ros.nodes.joint_claim import JointClaim
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.nodes.plant_commands import CommandTopics, decode_voltages
from hasel_ros.nodes.plant_host import ChildLoop, DRAIN_PERIOD
from hasel_ros.nodes.plant_samples import SampleTopics, time_message
from hasel_ros.plant_loop import OutsideClock, PlantLoop, SimulatedTime
from hasel_ros.safety import EMERGENCY_STOP
from hasel_ros.sampler import Sampler

SPECS = specs_from(PLANT)
"""The plant's parameters (hasel_ros.config.node_settings.PLANT)."""

SENSING_CHANGES = frozenset({*PLANT_SENSING_NAMES, *terms.sensing_names(),
                             'units_in_series'}) - {'current_noise', 'current_offset'}
"""
Parameters whose change rebuilds self-sensing (the charge is unknown until the next
rest): the sensing settings and the model terms marked so (hasel_ros.model.terms).
"""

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
        self.backend_class = None       # the Backend class of ``backend`` (see _backend_section)
        self._params = NodeParameters(
            self, SPECS, self._on_parameters_changed, validate=self._validate,
            per_joint=PER_JOINT['plant'], sections=self._backend_section,
            defaults=lambda given: {'autostart': not self.backend_class.hardware},
            build=lambda values: PlantSettings.of(values, self.backend_class))
        values = self._params.values
        self.hardware = self.backend_class.hardware
        self.several = bool(values['joints'])
        self.joints = values['joints'] or (values['joint_name'],)
        use_sim_time = self.get_parameter('use_sim_time').value
        _check_combination(values, self.hardware, use_sim_time)
        simulated = (SimulatedTime(BATCH_BUDGET, CATCH_UP, COMMAND_WAIT, COMMAND_STALL)
                     if values['simulated_time'] else None)
        self.loop, self.sampler = _create_loop(self, simulated, use_sim_time)
        self._samples = SampleTopics(self, self._names())
        self._clock_publisher = (self.create_publisher(ClockMessage, '/clock', 10)
                                 if simulated else None)
        stop = emergency_stop.Listener(self, self._on_emergency_stop)
        self.claim = JointClaim(self, 'joint_states', self.joints, lambda: self._samples.published)
        taken = self.claim.check_before_start(stop.settled)
        if taken:
            raise ParameterError(f'{taken}: one plant per actuator; give this one another '
                                 'joint_name or namespace')
        if simulated:
            _refuse_a_second_clock(self)
        if self.loop.follows_clock:
            self.create_subscription(ClockMessage, '/clock', self._on_clock, CLOCK_QOS)
        self.commands = CommandTopics(self)
        self.create_service(Trigger, '~/reset', self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if simulated:
            self.create_timer(SIMULATED_TICK, self._on_simulated_tick, clock=steady)
        self.create_timer(FAULT_CHECK_PERIOD, self._on_fault_check, clock=steady)
        if values['loop_process']:
            self.create_timer(DRAIN_PERIOD, self.sampler.drain, clock=steady)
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

    @property
    def settings(self):
        """The typed settings of the values (PlantSettings), built once per accepted change."""
        return self._params.settings

    def _backend_section(self, given):
        self.backend_class, specs = backend_of(given)
        return specs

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
        values, settings = self.values, self.settings
        try:
            device = self.loop.configure(settings.create_backend(), settings.max_voltage)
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
                self.loop.control = joint_control(self.settings)
                self.loop.sensing = joint_sensing(self.settings)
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
        if loop is not None:
            check_change(loop, self.values, values)

    def _on_parameters_changed(self, names):
        names = set(names)
        settings = self.settings
        reset = []
        with self.loop.lock:
            self.loop.set_limits(settings.limits)
            if 'joint_name' in names:
                self._samples.rename(self._names())
                self.claim.watch(self._names())
            if self.hardware and names & LIMITS and self.loop.active:
                self.loop.raise_fault(f'voltage limits changed '
                                      f'({", ".join(sorted(names & LIMITS))}): disarmed; '
                                      'activate to re-arm')
            reset = self.loop.call(change_actuators, settings, names, self.joints)
            if self.loop.active and any(own_name(name) in CONTROL_CHANGES for name in names):
                self.loop.control = joint_control(settings)
            if self.loop.active and any(own_name(name) in SENSING_CHANGES for name in names):
                self.loop.sensing = joint_sensing(settings)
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
        response.success, response.message = self.loop.call(reset)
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
                                  self.commands.commanded, self._samples.publish_span):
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


def backend_of(given):
    """
    Return (the Backend class, the Specs of its own parameters) of the plant's values ``given``.

    ParameterError if no backend has the name of ``backend`` (plugins.load).
    """
    name = given.get('backend', PLANT['backend'].default)
    try:
        backend = plugins.load(name)
    except plugins.PluginError as error:
        raise ParameterError(f'backend: {error}') from None
    return backend, specs_from(backend_section(name, backend.parameters))


def check_change(loop, old, new):
    """
    Raise ParameterError unless a PlantLoop ``loop`` can take the parameter values ``new``.

    ``old`` are the values now.  max_voltage must stay within the device's
    limit; CONTROL_CHANGES change only at 0 V.
    """
    if loop.device is not None and new['max_voltage'] > loop.device.max_voltage:
        raise ParameterError(f'max_voltage {new["max_voltage"]:g} V is above the '
                             f"device's limit of {loop.device.max_voltage:g} V")
    changed = [name for name in new
               if own_name(name) in CONTROL_CHANGES and new[name] != old.get(name)]
    output = max(abs(guard.output) for guard in loop.guards)
    if changed and output > 0.0:
        raise ParameterError(f'{changed[0]} changes only at 0 V; the output is {output:g} V')


def _create_loop(node, simulated, use_sim_time):
    """Return the plant ``node``'s loop and sampler: in this process, or in a child (ChildLoop)."""
    values, settings = node.values, node.settings
    period_ns = int(round(1e9 / values['sample_rate']))
    log, decode = NodeLog(node.get_logger()), functools.partial(decode_voltages, node.several)
    slice_ns = int(round(values['sampler_slice'] * 1e9))
    if values['loop_process']:
        loop = ChildLoop(node.joints, settings.limits, values['voltage_limit'], period_ns, log,
                         hardware=node.hardware,
                         stamp_origin_ns=node.get_clock().now().nanoseconds, decode=decode,
                         priority=values['sampler_priority'], slice_ns=slice_ns)
        return loop, loop.sampler
    loop = PlantLoop(node.joints, settings.limits, period_ns, log, hardware=node.hardware,
                     simulated=simulated or (OUTSIDE_CLOCK if use_sim_time else None),
                     stamp_origin_ns=0 if simulated else node.get_clock().now().nanoseconds,
                     decode=decode)
    return loop, Sampler(loop, values['sampler_priority'], slice_ns)


def _check_combination(values, hardware, use_sim_time):
    """Raise ParameterError for settings that do not go together."""
    if values['loop_process'] and (values['simulated_time'] or use_sim_time):
        raise ParameterError(f'loop_process: true samples on the steady clock; with '
                             f'{"simulated_time" if values["simulated_time"] else "use_sim_time"}'
                             ' give loop_process: false (the loop then runs in this process)')
    if values['joints'] and hardware:
        raise ParameterError(f'joints needs the simulated backend, not {values["backend"]!r}: '
                             'a hardware backend drives one amplifier channel; run one plant '
                             'per channel')
    for name, wanted in (('simulated_time', values['simulated_time']),
                         ('use_sim_time', use_sim_time)):
        if hardware and wanted:
            raise ParameterError(f'{name} needs the simulated backend, not '
                                 f'{values["backend"]!r}: a real actuator runs in real time')


def _refuse_a_second_clock(node):
    """Raise ParameterError (the joints' claim released) if another node publishes /clock."""
    clocks = _other_clocks(node)
    if clocks:
        node.claim.release()
        raise ParameterError(f'simulated_time: the plant would publish a second /clock '
                             f'(published by {", ".join(clocks)}); to follow that clock, '
                             'give use_sim_time: true without simulated_time')


def _other_clocks(node):
    """Return the nodes besides the plant ``node`` that publish /clock, by name."""
    return sorted(f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                  for info in node.get_publishers_info_by_topic('/clock')
                  if (info.node_name, info.node_namespace)
                  != (node.get_name(), node.get_namespace()))


def main(args=None):
    """Entry point of the plant executable."""
    return runner.run([PlantNode], args=args)
