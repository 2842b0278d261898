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

"""ROS 2 parameter files read without ROS, and the shipped presets."""

import pytest

from hasel_ros.config.node_settings import one_edit_apart
from hasel_ros.config.paramfile import (
    load_parameters,
    ParameterFileError,
    preset_names,
    preset_path,
    section_applies,
    wildcard_names,
)
from hasel_ros.model.actuator import Actuator, ParameterError


def write(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return path


def test_presets_are_the_papers_fig3_actuators(make_fig3):
    # the paper's Materials and Methods; the tests' fig3() reads the presets
    paper = dict(width=0.12, length=0.04, film_thickness=20.3e-6, relative_permittivity=3.5,
                 load_mass=0.6, eta=2.85, gravity=9.81, amplitude=6000.0)
    assert {'fig3_viscous', 'fig3_inertial'} <= set(preset_names())
    for name, viscosity in (('fig3_viscous', 0.96), ('fig3_inertial', 4.6e-3)):
        preset = Actuator.from_mapping(load_parameters(preset_path(name)))
        assert preset == Actuator(viscosity=viscosity, **paper) == make_fig3(viscosity)


def test_tools_read_the_wildcard_section(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    rate: 1000\n    width: 0.1\n'
                           '/gripper/plant:\n  ros__parameters:\n    rate: 500\n')
    assert load_parameters(path) == {'rate': 1000, 'width': 0.1}


@pytest.mark.parametrize('text, message', [
    ('a: [', 'not valid YAML'),
    ('', 'no parameter sections'),
    ('# nothing\n', 'no parameter sections'),
    ('/**:\n  ros__parameters: {}\n', 'holds no parameters'),
    ('/**:\n  width: 0.1\n', 'no ros__parameters'),
    ('plant:\n  ros__parameters:\n    rate: 1.0\nobserver:\n  ros__parameters:\n'
     '    rate: 1.0\n', 'no "/\\*\\*"'),
])
def test_malformed_files_are_reported(tmp_path, text, message):
    with pytest.raises(ParameterFileError, match=message):
        load_parameters(write(tmp_path, text))


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(ParameterFileError, match='cannot read'):
        load_parameters(tmp_path / 'absent.yaml')
    with pytest.raises(ParameterFileError, match='fig3_viscous'):
        preset_path('fig4')


@pytest.mark.parametrize('text, value', [
    ('1e-3', 1e-3), ('1E3', 1e3), ('-2e-3', -2e-3), ('1e+3', 1e3), ('1.5e3', 1.5e3),
    ('.5e-3', 5e-4), ('4.6e-3', 4.6e-3), ('6000', 6000), ('"1e-3"', '1e-3'),
])
def test_numbers_are_read_as_rcl_reads_them(tmp_path, text, value):
    # YAML 1.1 (PyYAML) reads 1e-3 as a string; rcl's parser as a double.
    path = write(tmp_path, f'/**:\n  ros__parameters:\n    viscosity: {text}\n')
    parameters = load_parameters(path)
    assert parameters['viscosity'] == value
    assert type(parameters['viscosity']) is type(value)


def test_a_misspelt_name_is_an_error_naming_the_closest_known_one(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    viscocity: 0.96\n')
    with pytest.raises(ParameterError, match="'viscocity'.*did you mean viscosity\\?"):
        load_parameters(path)


def test_a_misspelt_name_in_a_node_section_is_an_error(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    width: 0.1\n'
                           '/gripper/plant:\n  ros__parameters:\n    max_votlage: 5000.0\n')
    with pytest.raises(ParameterError, match='/gripper/plant.*did you mean max_voltage'):
        load_parameters(path)


def test_names_of_other_hasel_nodes_and_of_ros_are_known(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    amplitude: 6000.0\n    rate: 100.0\n'
                           '    input_timeout: 2.0\n    use_sim_time: true\n'
                           '    qos_overrides:\n      /joint_states:\n        publisher:\n'
                           '          depth: 10\n'
                           'robot_state_publisher:\n  ros__parameters:\n'
                           '    robot_description: urdf\n')
    assert load_parameters(path) == {
        'amplitude': 6000.0, 'rate': 100.0, 'input_timeout': 2.0, 'use_sim_time': True,
        'qos_overrides./joint_states.publisher.depth': 10}


SECTIONS = {'/**': {'/plant', '/ns/plant', '/a/ns/plant'}, '/*': {'/plant'},
            'plant': {'/plant'}, '/plant': {'/plant'}, 'ns/plant': {'/ns/plant'},
            '/ns/plant': {'/ns/plant'}, '/**/plant': {'/plant', '/ns/plant', '/a/ns/plant'},
            '/ns/*': {'/ns/plant'}, '/ns/**': {'/ns/plant'}, '/*/plant': {'/ns/plant'}}
"""Section keys and the plants they apply to, of /plant, /ns/plant, /a/ns/plant: as rcl
(Jazzy) gave a node its parameters from each."""


@pytest.mark.parametrize('key, nodes', SECTIONS.items())
def test_sections_apply_to_nodes_as_rcl_matches_them(key, nodes):
    assert {node for node in ('/plant', '/ns/plant', '/a/ns/plant')
            if section_applies(key, node)} == nodes


def test_the_wildcard_names_of_a_node_are_those_no_section_naming_it_gives(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters: {a: 1, b: 1}\n'
                           '/ns/*:\n  ros__parameters: {c: 1}\n'
                           '/**/plant:\n  ros__parameters: {b: 2, d: 1}\n')
    assert wildcard_names([path], '/ns/plant') == {'a', 'c'}
    assert wildcard_names([path], '/plant') == {'a'}
    assert wildcard_names([path], '/ns/observer') == {'a', 'b', 'c'}


@pytest.mark.parametrize('name, other, apart', [
    ('viscocity', 'viscosity', True), ('max_votlage', 'max_voltage', True),
    ('widh', 'width', True), ('widths', 'width', True), ('xwidth', 'width', True),
    ('width', 'width', False), ('update_rate', 'sample_rate', False),
    ('abc', 'bca', False), ('wdiht', 'width', False),
])
def test_one_edit_is_one_insertion_deletion_replacement_or_swap(name, other, apart):
    assert one_edit_apart(name, other) == apart and one_edit_apart(other, name) == apart


def test_the_tools_leave_out_another_packages_names_of_a_wildcard_section(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    width: 0.1\n    update_rate: 100\n'
                           '    use_sim_time: true\n    gz:\n      physics: ode\n')
    assert load_parameters(path) == {'width': 0.1, 'use_sim_time': True}
    with pytest.raises(ParameterError, match="section /\\*\\*: unknown parameter 'widht'.*"
                                             'did you mean width'):
        load_parameters(write(tmp_path, '/**:\n  ros__parameters:\n    widht: 0.1\n'))
