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
every sample to hasel_ros.analysis.CycleAnalyzer, the same analysis that
``analyze`` runs on a recording.  Publishes ``strain`` (std_msgs/Float64) per
analysed sample, ``rise_time`` and ``fall_time`` (std_msgs/Float64, s) once
per completed transition, ``regime`` (std_msgs/String, latched: inertial,
viscous or unknown) when it changes, and REP 107 ``/diagnostics`` at 1 Hz:
the cycles and their statistics beside the model's predictions, the regime
from the response against the regime from the parameters, and the input.
``~/reset`` (std_srvs/Trigger) forgets every cycle.  ``~/identify``
(std_srvs/Trigger) fits the model to the last ``statistics_cycles`` cycles
(hasel_ros.identification) in a worker thread: it answers at once that the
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
from functools import lru_cache
import math
import threading
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger

from hasel_ros import identification, prediction
from hasel_ros.actuator import ParameterError, PouchStack
from hasel_ros.analysis import (
    AnalysisError,
    AnalysisSettings,
    CycleAnalyzer,
    filter_window_samples,
)
from hasel_ros.node_settings import joint_values, OBSERVER, PER_JOINT
from hasel_ros.nodes import diagnostics, spin
from hasel_ros.nodes.parameters import NodeParameters, specs_from
from hasel_ros.recording import stamp_seconds

MAX_OTHER_JOINTS = 20
"""Names of other joints kept to report a joint_name that does not match."""

SPECS = specs_from(OBSERVER)
"""The observer's parameters (hasel_ros.node_settings.OBSERVER)."""

IDENTIFY_SAMPLES = 120_000
"""Recent samples kept for ~/identify (2 min at 1 kHz, about 16 MB)."""

REGIME_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class JointObserver:
    """One joint's analysis and its topics (``prefix``: '' or '<joint>/')."""

    def __init__(self, node, analyzer, prefix, strain_topic):
        """Create the joint's publishers on ``node`` (``strain_topic``: its strain too)."""
        self.analyzer = analyzer
        self.regime = None
        self.last_input = None          # time.monotonic() of the latest sample
        self.stopped = False            # input_timeout passed without a sample
        self.other_joints = set()       # in joint_states without this joint
        self.summarized = 0             # cycles covered by the last INFO summary
        self.strain_publisher = (node.create_publisher(Float64, 'strain', 100)
                                 if strain_topic else None)
        self.rise_publisher = node.create_publisher(Float64, prefix + 'rise_time', 10)
        self.fall_publisher = node.create_publisher(Float64, prefix + 'fall_time', 10)
        self.regime_publisher = node.create_publisher(String, prefix + 'regime', REGIME_QOS)

    def publish_regime(self):
        """Publish the measured regime if it changed."""
        regime = self.analyzer.regime
        if regime != self.regime:
            self.regime = regime
            self.regime_publisher.publish(String(data=regime))


