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
The observer's self-sensing (``self_sensing: true``): strain from the plant's capacitance.

The plant publishes ``electrical_states`` (sensor_msgs/JointState: position =
the capacitance, F, NaN where it is no measurement; velocity = the monitored
current, A; effort = the pouch voltage, V) with the stamps of its
joint_states.  SensedJoint pairs each capacitance with the applied voltage
of the joint_states sample of the same stamp, maps it to a strain through
the joint's calibrated CapacitanceMap, and analyses that strain with a
CycleAnalyzer of its own: ``strain_estimate`` (std_msgs/Float64, valid
samples only), its cycles' e_eq, t_R and t_F beside the stroke's, and the
contacts of hasel_ros.sensing.contact on ``contact`` (std_msgs/Bool,
latched: true while the equilibrium departs from its baseline).
"""

from collections import OrderedDict
import math

from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import Bool, Float64

from hasel_ros.model.actuator import ParameterError
from hasel_ros.nodes import diagnostics
from hasel_ros.sensing.capacitance_map import CapacitanceMap
from hasel_ros.sensing.contact import ContactDetector
from hasel_ros.sensing.self_sensing import sensing_circuit

PAIRING = 4096
"""Samples of one topic kept while waiting for the other's of the same stamp."""

CONTACT_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def create_publishers(node, prefix):
    """Return the (strain_estimate, contact) publishers of a joint on ``node`` under ``prefix``."""
    return (node.create_publisher(Float64, prefix + 'strain_estimate', 100),
            node.create_publisher(Bool, prefix + 'contact', CONTACT_QOS))


class SensedJoint:
    """One joint's strain from its capacitance: pairing, analysis, topics, contacts."""

    def __init__(self, joint, analyzer, publishers, logger):
        """
        Estimate the strain of ``joint`` (its settings: stack, calibration, values).

        ``analyzer`` (a new CycleAnalyzer) analyses it; ``publishers``:
        (strain_estimate, contact) of the joint; ``logger``: the node's.
        ParameterError if the joint's model has no charging (nothing to sense).
        """
        stack, values = joint.stack, joint.values
        try:
            self.map = CapacitanceMap(stack.pouch, stack.units_in_series, joint.calibration)
            circuit = sensing_circuit(stack, self.map)
        except ValueError as error:
            raise ParameterError(f'self_sensing: {error}') from None
        self.analyzer = analyzer
        self.rest_length = stack.rest_length
        self.contact = ContactDetector(circuit.settle_time + circuit.quiet_time)
        self.samples = {'paired': 0, 'valid': 0, 'unpaired': 0}
        self._logger = logger
        self._label = values['joint_name'] if values['joints'] else ''
        self._voltages = OrderedDict()          # stamp s -> applied voltage V
        self._capacitances = OrderedDict()      # stamp s -> capacitance F
        self._publisher, self._contact_publisher = publishers

    def reset(self):
        """Forget every cycle, baseline and waiting sample."""
        self.analyzer.reset()
        self.contact.reset()
        self._voltages.clear()
        self._capacitances.clear()

    def voltage(self, stamp, voltage):
        """
        Take joint_states' applied voltage (V) at ``stamp`` (s).

        Return (strain or None, the analyzer's Events) once paired, else None.
        """
        capacitance = self._capacitances.pop(stamp, None)
        if capacitance is None:
            _keep(self._voltages, stamp, voltage, self.samples)
            return None
        return self._feed(stamp, voltage, capacitance)

    def capacitance(self, stamp, capacitance):
        """Take electrical_states' capacitance (F, NaN: none) at ``stamp``; as voltage()."""
        voltage = self._voltages.pop(stamp, None)
        if voltage is None:
            _keep(self._capacitances, stamp, capacitance, self.samples)
            return None
        return self._feed(stamp, voltage, capacitance)

    def _feed(self, stamp, voltage, capacitance):
        """Analyse one paired sample, publish its strain if it is a measurement; as voltage()."""
        self.samples['paired'] += 1
        valid = math.isfinite(capacitance)
        strain = float(self.map.strain(capacitance)) if valid else math.nan
        events = self.analyzer.feed(stamp, voltage, strain * self.rest_length)
        if valid:
            self.samples['valid'] += 1
            self._publisher.publish(Float64(data=strain))
        change = self.contact.update(stamp, voltage, capacitance)
        if change is not None:
            self._contact_publisher.publish(Bool(data=change.contact))
            text = (f'{self._label + ": " if self._label else ""}equilibrium at '
                    f'{abs(change.voltage):.4g} V {"changed" if change.contact else "back"}: '
                    f'capacitance {change.change * 1e2:+.2f} % from its baseline')
            (self._logger.warn if change.contact else self._logger.info)(text)
        return (strain if valid else None), events

    def status(self, status, stroke_cycles):
        """Fill the part 'self-sensing': the estimate's latest cycle beside the stroke's."""
        paired = self.samples['paired']
        status.summary(diagnostics.OK, f'{self.samples["valid"]} of {paired} samples measured')
        if self.contact.contact:
            event = self.contact.latest
            status.summary(diagnostics.WARN, f'equilibrium changed at {abs(event.voltage):.4g} V'
                           f': capacitance {event.change * 1e2:+.2f} % (a contact or a load)')
        for key, value in self.samples.items():
            status.add(f'{key} samples', value)
        status.add('contact', self.contact.contact)
        status.add('holds judged', self.contact.holds)
        cycles = [c for c in self.analyzer.cycles if c.status == 'ok']
        if cycles:
            latest = cycles[-1]
            stroke = next((c for c in reversed(stroke_cycles) if c.t_on == latest.t_on), None)
            for key in ('e_eq', 't_rise', 't_fall'):
                value = getattr(latest, key)
                status.add(f'capacitance {key}', diagnostics.or_na(value))
                measured = None if stroke is None else getattr(stroke, key)
                if value is not None and measured:
                    status.add(f'{key} deviation from the stroke', f'{value / measured - 1:+.3f}')


def _keep(waiting, stamp, value, samples):
    """Keep ``value`` at ``stamp`` until its pair comes; drop the oldest beyond PAIRING."""
    waiting[stamp] = value
    if len(waiting) > PAIRING:
        waiting.popitem(last=False)
        samples['unpaired'] += 1
