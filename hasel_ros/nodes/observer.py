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
observer: strain, regime, rise and fall times of an actuator, cycle by cycle.

Subscribes ``joint_states`` (the entry named ``joint_name``: stroke in
position, applied voltage in effort, sample time in header.stamp) and feeds
every sample to hasel_ros.analysis.cycle_analysis.CycleAnalyzer, the same analysis that
``analyze`` runs on a recording.  Publishes ``strain`` (std_msgs/Float64) per
analysed sample, ``rise_time`` and ``fall_time`` (std_msgs/Float64, s) once
per completed transition, ``regime`` (std_msgs/String, latched: inertial,
viscous or unknown) when it changes, and REP 107 ``/diagnostics`` at 1 Hz:
the cycles and their statistics beside the model's predictions, the regime
from the response against the regime from the parameters, and the input.
``~/reset`` (std_srvs/Trigger) forgets every cycle.  ``~/identify``
(std_srvs/Trigger) fits the model to the last ``statistics_cycles`` cycles
(hasel_ros.analysis.identification) in a worker thread: it answers at once that the
fit started, and the result is the diagnostics' 'identification' part (and,
for a good fit, the parameter file ``identify_output``).

With ``joints`` (doc/multi.md) it analyses each of those joints with its own
parameters (``<joint>.<name>``): ``<joint>/rise_time``, ``<joint>/fall_time``
and ``<joint>/regime`` per joint, ``strains`` (std_msgs/Float64MultiArray, the
latest strain of every joint, NaN before the first, in the order of
``joints``) per joint_states message, diagnostics parts per joint; no
~/identify (fit a recording with the identify executable).
"""

from array import array
from collections import deque
from dataclasses import dataclass
from functools import lru_cache
import math
import threading
import time
from types import MappingProxyType

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger

from hasel_ros.analysis import identification
from hasel_ros.analysis.cycle_analysis import (
    AnalysisError,
    AnalysisSettings,
    CycleAnalyzer,
    filter_window_samples,
)
from hasel_ros.analysis.recording import joint_arrays, JointIndex
from hasel_ros.config import paramfile
from hasel_ros.config.node_settings import OBSERVER, PER_JOINT
from hasel_ros.model import charging, prediction
from hasel_ros.model.actuator import ParameterError, PouchStack
from hasel_ros.nodes import diagnostics, runner
from hasel_ros.nodes.observer_sensing import create_publishers, SensedJoint
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.sensing.self_sensing import calibration_of
from hasel_ros.settings import per_joint_values

MAX_OTHER_JOINTS = 20
"""Names of other joints kept to report a joint_name that does not match."""

SPECS = specs_from(OBSERVER)
"""The observer's parameters (hasel_ros.config.node_settings.OBSERVER)."""

IDENTIFY_SAMPLES = 120_000
"""Recent samples kept for ~/identify (2 min at 1 kHz, about 16 MB)."""

REGIME_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class ObservedJoint:
    """One joint's settings as the observer's parts take them, built once per accepted change."""

    stack: PouchStack
    """The joint's actuator (hasel_ros.model.actuator)."""

    analysis: AnalysisSettings
    """Its cycle analysis' settings."""

    calibration: object
    """hasel_ros.sensing.self_sensing.Calibration of its capacitance (self_sensing)."""

    values: MappingProxyType
    """The joint's parameter values (read-only): its flags, timeouts and identify_output."""

    @property
    def name(self):
        """The joint's name in joint_states."""
        return self.values['joint_name']