class ObserverNode(Node):
    """Online cycle analysis of one actuator, or of several (``joints``)."""

    def __init__(self, **kwargs):
        """Declare parameters, build the analyzers, create topics, services and timer."""
        super().__init__('observer', **kwargs)
        self._params = NodeParameters(self, SPECS, self._on_parameters_changed,
                                      validate=self._make_analyzers,
                                      per_joint=PER_JOINT['observer'])
        values = self._params.values
        self._several = bool(values['joints'])
        self._joints = [JointObserver(self, analyzer, f'{name}/' if self._several else '',
                                      strain_topic=not self._several)
                        for name, analyzer in zip(self._names(values),
                                                  self._make_analyzers(values))]
        self._strains_publisher = (self.create_publisher(Float64MultiArray, 'strains', 100)
                                   if self._several else None)
        self._message_names = None      # joint_states' names, and each joint's index in them
        self._message_index = []
        self.create_subscription(
            JointState, 'joint_states', self._on_joint_states,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._diagnostics = diagnostics.Updater(self, lambda: ','.join(self._names()))
        for joint, name in zip(self._joints, self._names(values)):
            for part, task in (('cycles', self._cycles_status), ('regime', self._regime_status),
                               ('input', self._input_status)):
                self._diagnostics.add(part, lambda status, task=task, joint=joint:
                                      task(status, joint),
                                      joint=name if self._several else None)
        if not self._several:
            self._samples = deque(maxlen=IDENTIFY_SAMPLES)   # (time s, voltage V, stroke m)
            self._identification = ('not run', None)      # (state, result or message)
            self._identify_lock = threading.Lock()
            self.create_service(Trigger, '~/identify', self._on_identify)
            self._diagnostics.add('identification', self._identification_status)
        for joint in self._joints:
            joint.publish_regime()

    @property
    def analyzer(self):
        """The CycleAnalyzer of the (first) joint, fed by joint_states."""
        return self._joints[0].analyzer

    @property
    def analyzers(self):
        """Every joint's CycleAnalyzer, by joint name."""
        return {name: joint.analyzer for name, joint in zip(self._names(), self._joints)}

    def _names(self, values=None):
        values = values or self._params.values
        return list(values['joints']) or [values['joint_name']]

    @classmethod
    def _make_analyzers(cls, values):
        """Return a CycleAnalyzer per joint; ParameterError if the values of one are bad."""
        if not values['joints']:
            return [cls._make_analyzer(values)]
        analyzers = []
        for joint in values['joints']:
            try:
                analyzers.append(cls._make_analyzer(joint_values(values, joint)))
            except ParameterError as error:
                raise ParameterError(f'joint {joint!r}: {error}')
        return analyzers

    @staticmethod
    def _make_analyzer(values):
        stack = PouchStack.from_mapping(values)
        try:
            settings = AnalysisSettings(
                voltage_threshold=values['voltage_threshold'] or None,
                filter_samples=filter_window_samples(values['filter_window'],
                                                     1.0 / values['expected_rate']),
                statistics_window=values['statistics_cycles'])
            return CycleAnalyzer(stack.pouch, settings, rest_length=stack.rest_length)
        except AnalysisError as error:
            raise ParameterError(str(error))

    def _on_parameters_changed(self, names):
        for joint, analyzer in zip(self._joints, self._make_analyzers(self._params.values)):
            joint.analyzer = analyzer
            joint.publish_regime()
        self._message_names = None      # joint_name may have changed
        self.get_logger().info('parameters changed (' + ', '.join(sorted(names))
                               + '): analysis restarted')

    def _on_reset(self, _request, response):
        for joint in self._joints:
            joint.analyzer.reset()
            joint.publish_regime()
        response.success = True
        response.message = 'cycles and statistics cleared'
        return response

    def _on_joint_states(self, message):
        names = tuple(message.name)
        if names != self._message_names:
            self._message_names = names
            self._message_index = [names.index(name) if name in names else None
                                   for name in self._names()]
        stamp = stamp_seconds(message.header.stamp)
        position, effort = message.position, message.effort
        strains = []
        for joint, index in zip(self._joints, self._message_index):
            if index is None:
                if len(joint.other_joints) < MAX_OTHER_JOINTS:
                    joint.other_joints.update(names)
                strains.append(math.nan)
                continue
            sample = (stamp, float(effort[index]) if index < len(effort) else math.nan,
                      float(position[index]) if index < len(position) else math.nan)
            strains.append(self._feed(joint, sample))
        if self._several and any(index is not None for index in self._message_index):
            self._strains_publisher.publish(Float64MultiArray(data=array('d', strains)))

    def _feed(self, joint, sample):
        """Analyse one (time s, voltage V, stroke m) of ``joint``; return its latest strain."""
        joint.last_input = time.monotonic()
        if not self._several:
            self._samples.append(sample)
        if joint.stopped:
            joint.stopped = False
            self.get_logger().info(f'joint_states of {self._name_of(joint)!r} resumed')
        analyzer = joint.analyzer
        before = analyzer.strain
        events = analyzer.feed(*sample)
        for event in events:
            self._on_event(joint, event)
        latest = analyzer.strain
        if latest is not None and latest is not before and joint.strain_publisher:
            joint.strain_publisher.publish(Float64(data=latest[1]))
        if events:                      # the regime changes only with a measurement
            joint.publish_regime()
        return math.nan if latest is None else latest[1]

    def _name_of(self, joint):
        return self._names()[self._joints.index(joint)]

    def _on_event(self, joint, event):
        cycle = event.cycle
        if event.kind == 'rise' and cycle.t_rise is not None:
            joint.rise_publisher.publish(Float64(data=cycle.t_rise))
        elif event.kind == 'fall' and cycle.t_fall is not None:
            joint.fall_publisher.publish(Float64(data=cycle.t_fall))
        elif event.kind == 'cycle':
            label = f'{self._name_of(joint)}: ' if self._several else ''
            self.get_logger().debug(
                f'{label}cycle {cycle.index}: {cycle.status}, e_eq '
                f'{_text(cycle.e_eq, 1e2, "%")}, t_R {_text(cycle.t_rise, 1e3, "ms")}, '
                f't_F {_text(cycle.t_fall, 1e3, "ms")}, {cycle.regime or "regime unknown"}')
            self._log_summary(joint, label)

    def _log_summary(self, joint, label):
        """Log the statistics once every ``statistics_cycles`` cycles (INFO)."""
        count = len(joint.analyzer.cycles)
        if count - joint.summarized < self._params.values['statistics_cycles']:
            return
        joint.summarized = count
        statistics = joint.analyzer.statistics()
        parts = [f'{statistics["cycles"]} cycles to {count}']
        for key, label, scale, unit in (('e_eq', 'e_eq', 1e2, '%'), ('t_rise', 't_R', 1e3, 'ms'),
                                        ('t_fall', 't_F', 1e3, 'ms')):
            entry = statistics[key]
            if entry['count']:
                spread = '' if entry['std'] is None else f' +- {entry["std"] * scale:.3g}'
                parts.append(f'{label} {entry["mean"] * scale:.4g}{spread} {unit}')
        self.get_logger().info(label + ', '.join(parts) + f', {joint.analyzer.regime}')

    # identification --------------------------------------------------------------

    def _on_identify(self, _request, response):
        """Start the fit of the last statistics_cycles cycles in a worker thread."""
        with self._identify_lock:
            running = self._identification[0] == 'running'
        cycles = [c for c in self.analyzer.cycles
                  if self._samples and c.t_on > self._samples[0][0]]
        cycles = cycles[-self._params.values['statistics_cycles']:]
        response.success = not running and bool(cycles)
        if running:
            response.message = 'an identification is already running'
            return response
        if not cycles:
            response.message = 'no completed cycle among the recent samples to fit yet'
            return response
        samples = np.array(self._samples)
        first = max(int(np.searchsorted(samples[:, 0], cycles[0].t_on)) - 1, 0)
        samples = samples[first:]
        with self._identify_lock:
            self._identification = ('running', f'{len(cycles)} cycles, {len(samples)} samples')
        threading.Thread(target=self._identify, args=(samples, dict(self._params.values)),
                         name='observer.identify', daemon=True).start()
        response.message = (f'identification started on {len(cycles)} cycles '
                            f'({len(samples)} samples); the result follows in the diagnostics '
                            '(identification)')
        return response

    def _identify(self, samples, values):
        """Fit and record the result (the worker thread); write identify_output if good."""
        try:
            stack = PouchStack.from_mapping(values)
            result = identification.identify(
                stack.pouch, samples[:, 0], samples[:, 1], samples[:, 2],
                units_in_series=stack.units_in_series, rest_length=stack.measured_rest_length)
            outcome = ('done', result)
            fitted = ', '.join(f'{k} {v:.6g}' for k, v in result.fitted.items())
            if result.poor:
                self.get_logger().warn(f'identification: poor fit ({fitted}): the model '
                                       'cannot follow the ' + ', '.join(result.misfit_phases))
            else:
                self.get_logger().info(f'identification: {fitted}, rms residual '
                                       f'{result.rms_residual * 1e2:.3g} % of the stroke range')
            path = values['identify_output']
            if path and not result.poor:
                given = {name: values[name] for name in (*stack.pouch.as_dict(), 'joint_name',
                                                         'units_in_series', 'rest_length')}
                identification.write_parameters(
                    path, identification.fitted_parameters(given, result),
                    comment=f'Fitted by the observer ~/identify: {fitted}')
        except (identification.IdentificationError, OSError) as error:
            outcome = ('failed', str(error))
            self.get_logger().warn(f'identification failed: {error}')
        with self._identify_lock:
            self._identification = outcome

    def _identification_status(self, status):
        with self._identify_lock:
            state, result = self._identification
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
                status.add(f'{name} standard error', _or_na(result.standard_error[name]))
            status.add('rms residual (share of the stroke range)', result.rms_residual)
            for phase, rms in result.phase_rms.items():
                status.add(f'{phase} rms residual', _or_na(rms))
            fitted = ', '.join(f'{k} {v:.4g}' for k, v in result.fitted.items())
            if result.poor:
                status.summary(diagnostics.WARN, f'poor fit ({fitted}): the model cannot '
                               'follow the ' + ', '.join(result.misfit_phases))
            else:
                status.summary(diagnostics.OK, fitted)

    # diagnostics ---------------------------------------------------------------

    def _cycles_status(self, status, joint):
        health = joint.analyzer.health()
        status.summary({'OK': diagnostics.OK, 'WARN': diagnostics.WARN,
                        'ERROR': diagnostics.ERROR}[health.level], health.message)
        status.values.update(health.values)
        statistics = joint.analyzer.statistics()
        for key, unit in (('t_rise', 's'), ('t_fall', 's'), ('e_eq', ''), ('eta_mu', 'Pa s')):
            summary = statistics[key]
            suffix = f' ({unit})' if unit else ''
            status.add(f'{key} mean{suffix}', _or_na(summary['mean']))
            status.add(f'{key} std{suffix}', _or_na(summary['std']))
        status.add('statistics over cycles', statistics['cycles'])
        cycles = joint.analyzer.cycles
        if not (cycles and cycles[-1].voltage):
            return
        latest = cycles[-1]
        model, refusal = _prediction(joint.analyzer.actuator, abs(latest.voltage))
        if refusal is not None:
            status.merge_summary(diagnostics.WARN, f'no model prediction at '
                                 f'{abs(latest.voltage):.4g} V: {refusal}')
            return
        for key, measured, predicted in (('t_rise', latest.t_rise, model.t_rise),
                                         ('t_fall', latest.t_fall, model.t_fall)):
            status.add(f'model {key} (s)', _or_na(predicted))
            if measured is not None and predicted:
                status.add(f'{key} deviation from model', f'{measured / predicted - 1.0:+.3f}')

    def _regime_status(self, status, joint):
        actuator = joint.analyzer.actuator
        model, refusal = _prediction(actuator, None)
        measured = joint.analyzer.regime
        status.add('from the response', measured)
        status.add('tau_v / tau_i', actuator.tau_ratio)
        if refusal is not None:
            status.summary(diagnostics.WARN, f'no model prediction: {refusal}')
            status.add('phi', actuator.phi())
            return
        status.add('from the parameters', model.regime)
        status.add('boundary tau_v / tau_i', _or_na(model.regime_boundary))
        status.add('phi', model.phi)
        if measured == 'unknown' or model.regime == 'unknown':
            status.summary(diagnostics.OK, f'{measured} (no evidence yet)')
        elif measured != model.regime:
            status.summary(diagnostics.WARN, f'the response looks {measured}, the parameters '
                                             f'say {model.regime}')
        else:
            status.summary(diagnostics.OK, measured)

    def _input_status(self, status, joint):
        counts = joint.analyzer.counts
        for key, value in counts.items():
            status.add(key.replace('_', ' '), value)
        name = self._name_of(joint)
        if joint.last_input is None:
            if joint.other_joints:
                status.summary(diagnostics.ERROR, f'joint_states without joint {name!r} '
                               f'(seen: {", ".join(sorted(joint.other_joints))})')
            else:
                status.summary(diagnostics.OK, 'waiting for joint_states')
            return
        age = time.monotonic() - joint.last_input
        status.add('seconds since the last sample (s)', age)
        stopped = age > self._params.values['input_timeout']
        if stopped and not joint.stopped:
            joint.stopped = True
            self.get_logger().warn(f'joint_states of {name!r} stopped: none for {age:.1f} s')
        dropped = counts['nan'] + counts['duplicate'] + counts['out_of_order']
        if stopped:
            status.summary(diagnostics.ERROR, f'no joint_states for {age:.1f} s')
        elif dropped or counts['gaps']:
            status.summary(diagnostics.WARN, f'{dropped} samples dropped, {counts["gaps"]} gaps')
        else:
            status.summary(diagnostics.OK, 'receiving')


@lru_cache(maxsize=16)
def _prediction(actuator, voltage):
    """
    Return (prediction.predict(actuator, voltage), None), or (None, its OutsideModelRange).

    Cached by actuator and voltage (V; None: the amplitude), refusals too, so
    the 1 Hz diagnostics predict again only when either changes: a prediction
    outside the shipped table simulates (60 ms, up to its time limit).
    """
    try:
        return prediction.predict(actuator, voltage), None
    except prediction.OutsideModelRange as refusal:
        return None, refusal


def _or_na(value):
    return 'n/a' if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _text(value, scale, unit):
    return 'n/a' if value is None else f'{value * scale:.4g} {unit}'


def main(args=None):
    """Entry point of the observer executable."""
    return spin.run([ObserverNode], args=args)
