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

"""Actuator parameters: validation, derived numbers, the paper's materials."""

import math

import pytest

from hasel_ros.model import actuator as actuator_module
from hasel_ros.model.actuator import Actuator, compose, ParameterError


def test_fig3_numbers(viscous, inertial):
    # phi = Phi^2 eps0 eps_r w / (M g h) for 6 kV, L0WS, w = 12 cm, 0.6 kg
    assert viscous.phi() == pytest.approx(
        6000 ** 2 * 8.8541878128e-12 * 3.5 * 0.12 / (0.6 * 9.81 * 20.3e-6), rel=1e-12)
    assert viscous.phi() == pytest.approx(1.1204, abs=1e-4)
    assert viscous.tau_inertial == pytest.approx(math.sqrt(0.04 / 9.81))
    assert viscous.tau_viscous == pytest.approx(0.96 * 0.12 * 0.04 / (0.6 * 9.81))
    assert viscous.tau_ratio == pytest.approx(0.96 * 0.12 * 0.2 / (0.6 * math.sqrt(9.81)))
    assert inertial.tau_ratio == pytest.approx(viscous.tau_ratio * 4.6e-3 / 0.96)
    assert viscous.rest_length == pytest.approx(0.990305 * 0.04, rel=1e-6)
    assert viscous.voltage_for_phi(viscous.phi(4321.0)) == pytest.approx(4321.0)


def test_polarity_does_not_change_the_force(viscous):
    assert viscous.coefficients(-6000.0) == viscous.coefficients(6000.0)


@pytest.mark.parametrize('name, value', [
    ('load_mass', -0.6), ('load_mass', 0.0), ('viscosity', math.nan),
    ('width', math.inf), ('length', '0.04'), ('eta', True), ('film_thickness', None),
    ('amplitude', 1e6)])
def test_bad_values_are_refused_with_name_unit_and_range(make_fig3, name, value):
    values = make_fig3(0.96).as_dict()
    values[name] = value
    with pytest.raises(ParameterError) as raised:
        Actuator(**values)
    message = str(raised.value)
    setting = actuator_module.ACTUATOR_SETTINGS[name]
    assert message.startswith(f'{name} must be {setting.allowed}, got {value!r}')
    # what the message names, besides the value: the range and, with one, the unit
    unit = '' if setting.unit in ('-', '') else f' {setting.unit}'
    assert setting.allowed.endswith(f'in [{setting.low:g}, {setting.high:g}]{unit}')


def test_integers_are_accepted_for_floats(make_fig3):
    values = make_fig3(0.96).as_dict()
    values['amplitude'] = 6000
    assert Actuator(**values).amplitude == 6000.0
    assert isinstance(Actuator(**values).amplitude, float)


def test_from_mapping_ignores_node_settings_and_names_missing_ones(viscous):
    values = dict(viscous.as_dict(), rate=1000, waveform='square')
    assert Actuator.from_mapping(values) == viscous
    del values['width'], values['load_mass']
    with pytest.raises(ParameterError, match='width, load_mass'):
        Actuator.from_mapping(values)


def test_with_values_validates(viscous):
    assert viscous.with_values(load_mass=1.2).load_mass == 1.2
    with pytest.raises(ParameterError, match='load_mass'):
        viscous.with_values(load_mass=-1.0)


def test_compose_the_papers_materials(viscous):
    assert compose('L0WS', '12x4cm', '0.96Pas', load_mass=0.6) == viscous
    mylar = compose('Mylar850H', '6x1.5cm', '9.5Pas', load_mass=0.2)
    assert (mylar.film_thickness, mylar.relative_permittivity) == (12.0e-6, 3.7)
    assert (mylar.width, mylar.length, mylar.viscosity) == (0.06, 0.015, 9.5)
    with pytest.raises(ParameterError, match='unknown'):
        compose('PET', '12x4cm', '0.96Pas', load_mass=0.6)