def observed_joints(values):
    """Return each joint's ObservedJoint of the node's ``values``; ParameterError if one is bad."""
    if not values['stroke_sensor'] and not values['self_sensing']:
        raise ParameterError('stroke_sensor: false needs self_sensing: true (the strain is '
                             "then the capacitance's)")
    joints = []
    for own in per_joint_values(values):
        try:
            stack = PouchStack.from_mapping(own)
            joint = ObservedJoint(stack, AnalysisSettings(
                voltage_threshold=own['voltage_threshold'] or None,
                filter_samples=filter_window_samples(own['filter_window'],
                                                     1.0 / own['expected_rate']),
                statistics_window=own['statistics_cycles']), calibration_of(own),
                MappingProxyType(dict(own)))
            make_analyzer(joint)
        except (AnalysisError, ParameterError) as error:
            raise ParameterError(_joint(values, own) + str(error)) from None
        if values['self_sensing'] and not stack.pouch.charging:
            raise ParameterError(f'{_joint(values, own)}self_sensing needs series_resistance '
                                 'or current_limit > 0: the current into an ideal source '
                                 'is not measurable (doc/self_sensing.md)')
        joints.append(joint)
    return tuple(joints)


def make_analyzer(joint):
    """Return a new CycleAnalyzer of an ObservedJoint (AnalysisError if it cannot analyse)."""
    return CycleAnalyzer(joint.stack.model_pouch, joint.analysis,
                         rest_length=joint.stack.rest_length)


def _joint(values, own):
    return f'joint {own["joint_name"]!r}: ' if values['joints'] else ''


