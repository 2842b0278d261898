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

"""Parameter files in the nodes and the tools: typos and bad files are errors; services."""

import json

import pytest
from rcl_interfaces.msg import Parameter as ParameterMessage
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.parameter import Parameter

from hasel_ros.cli import predict, simulate
from hasel_ros.config.node_settings import COMMAND, FIG3_VISCOUS, OBSERVER, PLANT
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model.prediction import predict as model_prediction
from hasel_ros.nodes import bringup, runner
from hasel_ros.nodes.command import CommandNode
from hasel_ros.nodes.observer import ObserverNode
from hasel_ros.nodes.plant import PlantNode

NODES = {'plant': PlantNode, 'command': CommandNode, 'observer': ObserverNode}


def test_the_defaults_are_the_shipped_fig3_viscous_preset():
    preset = load_parameters(preset_path('fig3_viscous'))
    assert {name: preset[name] for name in FIG3_VISCOUS} == FIG3_VISCOUS
    assert {name: setting.default for name, setting in PLANT.items()
            if name in FIG3_VISCOUS} == {k: v for k, v in FIG3_VISCOUS.items() if k != 'amplitude'}


def preset_with(tmp_path, lines='', sections=''):
    """Write the Fig. 3 viscous preset with ``lines`` added to /** and ``sections`` after."""
    path = tmp_path / 'params.yaml'
    path.write_text(preset_path('fig3_viscous').read_text() + lines + sections)
    return path


