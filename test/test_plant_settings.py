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
The plant's typed settings: built once per accepted change, handed down, kept when refused.

And the backends' own parameters (``<backend>.<name>``): the serial
backend's tunables reach it at configure; a bad one is refused, naming it,
and nothing is applied.
"""

from emulator_process import running
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter

from hasel_ros.config.plant_settings import PlantSettings
from hasel_ros.model import actuator
from hasel_ros.model.actuator import ParameterError
from hasel_ros.nodes.plant import PlantNode

SUCCESS = TransitionCallbackReturn.SUCCESS


def make_plant(harness, **overrides):
    parameters = [Parameter(name, value=value) for name, value in overrides.items()]
    return harness.add(PlantNode(context=harness.context, parameter_overrides=parameters))


@pytest.fixture
def emulator(tmp_path):
    """Start emulators of a serial device (1 kHz) in the test's directory."""
    starter = running(tmp_path)
    start = next(starter)
    yield lambda *options: start('--rate', '1000', *options)
    next(starter, None)


def test_the_plant_hands_its_typed_settings_down_and_builds_them_once_per_change(
        harness, monkeypatch):
    plant = make_plant(harness, autostart=False, series_resistance=2e7)
    assert plant.trigger_configure() == SUCCESS and plant.trigger_activate() == SUCCESS
    settings = plant.settings
    assert isinstance(settings, PlantSettings)
    assert plant.loop.guards.limits is settings.limits
    assert plant.loop.backend.actuator is settings.joints[0].stack.pouch
    assert plant.loop.sensing is not None and plant.loop.backend.sample_period == pytest.approx(
        settings.sample_period)
    parsed = []
    from_mapping = actuator.PouchStack.from_mapping.__func__
    monkeypatch.setattr(actuator.PouchStack, 'from_mapping', classmethod(
        lambda cls, values: parsed.append(values) or from_mapping(cls, values)))
    [result] = plant.set_parameters([Parameter('load_mass', value=0.7)])
    assert result.successful
    assert len(parsed) == 1, 'the actuator is parsed once per change, by the settings alone'
    assert plant.settings is not settings and plant.settings.joints[0].stack.pouch.load_mass \
        == 0.7
    assert plant.loop.backend.actuator is plant.settings.joints[0].stack.pouch
    assert plant.loop.guards.limits is plant.settings.limits


def test_a_refused_change_keeps_the_old_settings_everywhere(harness):
    plant = make_plant(harness, autostart=False, voltage_limit=5000.0, max_voltage=4000.0)
    assert plant.trigger_configure() == SUCCESS
    before = plant.settings
    for name, value, words in (('max_voltage', 6000.0, 'above voltage_limit'),
                               ('sensing_probe_amplitude', 100.0, 'needs self-sensing')):
        [result] = plant.set_parameters([Parameter(name, value=value)])
        assert not result.successful and words in result.reason
        assert plant.settings is before and plant.loop.guards.limits is before.limits
        assert plant.loop.guards.limits.max_voltage == 4000.0
    assert plant.set_parameters([Parameter('max_voltage', value=3000.0)])[0].successful
    assert plant.settings.max_voltage == 3000.0
    assert plant.loop.guards.limits is plant.settings.limits


def test_the_backend_says_whether_it_is_hardware_not_its_name(harness):
    simulated = make_plant(harness, autostart=False)
    assert not simulated.hardware and simulated.settings.backend.__name__ == 'SimulatedBackend'
    serial = make_plant(harness, backend='serial', device='/dev/null', joint_name='other')
    assert serial.hardware and not serial.values['autostart']
    assert serial.get_parameter('serial.baudrate').value == 115200


def test_the_serial_backends_tunables_reach_it_at_configure(harness, emulator):
    device = emulator()
    plant = make_plant(harness, backend='serial', device=str(device.link),
                       **{'serial.reply_timeout': 0.5, 'serial.max_counter_gap': 7,
                          'serial.monitor_tolerance': 250.0})
    assert plant.set_parameters([Parameter('serial.sample_timeout', value=0.4)])[0].successful
    assert plant.trigger_configure() == SUCCESS
    backend = plant.loop.backend
    assert (backend.reply_timeout, backend.max_counter_gap, backend.monitor_tolerance,
            backend.sample_timeout, backend.monitor_time) == (0.5, 7, 250.0, 0.4, 0.1)
    assert plant.trigger_cleanup() == SUCCESS


def test_a_bad_backend_parameter_is_refused_naming_it_and_nothing_is_applied(harness):
    with pytest.raises(ParameterError, match=r'serial\.reply_timeout must be a finite number '
                                             r'in \(0, 10\] s, got -1\.0'):
        make_plant(harness, backend='serial', device='/dev/null',
                   **{'serial.reply_timeout': -1.0})
    with pytest.raises(ParameterError, match=r"unknown parameter 'serial\.baud_rate'.*did you "
                                             r'mean serial\.baudrate'):
        make_plant(harness, backend='serial', device='/dev/null',
                   **{'serial.baud_rate': 9600})
    plant = make_plant(harness, backend='serial', device='/dev/null')
    before = plant.settings
    result = plant.set_parameters_atomically([Parameter('serial.max_counter_gap', value=3),
                                              Parameter('serial.sample_timeout', value=0.0)])
    assert not result.successful and 'serial.sample_timeout must be' in result.reason
    assert plant.settings is before
    assert plant.get_parameter('serial.max_counter_gap').value == 2
    assert dict(before.backend_parameters)['sample_timeout'] == 0.25