class JointObserver:
    """One joint's analysis, its topics, log lines and diagnostics parts."""

    def __init__(self, node, joint):
        """Analyse with the joint's settings ``joint`` (ObservedJoint); publish on ``node``."""
        values = joint.values
        self._logger = node.get_logger()
        self.regime = None
        self.last_input = None          # time.monotonic() of the latest sample
        self.stopped = False            # input_timeout passed without a sample
        self.other_joints = set()       # in joint_states without this joint
        self.summarized = 0             # cycles covered by the last INFO summary
        several = bool(values['joints'])
        prefix = f'{values["joint_name"]}/' if several else ''
        self.strain_publisher = (None if several
                                 else node.create_publisher(Float64, 'strain', 100))
        self.rise_publisher = node.create_publisher(Float64, prefix + 'rise_time', 10)
        self.fall_publisher = node.create_publisher(Float64, prefix + 'fall_time', 10)
        self.regime_publisher = node.create_publisher(String, prefix + 'regime', REGIME_QOS)
        self._sensing_publishers = (create_publishers(node, prefix) if values['self_sensing']
                                    else None)
        self.sensing = None
        """SensedJoint with self_sensing, else None."""
        self.restart(joint)

    @property
    def name(self):
        """The joint's name in joint_states."""
        return self.values['joint_name']

    def restart(self, joint):
        """Analyse from now on with the joint's settings ``joint``: a new CycleAnalyzer."""
        self.values = joint.values
        self.analyzer = make_analyzer(joint)
        if joint.values['self_sensing']:
            own = self.analyzer if not joint.values['stroke_sensor'] else make_analyzer(joint)
            self.sensing = SensedJoint(joint, own, self._sensing_publishers, self._logger)
        # The model's regime for the diagnostics, now: its first prediction imports
        # scipy (0.4 s), which in a callback would stall the nodes of the executor.
        _prediction(self.analyzer.actuator, None)
        self.publish_regime()

    def reset(self):
        """Forget every cycle (and with self-sensing its baselines)."""
        self.analyzer.reset()
        if self.sensing is not None:
            self.sensing.reset()
        self.publish_regime()

    def publish_regime(self):
        """Publish the measured regime if it changed."""
        regime = self.analyzer.regime
        if regime != self.regime:
            self.regime = regime
            self.regime_publisher.publish(String(data=regime))

    def missed(self, names):
        """Note a joint_states message without this joint (``names``: the joints it had)."""
        if len(self.other_joints) < MAX_OTHER_JOINTS:
            self.other_joints.update(names)

    def feed(self, sample):
        """Analyse one (time s, voltage V, stroke m); return the latest strain (NaN: none yet)."""
        self.last_input = time.monotonic()
        if self.stopped:
            self.stopped = False
            self._logger.info(f'joint_states of {self.name!r} resumed')
        if self.sensing is not None:
            self._sensed(self.sensing.voltage(sample[0], sample[1]))
            if not self.values['stroke_sensor']:
                latest = self.analyzer.strain
                return math.nan if latest is None else latest[1]
        return self._analyze(sample)

    def feed_capacitance(self, stamp, capacitance):
        """Take electrical_states' capacitance (F, NaN: none) at ``stamp`` (s)."""
        self._sensed(self.sensing.capacitance(stamp, capacitance))

    def _sensed(self, paired):
        """Without a stroke sensor, a paired sample's (strain, Events) are the observer's."""
        if paired is None or self.values['stroke_sensor']:
            return
        strain, events = paired
        if strain is not None and self.strain_publisher:
            self.strain_publisher.publish(Float64(data=strain))
        for event in events:
            self._on_event(event)
        if events:
            self.publish_regime()

    def _analyze(self, sample):
        """Analyse a stroke sample; publish strain, times and regime; the latest strain."""
        analyzer = self.analyzer
        before = analyzer.strain
        events = analyzer.feed(*sample)
        for event in events:
            self._on_event(event)
        latest = analyzer.strain
        if latest is not None and latest is not before and self.strain_publisher:
            self.strain_publisher.publish(Float64(data=latest[1]))
        if events:                      # the regime changes only with a measurement
            self.publish_regime()
        return math.nan if latest is None else latest[1]

    @property
    def _label(self):
        return f'{self.name}: ' if self.values['joints'] else ''

    def _on_event(self, event):
        cycle = event.cycle
        if event.kind == 'rise' and cycle.t_rise is not None:
            self.rise_publisher.publish(Float64(data=cycle.t_rise))
        elif event.kind == 'fall' and cycle.t_fall is not None:
            self.fall_publisher.publish(Float64(data=cycle.t_fall))
        elif event.kind == 'cycle':
            self._logger.debug(
                f'{self._label}cycle {cycle.index}: {cycle.status}, e_eq '
                f'{_text(cycle.e_eq, 1e2, "%")}, t_R {_text(cycle.t_rise, 1e3, "ms")}, '
                f't_F {_text(cycle.t_fall, 1e3, "ms")}, {cycle.regime or "regime unknown"}')
            self._log_summary()

    def _log_summary(self):
        """Log the statistics once every ``statistics_cycles`` cycles (INFO)."""
        count = len(self.analyzer.cycles)
        if count - self.summarized < self.values['statistics_cycles']:
            return
        self.summarized = count
        statistics = self.analyzer.statistics()
        parts = [f'{statistics["cycles"]} cycles to {count}']
        for key, label, scale, unit in (('e_eq', 'e_eq', 1e2, '%'), ('t_rise', 't_R', 1e3, 'ms'),
                                        ('t_fall', 't_F', 1e3, 'ms')):
            entry = statistics[key]
            if entry['count']:
                spread = '' if entry['std'] is None else f' +- {entry["std"] * scale:.3g}'
                parts.append(f'{label} {entry["mean"] * scale:.4g}{spread} {unit}')
        self._logger.info(self._label + ', '.join(parts) + f', {self.analyzer.regime}')

    # diagnostics ---------------------------------------------------------------

    def cycles_status(self, status):
        """Fill in the part 'cycles': the latest cycle, the statistics, the model's times."""
        health = self.analyzer.health()
        status.summary({'OK': diagnostics.OK, 'WARN': diagnostics.WARN,
                        'ERROR': diagnostics.ERROR}[health.level], health.message)
        status.values.update(health.values)
        statistics = self.analyzer.statistics()
        for key, unit in (('t_rise', 's'), ('t_fall', 's'), ('e_eq', ''), ('eta_mu', 'Pa s')):
            summary = statistics[key]
            suffix = f' ({unit})' if unit else ''
            status.add(f'{key} mean{suffix}', diagnostics.or_na(summary['mean']))
            status.add(f'{key} std{suffix}', diagnostics.or_na(summary['std']))
        status.add('statistics over cycles', statistics['cycles'])
        cycles = self.analyzer.cycles
        if not (cycles and cycles[-1].voltage):
            return
        latest = cycles[-1]
        model, refusal = _prediction(self.analyzer.actuator, abs(latest.voltage),
                                     self.analyzer.rest_length)
        if refusal is not None:
            status.merge_summary(diagnostics.WARN, f'no model prediction at '
                                 f'{abs(latest.voltage):.4g} V: {refusal}')
            return
        if model.source == 'sensor chain':
            status.add('model seen through', 'the measurement chain (sensor_window, '
                       'sensor_time_constant, sensor_delay, stroke_offset): t_rise, t_fall '
                       'and e_eq as the stroke sensor reports them')
        for key, measured, predicted in (('t_rise', latest.t_rise, model.t_rise),
                                         ('t_fall', latest.t_fall, model.t_fall)):
            status.add(f'model {key} (s)', diagnostics.or_na(predicted))
            if measured is not None and predicted:
                status.add(f'{key} deviation from model', f'{measured / predicted - 1.0:+.3f}')

    def sensing_status(self, status):
        """Fill in the part 'self-sensing': the capacitance's strain and cycles, contacts."""
        self.sensing.status(status, self.analyzer.cycles if self.values['stroke_sensor']
                            else ())

    def regime_status(self, status):
        """Fill in the part 'regime': from the response against from the parameters."""
        actuator = self.analyzer.actuator
        model, refusal = _prediction(actuator, None)
        measured = self.analyzer.regime
        status.add('from the response', measured)
        status.add('tau_v / tau_i', actuator.tau_ratio)
        if refusal is not None:
            status.summary(diagnostics.WARN, f'no model prediction: {refusal}')
            status.add('phi', actuator.phi())
            return
        status.add('from the parameters', model.regime)
        status.add('boundary tau_v / tau_i', diagnostics.or_na(model.regime_boundary))
        status.add('phi', model.phi)
        if measured == 'unknown' or model.regime == 'unknown':
            status.summary(diagnostics.OK, f'{measured} (no evidence yet)')
        elif measured != model.regime:
            status.summary(diagnostics.WARN, f'the response looks {measured}, the parameters '
                                             f'say {model.regime}')
        else:
            status.summary(diagnostics.OK, measured)

    def input_status(self, status):
        """Fill in the part 'input': dropped samples, a missing joint, input_timeout."""
        counts = self.analyzer.counts
        for key, value in counts.items():
            status.add(key.replace('_', ' '), value)
        if self.last_input is None:
            if self.other_joints:
                status.summary(diagnostics.ERROR, f'joint_states without joint {self.name!r} '
                               f'(seen: {", ".join(sorted(self.other_joints))})')
            else:
                status.summary(diagnostics.OK, 'waiting for joint_states')
            return
        age = time.monotonic() - self.last_input
        status.add('seconds since the last sample (s)', age)
        stopped = age > self.values['input_timeout']
        if stopped and not self.stopped:
            self.stopped = True
            self._logger.warn(f'joint_states of {self.name!r} stopped: none for {age:.1f} s')
        # Without a stroke sensor a sample without a capacitance (at 0 V) is expected.
        dropped = (counts['nan'] if self.values['stroke_sensor'] else 0) + counts['duplicate'] \
            + counts['out_of_order']
        if stopped:
            status.summary(diagnostics.ERROR, f'no joint_states for {age:.1f} s')
        elif dropped or counts['lost'] or counts['gaps']:
            status.summary(diagnostics.WARN, f'{dropped} samples dropped, {counts["lost"]} '
                                             f'lost, {counts["gaps"]} gaps')
        else:
            status.summary(diagnostics.OK, 'receiving')


