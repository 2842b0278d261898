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

from hasel_ros.actuator import Actuator
from hasel_ros.paramfile import load_parameters, ParameterFileError, preset_names, preset_path


def write(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return path


def test_presets_are_the_papers_fig3_actuators(make_fig3):
    assert {'fig3_viscous', 'fig3_inertial'} <= set(preset_names())
    for name, viscosity in (('fig3_viscous', 0.96), ('fig3_inertial', 4.6e-3)):
        assert Actuator.from_mapping(load_parameters(preset_path(name))) == make_fig3(viscosity)


def test_node_section_overrides_wildcard(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    rate: 1000\n    width: 0.1\n'
                           '/gripper/plant:\n  ros__parameters:\n    rate: 500\n')
    assert load_parameters(path) == {'rate': 1000, 'width': 0.1}
    assert load_parameters(path, 'plant') == {'rate': 500, 'width': 0.1}
    assert load_parameters(path, 'observer') == {'rate': 1000, 'width': 0.1}


@pytest.mark.parametrize('text, message', [
    ('a: [', 'not valid YAML'),
    ('', 'no parameter sections'),
    ('/**:\n  width: 0.1\n', 'no ros__parameters'),
    ('plant:\n  ros__parameters: {}\nobserver:\n  ros__parameters: {}\n', 'no "/\\*\\*"'),
])
def test_malformed_files_are_reported(tmp_path, text, message):
    with pytest.raises(ParameterFileError, match=message):
        load_parameters(write(tmp_path, text))


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(ParameterFileError, match='cannot read'):
        load_parameters(tmp_path / 'absent.yaml')
    with pytest.raises(ParameterFileError, match='fig3_viscous'):
        preset_path('fig4')
