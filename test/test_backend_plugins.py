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

"""Backend plug-ins found through the entry-point group hasel_ros.backends."""

from pathlib import Path
import sys

import pytest

from hasel_ros.config.node_settings import backend_section, BUILT_IN_PARAMETERS, PLANT
from hasel_ros.config.plant_settings import PlantSettings
from hasel_ros.hardware import plugins
from hasel_ros.hardware.backend import SimulatedBackend
from hasel_ros.hardware.plugins import PluginError
from hasel_ros.hardware.serial_backend import SerialBackend

TEST_DIR = Path(__file__).resolve().parent


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """Install a distribution of plug-ins (a dist-info directory on sys.path)."""
    def install(entry_points, name='hasel-example-backends'):
        info = tmp_path / f'{name.replace("-", "_")}-1.0.dist-info'
        info.mkdir()
        (info / 'METADATA').write_text(f'Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n')
        (info / 'entry_points.txt').write_text(
            '[hasel_ros.backends]\n' + ''.join(f'{key} = {value}\n'
                                               for key, value in entry_points.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(TEST_DIR))
    monkeypatch.delitem(sys.modules, 'example_backend', raising=False)
    return install


def plant_settings(backend_class, **values):
    """Return the PlantSettings of the plant's defaults and ``values`` with ``backend_class``."""
    section = backend_section(values.get('backend', 'simulated'), backend_class.parameters)
    defaults = {name: setting.default for name, setting in {**PLANT, **section}.items()}
    return PlantSettings.of({**defaults, **values}, backend_class)


def test_the_built_ins_are_registered_as_classes_that_declare_what_they_are(viscous):
    assert {'simulated', 'serial'} <= set(plugins.available())
    assert plugins.load('simulated') is SimulatedBackend
    assert plugins.load('serial') is SerialBackend
    assert not SimulatedBackend.hardware and SerialBackend.hardware
    assert BUILT_IN_PARAMETERS == {'simulated': SimulatedBackend.parameters,
                                   'serial': SerialBackend.parameters}
    simulated = plant_settings(SimulatedBackend, **viscous.as_dict(),
                               units_in_series=2).create_backend()
    assert isinstance(simulated, SimulatedBackend) and simulated.units_in_series == 2
    serial = plant_settings(SerialBackend, backend='serial', device='/dev/ttyACM7',
                            **{'serial.reply_timeout': 0.5}).create_backend()
    assert isinstance(serial, SerialBackend) and serial.device == '/dev/ttyACM7'
    assert serial.reply_timeout == 0.5 and serial.baudrate == 115200
    with pytest.raises(ValueError, match='needs the device parameter'):
        plant_settings(SerialBackend, backend='serial').create_backend()


def test_a_third_party_plugin_is_found_and_creates_a_backend_of_its_parameters(installed):
    installed({'spring': 'example_backend:SpringBackend'})
    assert 'spring' in plugins.available()
    spring = plugins.load('spring')
    assert set(spring.parameters) == {'gain', 'max_voltage'} and spring.hardware
    backend = plant_settings(spring, backend='spring', **{'spring.gain': 2e-11,
                                                          'spring.max_voltage': 5000.0}
                             ).create_backend()
    assert backend.configure().max_voltage == 5000.0
    backend.activate()
    backend.apply(3000.0)
    assert backend.read(0.0).stroke == pytest.approx(2e-11 * 3000.0 ** 2)
    backend.cleanup()
    assert backend.read(0.0).stroke == 0.0


def test_an_entry_point_that_is_no_backend_class_is_refused(installed):
    installed({'spring': 'example_backend:SpringBackend', 'reading': 'example_backend:Reading'})
    with pytest.raises(PluginError, match="'reading' .*is not a subclass of .*Backend"):
        plugins.load('reading')


def test_an_unknown_name_lists_the_known_ones(installed):
    installed({'spring': 'example_backend:SpringBackend'})
    with pytest.raises(PluginError, match=r"unknown backend 'sprung'.*serial, simulated, "
                                          r'spring'):
        plugins.load('sprung')


@pytest.mark.parametrize('target, message', [
    ('no_such_module_for_hasel:create', "'broken' .*failed to load: ModuleNotFoundError"),
    ('example_backend:no_such_name', "'broken' .*failed to load: AttributeError"),
])
def test_a_plugin_that_fails_to_load_is_named(installed, target, message):
    installed({'broken': target})
    with pytest.raises(PluginError, match=message):
        plugins.load('broken')


def test_a_name_registered_twice_is_refused(installed, tmp_path):
    installed({'spring': 'example_backend:SpringBackend'})
    installed({'spring': 'example_backend:Backend'}, name='other-backends')
    with pytest.raises(PluginError, match='registered more than once'):
        plugins.load('spring')