class Identification:
    """~/identify: the recent samples, and the fit of the latest cycles in a worker thread."""

    def __init__(self, logger):
        """Keep no sample yet; log the results to ``logger``."""
        self.samples = deque(maxlen=IDENTIFY_SAMPLES)    # (time s, voltage V, stroke m)
        self._logger = logger
        self._lock = threading.Lock()
        self._state = ('not run', None)                 # (state, result or message)

    def start(self, cycles, joint):
        """
        Fit the last ``statistics_cycles`` of ``cycles`` in a worker thread.

        ``joint`` is the observed joint's ObservedJoint, which the worker keeps.
        Return (started, the message for the caller).
        """
        values = joint.values
        with self._lock:
            if self._state[0] == 'running':
                return False, 'an identification is already running'
        cycles = [c for c in cycles if self.samples and c.t_on > self.samples[0][0]]
        cycles = cycles[-values['statistics_cycles']:]
        if not cycles:
            return False, 'no completed cycle among the recent samples to fit yet'
        samples = np.array(self.samples)
        first = max(int(np.searchsorted(samples[:, 0], cycles[0].t_on)) - 1, 0)
        samples = samples[first:]
        with self._lock:
            self._state = ('running', f'{len(cycles)} cycles, {len(samples)} samples')
        threading.Thread(target=self._identify, args=(samples, joint),
                         name='observer.identify', daemon=True).start()
        return True, (f'identification started on {len(cycles)} cycles ({len(samples)} '
                      'samples); the result follows in the diagnostics (identification)')

    def _identify(self, samples, joint):
        """Fit and record the result (the worker thread); write identify_output if good."""
        stack, values = joint.stack, joint.values
        try:
            result = identification.identify(
                stack.pouch, samples[:, 0], samples[:, 1], samples[:, 2],
                units_in_series=stack.units_in_series, rest_length=stack.measured_rest_length)
            outcome = ('done', result)
            fitted = ', '.join(f'{k} {v:.6g}' for k, v in result.fitted.items())
            if result.poor:
                self._logger.warn(f'identification: poor fit ({fitted}): the model '
                                  'cannot follow the ' + ', '.join(result.misfit_phases))
            else:
                self._logger.info(f'identification: {fitted}, rms residual '
                                  f'{result.rms_residual * 1e2:.3g} % of the stroke range')
            path = values['identify_output']
            if path and not result.poor:
                given = {name: values[name] for name in (*stack.pouch.as_dict(), 'joint_name',
                                                         'units_in_series', 'rest_length')}
                paramfile.write_parameters(
                    path, identification.fitted_parameters(given, result),
                    comment=f'Fitted by the observer ~/identify: {fitted}')
        except (identification.IdentificationError, OSError) as error:
            outcome = ('failed', str(error))
            self._logger.warn(f'identification failed: {error}')
        with self._lock:
            self._state = outcome

    def status(self, status):
        """Fill in the part 'identification': not run, running, failed or the fit."""
        with self._lock:
            state, result = self._state
        status.add('state', state)
        if state == 'not run':
            status.summary(diagnostics.OK, 'not run (call ~/identify)')
        elif state == 'running':
            status.summary(diagnostics.OK, f'running on {result}')
        elif state == 'failed':
            status.summary(diagnostics.WARN, f'identification failed: {result}')
        else:
            for name, value in result.fitted.items():
                status.add(name, value)
                status.add(f'{name} standard error',
                           diagnostics.or_na(result.standard_error[name]))
            status.add('rms residual (share of the stroke range)', result.rms_residual)
            for phase, rms in result.phase_rms.items():
                status.add(f'{phase} rms residual', diagnostics.or_na(rms))
            fitted = ', '.join(f'{k} {v:.4g}' for k, v in result.fitted.items())
            if result.poor:
                status.summary(diagnostics.WARN, f'poor fit ({fitted}): the model cannot '
                               'follow the ' + ', '.join(result.misfit_phases))
            else:
                status.summary(diagnostics.OK, fitted)