def written(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return path


def start(node, path, capfd):
    """Run ``node`` (a node name or 'bringup') on parameter file ``path`` up to its first spin.

    Return (exit status, stderr).
    """
    if node == 'bringup':
        options, arguments = bringup.parse(['bringup', '--params', str(path)])
        factories = bringup.node_factories(options)
    else:
        factories = [NODES[node]]
        arguments = [node, '--ros-args', '--params-file', str(path)]
    status = runner.run(factories, args=arguments, until=lambda nodes: True)
    return status, capfd.readouterr().err


def errors(stderr):
    """Return the lines that runner.run and the tools print for a refusal."""
    return [line for line in stderr.splitlines() if line.startswith('error:')]


# nodes ------------------------------------------------------------------------------


@pytest.mark.parametrize('node', ['plant', 'command', 'observer', 'bringup'])
def test_a_misspelt_name_stops_the_node(ros_domain, tmp_path, capfd, node):
    status, stderr = start(node, preset_with(tmp_path, '    viscocity: 0.5\n'), capfd)
    assert status == 1
    [line] = errors(stderr)[:1]
    assert "'viscocity'" in line and 'did you mean viscosity?' in line


@pytest.mark.parametrize('node, status', [('plant', 1), ('observer', 0)])
def test_a_node_section_is_checked_by_the_node_it_names(ros_domain, tmp_path, capfd, node,
                                                        status):
    path = preset_with(tmp_path, sections='plant:\n  ros__parameters:\n    max_votlage: 5e3\n')
    started, stderr = start(node, path, capfd)
    assert started == status
    if status:
        assert 'did you mean max_voltage?' in errors(stderr)[0]


def test_names_of_other_nodes_and_of_ros_are_ignored(ros_domain, tmp_path, capfd):
    # amplitude and waveform are the command's, input_timeout the observer's.
    path = preset_with(tmp_path, '    input_timeout: 2.0\n    use_sim_time: false\n'
                                 '    sequence_points: []\n'
                                 '    qos_overrides:\n      /joint_states:\n'
                                 '        publisher:\n          depth: 10\n')
    assert {'amplitude', 'waveform'} <= set(load_parameters(path)) - set(PLANT)
    status, stderr = start('plant', path, capfd)
    assert (status, errors(stderr)) == (0, [])


SHARED = ('    use_sim_time: true\n    update_rate: 100\n'
          '    physics:\n      max_step_size: 0.001\n')
"""Lines of a launch's shared /** section: another package's parameters (a simulator's)."""


@pytest.mark.parametrize('node', ['plant', 'command', 'observer', 'bringup'])
def test_another_packages_names_in_the_wildcard_section_are_ignored_with_an_info_line(
        ros_domain, tmp_path, capfd, node):
    status, stderr = start(node, preset_with(tmp_path, SHARED), capfd)
    assert (status, errors(stderr)) == (0, [])
    ignoring = [line for line in stderr.splitlines() if 'ignoring' in line]
    assert len(ignoring) == (3 if node == 'bringup' else 1)
    assert all('[INFO]' in line and line.endswith('no hasel_ros node declares: update_rate, '
                                                  'physics.max_step_size') for line in ignoring)


@pytest.mark.parametrize('typo, meant', [('max_votlage', 'max_voltage'),
                                         ('sample_rat', 'sample_rate'),
                                         ('seeds', 'seed')])
def test_a_name_one_edit_from_the_nodes_own_in_the_wildcard_section_stops_it(
        ros_domain, tmp_path, capfd, typo, meant):
    status, stderr = start('plant', preset_with(tmp_path, SHARED + f'    {typo}: 1\n'), capfd)
    assert status == 1
    assert f"'{typo}'" in errors(stderr)[0] and f'did you mean {meant}?' in errors(stderr)[0]


@pytest.mark.parametrize('key', ['plant', '/plant', '/**/plant'])
def test_a_section_that_names_the_node_refuses_another_packages_name(ros_domain, tmp_path,
                                                                     capfd, key):
    path = preset_with(tmp_path, sections=f'{key}:\n  ros__parameters:\n    update_rate: 100\n')
    status, stderr = start('plant', path, capfd)
    assert status == 1
    assert errors(stderr)[0].startswith("error: /plant: unknown parameter 'update_rate'")
    status, stderr = start('observer', path, capfd)          # a section not for it
    assert (status, errors(stderr)) == (0, [])


@pytest.mark.parametrize('text, message', [
    ('', 'holds no parameter sections'),
    ('/**:\n  ros__parameters: {}\n', 'holds no parameters'),
])
def test_an_empty_file_stops_the_node(ros_domain, tmp_path, capfd, text, message):
    status, stderr = start('plant', written(tmp_path, text), capfd)
    assert status == 1
    assert message in errors(stderr)[0]


@pytest.mark.parametrize('text', [
    None,                                                   # no such file
    'a: [',                                                 # not YAML
    '/**:\n  ros__parameters:\n    points: [1, "a"]\n',     # YAML that rcl refuses
])
def test_an_unreadable_file_is_a_one_line_error(ros_domain, tmp_path, capfd, text):
    path = tmp_path / 'params.yaml' if text is None else written(tmp_path, text)
    status, stderr = start('command', path, capfd)
    assert status == 1
    assert errors(stderr) == [errors(stderr)[0]]
    assert errors(stderr)[0].startswith(f'error: cannot read parameter file {path}: ')
    assert 'Traceback' not in stderr


def test_an_empty_joint_name_stops_the_node(ros_domain, tmp_path, capfd):
    status, stderr = start('observer', preset_with(tmp_path, '    joint_name: ""\n'), capfd)
    assert status == 1
    assert 'joint_name must be a non-empty string' in errors(stderr)[0]


def test_the_old_name_rate_in_a_file_sets_each_nodes_new_name(ros_domain, tmp_path, capfd):
    path = written(tmp_path, '/**:\n  ros__parameters:\n    rate: 200.0\n')
    status, stderr = start('bringup', path, capfd)
    assert (status, errors(stderr)) == (0, [])
    for new in ('sample_rate', 'publish_rate', 'expected_rate'):
        assert f"parameter 'rate' is deprecated: use {new!r} (taken as {new} = 200.0)" in stderr


def test_the_old_and_the_new_name_together_stop_the_node(ros_domain, tmp_path, capfd):
    path = written(tmp_path, '/**:\n  ros__parameters:\n    rate: 200.0\n'
                             'plant:\n  ros__parameters:\n    sample_rate: 500.0\n')
    status, stderr = start('plant', path, capfd)
    assert status == 1
    assert 'rate is the deprecated name of sample_rate; set only sample_rate' in errors(stderr)[0]


# tools ------------------------------------------------------------------------------


@pytest.mark.parametrize('tool', [predict, simulate])
def test_the_tools_refuse_a_misspelt_name(tmp_path, capsys, tool):
    path = preset_with(tmp_path, '    viscocity: 0.5\n')
    assert tool.main(['--params', str(path)]) == 2
    assert 'did you mean viscosity?' in capsys.readouterr().err


@pytest.mark.parametrize('tool', [predict, simulate])
def test_the_tools_take_a_shared_file_and_refuse_a_typo_in_it(tmp_path, capsys, tool):
    assert tool.main(['--params', str(preset_with(tmp_path, SHARED))]) == 0
    capsys.readouterr()
    path = preset_with(tmp_path, SHARED + '    amplitdue: 5000.0\n')
    assert tool.main(['--params', str(path)]) == 2
    assert 'did you mean amplitude?' in capsys.readouterr().err


@pytest.mark.parametrize('text, message', [
    ('', 'holds no parameter sections'),
    ('/**:\n  ros__parameters: {}\n', 'holds no parameters'),
])
def test_the_tools_refuse_an_empty_file(tmp_path, capsys, text, message):
    assert predict.main(['--params', str(written(tmp_path, text))]) == 2
    assert message in capsys.readouterr().err


def test_the_tools_refuse_an_empty_joint_name(tmp_path, capsys):
    assert predict.main(['--params', str(preset_with(tmp_path, '    joint_name: ""\n'))]) == 2
    assert 'joint_name must be a non-empty string' in capsys.readouterr().err


def test_the_tools_read_an_exponent_without_a_point_as_rcl_does(tmp_path, capsys,
                                                                make_fig3):
    path = tmp_path / 'params.yaml'
    path.write_text(preset_path('fig3_viscous').read_text().replace(
        'viscosity: 0.96', 'viscosity: 1e-3'))
    assert predict.main(['--params', str(path), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['tau_v'] == pytest.approx(
        model_prediction(make_fig3(1e-3)).tau_v)


# parameter services -----------------------------------------------------------------


def call(harness, service_type, name, request):
    """Call service ``name`` from the harness node and return the response."""
    client = harness.node.create_client(service_type, name)
    harness.spin_until(client.service_is_ready, 10.0)
    future = client.call_async(request)
    harness.spin_until(future.done, 10.0)
    return future.result()


@pytest.mark.parametrize('node_class, table', [
    (PlantNode, PLANT), (CommandNode, COMMAND), (ObserverNode, OBSERVER)])
def test_every_parameter_has_a_value_and_a_description(harness, node_class, table):
    node = harness.add(node_class(context=harness.context))
    prefix = node.get_fully_qualified_name()
    names = call(harness, ListParameters, f'{prefix}/list_parameters',
                 ListParameters.Request()).result.names
    assert set(table) <= set(names)
    values = call(harness, GetParameters, f'{prefix}/get_parameters',
                  GetParameters.Request(names=names)).values
    unset = [name for name, value in zip(names, values)
             if value.type == ParameterType.PARAMETER_NOT_SET]
    assert unset == []
    descriptors = call(harness, DescribeParameters, f'{prefix}/describe_parameters',
                       DescribeParameters.Request(names=list(table))).descriptors
    assert [d.name for d in descriptors if not d.description] == []


@pytest.mark.parametrize('node_class, new', [
    (PlantNode, 'sample_rate'), (CommandNode, 'publish_rate'), (ObserverNode, 'expected_rate')])
def test_an_override_of_rate_is_the_new_name(harness, capfd, node_class, new):
    node = harness.add(node_class(context=harness.context,
                                  parameter_overrides=[Parameter('rate', value=200)]))
    assert f"parameter 'rate' is deprecated: use {new!r}" in capfd.readouterr().err
    assert not node.has_parameter('rate')
    get = GetParameters.Request(names=[new])
    [value] = call(harness, GetParameters, f'{node.get_fully_qualified_name()}/get_parameters',
                   get).values
    assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 200.0)


def test_no_sequence_points_is_an_empty_double_array(harness):
    command = harness.add(CommandNode(context=harness.context))
    get = GetParameters.Request(names=['sequence_points'])
    [value] = call(harness, GetParameters, '/command/get_parameters', get).values
    assert value.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(value.double_array_value) == []
    # `ros2 param set /command sequence_points "[]"` sends an empty BOOL_ARRAY.
    for given, kept in ((ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                                        integer_array_value=[0, 1000]), [0.0, 1000.0]),
                        (ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY), [])):
        request = SetParameters.Request(parameters=[
            ParameterMessage(name='sequence_points', value=given)])
        [result] = call(harness, SetParameters, '/command/set_parameters', request).results
        assert result.successful, result.reason
        [value] = call(harness, GetParameters, '/command/get_parameters', get).values
        assert value.type == ParameterType.PARAMETER_DOUBLE_ARRAY
        assert list(value.double_array_value) == kept
        assert command.get_parameter('sequence_points').value == kept


def test_an_integer_for_a_float_is_stored_as_a_float(harness):
    harness.add(PlantNode(context=harness.context,
                          parameter_overrides=[Parameter('max_voltage', value=6000)]))
    get = GetParameters.Request(names=['max_voltage'])
    [value] = call(harness, GetParameters, '/plant/get_parameters', get).values
    assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 6000.0)
    request = SetParameters.Request(parameters=[ParameterMessage(
        name='max_voltage',
        value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=7000))])
    [result] = call(harness, SetParameters, '/plant/set_parameters', request).results
    assert result.successful, result.reason
    [value] = call(harness, GetParameters, '/plant/get_parameters', get).values
    assert (value.type, value.double_value) == (ParameterType.PARAMETER_DOUBLE, 7000.0)


def test_setpoint_transition_time_is_the_old_name_of_minimum_move_time(harness, capfd):
    node = harness.add(PlantNode(context=harness.context, parameter_overrides=[
        Parameter('setpoint_transition_time', value=0.25)]))
    assert ("parameter 'setpoint_transition_time' is deprecated: use 'minimum_move_time'"
            in capfd.readouterr().err)
    assert node.get_parameter('minimum_move_time').value == 0.25
    assert not node.has_parameter('setpoint_transition_time')
