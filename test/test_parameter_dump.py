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
`ros2 param dump` and `ros2 param get` over the parameter services, as the CLI does them.

ros2cli is not installable here, so `dump` below sends what `ros2 param
dump` sends (ListParameters, then one GetParameters for every listed name)
and writes its YAML (dotted names nested, under ``/<node>: ros__parameters``).
The CLI gives up unless each name gets a value.
"""

import subprocess
import time

import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python
import yaml

from hasel_ros.config.paramfile import preset_path

NODES = ('plant', 'command', 'observer')
TIMEOUT = 30.0
"""s for a service to appear and to answer."""

RESEND = 5.0
"""
s after which a request without a response is sent again, until TIMEOUT.

rmw_fastrtps drops a response whose writer has not yet matched the client's
reader after 100 ms (ros2/rmw_fastrtps#842, open for Jazzy): a client ready
to send may still get no answer while a process starts many nodes at once.
The parameter services are idempotent, so the request is sent again, as a
careful client would (CI lost one to a starting bringup, a 30 s timeout).
"""


def call(harness, service_type, service, request):
    """Return the response of ``service`` to ``request``, spinning the harness."""
    client = harness.node.create_client(service_type, service)
    try:
        harness.spin_until(lambda: client.service_is_ready(), TIMEOUT)
        deadline = time.monotonic() + TIMEOUT
        while True:
            future = client.call_async(request)
            resend = min(time.monotonic() + RESEND, deadline)
            harness.spin_until(lambda: future.done() or time.monotonic() > resend, TIMEOUT)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() > deadline:
                pytest.fail(f'{service}: no response within {TIMEOUT} s')
    finally:
        harness.node.destroy_client(client)


def dump(harness, node):
    """
    Return ({name: value}, {name: ParameterValue}) of ``node``, as `ros2 param dump` asks.

    Fails unless GetParameters and DescribeParameters answer once per listed name.
    """
    names = list(call(harness, ListParameters, f'{node}/list_parameters',
                      ListParameters.Request()).result.names)
    values = call(harness, GetParameters, f'{node}/get_parameters',
                  GetParameters.Request(names=names)).values
    assert len(values) == len(names), f'{node}: {len(values)} values for {len(names)} names'
    unset = [name for name, value in zip(names, values)
             if value.type == ParameterType.PARAMETER_NOT_SET]
    assert not unset, f'{node}: NOT_SET values for {unset}'
    descriptors = call(harness, DescribeParameters, f'{node}/describe_parameters',
                       DescribeParameters.Request(names=names)).descriptors
    assert [d.name for d in descriptors] == names
    mistyped = [d.name for d, value in zip(descriptors, values)
                if d.type not in (ParameterType.PARAMETER_NOT_SET, value.type)]
    assert not mistyped, f'{node}: described with another type than its value: {mistyped}'
    return ({name: parameter_value_to_python(value) for name, value in zip(names, values)},
            dict(zip(names, values)))


def dump_file(path, node, values):
    """Write ``values`` as `ros2 param dump` does: dotted names nested."""
    nested = {}
    for name, value in values.items():
        *parents, leaf = name.split('.')
        section = nested
        for parent in parents:
            section = section.setdefault(parent, {})
        section[leaf] = value
    path.write_text(yaml.safe_dump({node: {'ros__parameters': nested}}))
    return path


def start(install_tree, processes, executable, *arguments):
    processes.append(subprocess.Popen(
        [str(install_tree / 'lib' / 'hasel_ros' / executable), *arguments],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    return processes[-1]


def stop(process):
    process.terminate()
    output, _ = process.communicate(timeout=TIMEOUT)
    return output


@pytest.mark.parametrize('executable', NODES)
def test_a_dump_is_complete_and_loads_back(install_tree, processes, harness, tmp_path,
                                           executable):
    node = f'/{executable}'
    first = start(install_tree, processes, executable, '--ros-args', '--params-file',
                  str(preset_path('fig3_inertial')))
    values, messages = dump(harness, node)
    output = stop(first)
    assert messages['joints'].type == ParameterType.PARAMETER_STRING_ARRAY, output
    assert values['joints'] == []
    assert values['viscosity'] == pytest.approx(4.6e-3)

    path = dump_file(tmp_path / f'{executable}.yaml', node, values)
    second = start(install_tree, processes, executable, '--ros-args', '--params-file', str(path))
    again, _ = dump(harness, node)
    assert second.poll() is None, stop(second)
    assert again == values


@pytest.mark.parametrize('joints', [[], ['finger1', 'finger2']])
def test_every_node_of_a_composed_container_answers(install_tree, processes, harness, joints):
    start(install_tree, processes, 'bringup', '--preset', 'fig3_viscous',
          *(['--actuators', *joints] if joints else []))
    for executable in NODES:
        values, _ = dump(harness, f'/{executable}')
        assert values['joints'] == joints
        assert values[f'{joints[-1]}.viscosity' if joints else 'viscosity'] == \
            pytest.approx(0.96)