class ObserverNode(Node):
    """Online cycle analysis of one actuator, or of several (``joints``)."""

    def __init__(self, **kwargs):
        """Declare parameters, build the analyzers, create topics, services and timer."""
        super().__init__('observer', **kwargs)
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      build=observed_joints, per_joint=PER_JOINT['observer'])
        values = self._params.values
        self._several = bool(values['joints'])
        self._joints = [JointObserver(self, joint) for joint in self._params.settings]
        self._strains_publisher = (self.create_publisher(Float64MultiArray, 'strains', 100)
                                   if self._several else None)
        self._index = JointIndex(self._names())
        self.create_subscription(
            JointState, 'joint_states', self._on_joint_states,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        if values['self_sensing']:
            self.create_subscription(
                JointState, 'electrical_states', self._on_electrical_states,
                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._diagnostics = diagnostics.Updater(self, lambda: ','.join(self._names()))
        for joint in self._joints:
            for part, task in (('cycles', joint.cycles_status), ('regime', joint.regime_status),
                               ('input', joint.input_status)):
                self._diagnostics.add(part, task, joint=joint.name if self._several else None)
            if values['self_sensing']:
                self._diagnostics.add('self-sensing', joint.sensing_status,
                                      joint=joint.name if self._several else None)
        self._identification = None
        if not self._several:
            self._identification = Identification(self.get_logger())
            self.create_service(Trigger, '~/identify', self._on_identify)
            self._diagnostics.add('identification', self._identification.status)

    @property
    def analyzer(self):
        """The CycleAnalyzer of the (first) joint, fed by joint_states."""
        return self._joints[0].analyzer

    @property
    def analyzers(self):
        """Every joint's CycleAnalyzer, by joint name."""
        return {joint.name: joint.analyzer for joint in self._joints}

    def _names(self):
        return [joint.name for joint in self._joints]

    def _on_parameters_changed(self, names):
        for joint, settings in zip(self._joints, self._params.settings):
            joint.restart(settings)
        self._index = JointIndex(self._names())     # joint_name may have changed
        self.get_logger().info('parameters changed (' + ', '.join(sorted(names))
                               + '): analysis restarted')

    def _on_reset(self, _request, response):
        for joint in self._joints:
            joint.reset()
        response.success = True
        response.message = 'cycles and statistics cleared'
        return response

    def _on_joint_states(self, message):
        indices = self._index.indices(message)
        stamp, strokes, _, voltages = joint_arrays(message)
        strains = []
        for joint, index in zip(self._joints, indices):
            if index is None:
                joint.missed(message.name)
                strains.append(math.nan)
                continue
            sample = (stamp, voltages[index], strokes[index])
            if self._identification is not None:
                self._identification.samples.append(sample)
            strains.append(joint.feed(sample))
        if self._several and any(index is not None for index in indices):
            self._strains_publisher.publish(Float64MultiArray(data=array('d', strains)))

    def _on_electrical_states(self, message):
        stamp, capacitances, _, _ = joint_arrays(message)
        for joint, index in zip(self._joints, self._index.indices(message)):
            if index is not None:
                joint.feed_capacitance(stamp, capacitances[index])

    def _on_identify(self, _request, response):
        """Start the fit of the last statistics_cycles cycles in a worker thread."""
        if not self._params.values['stroke_sensor']:
            response.success = False
            response.message = 'identify fits measured strokes: stroke_sensor is false'
            return response
        response.success, response.message = self._identification.start(
            self.analyzer.cycles, self._params.settings[0])
        return response


@lru_cache(maxsize=16)
def _prediction(actuator, voltage, rest_length=None):
    """
    Return (prediction.predict(actuator, voltage, rest_length), None), or (None, its refusal).

    The times and e_eq the stroke sensor would report (its measurement chain,
    the strain over ``rest_length``, m).  Cached by actuator, voltage (V; None:
    the amplitude) and rest length, refusals too, so
    the 1 Hz diagnostics predict again only when either changes: a prediction
    outside the shipped table simulates (60 ms, up to its time limit).
    """
    try:
        return prediction.predict(actuator, voltage, rest_length), None
    except (prediction.OutsideModelRange, charging.CannotMove) as refusal:
        return None, refusal


def _text(value, scale, unit):
    return 'n/a' if value is None else f'{value * scale:.4g} {unit}'


def main(args=None):
    """Entry point of the observer executable."""
    return runner.run([ObserverNode], args=args)
