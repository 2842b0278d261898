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

"""The integration-test kit (hasel_ros.testing): doc/testing.md's example, and its checks."""

import ast
import re
import subprocess
import sys

import pytest

from hasel_ros.testing import domain
from hasel_ros.testing.stack import executable

MARKER = re.compile(r'<!-- example: (\S+) -->\n```python\n(.*?)```', re.DOTALL)

FAILING = """
import signal
from sensor_msgs.msg import JointState


def test_a_plant_killed_at_6_kv(hasel_stack, hasel_probe):
    stack = hasel_stack('kit', preset='fig3_viscous', parameters={'waveform': 'constant'})
    states = hasel_probe.record(stack.topic('joint_states'), JointState, keep=1)
    hasel_probe.spin_until(lambda: states and states[-1].effort[0] == 6000.0, 60.0)
    stack.processes['plant'].send_signal(signal.SIGKILL)
"""
"""A downstream test that leaves the actuator at 6 kV: the teardown must fail it."""


def run_pytest(directory, name, text):
    """Write ``text`` to ``directory/name`` and run pytest on it as a fresh session."""
    (directory / name).write_text(text)
    return subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                           name], cwd=directory, capture_output=True, text=True, timeout=300)


def test_the_documented_example_passes(repo, install_tree, tmp_path):
    # A session of its own, in a directory without a conftest.py: the fixtures
    # come from the installed plugin's pytest11 entry point, as downstream.
    examples = MARKER.findall((repo / 'doc' / 'testing.md').read_text())
    assert [name for name, _ in examples] == ['test_hasel_example.py']
    result = run_pytest(tmp_path, *examples[0])
    assert result.returncode == 0, result.stdout + result.stderr
    assert '1 passed' in result.stdout


def test_the_teardown_fails_a_test_that_leaves_voltage_on(install_tree, tmp_path):
    result = run_pytest(tmp_path, 'test_left_on.py', FAILING)
    assert result.returncode == 1, result.stdout + result.stderr
    assert re.search(r'\b1 passed\b.* 1 error\b', result.stdout), result.stdout
    assert 'plant exited with status -9' in result.stdout
    # The command node's last 0 V may or may not reach the kit before the session
    # ends; the killed plant's 6 kV always stands.
    assert re.search(r'joint_states effort are \[(0\.0, )?6000\.0\] V, not 0 V',
                     result.stdout), result.stdout


def test_executables_are_found_through_the_ament_index(tmp_path, monkeypatch):
    empty, prefix = tmp_path / 'empty', tmp_path / 'prefix'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'hasel_ros').touch()
    (prefix / 'lib' / 'hasel_ros').mkdir(parents=True)
    (prefix / 'lib' / 'hasel_ros' / 'plant').touch()
    empty.mkdir()
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{empty}:{prefix}')
    assert executable('plant') == prefix / 'lib' / 'hasel_ros' / 'plant'
    with pytest.raises(FileNotFoundError, match="has no executable 'observer'"):
        executable('observer')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(empty))
    with pytest.raises(FileNotFoundError, match='no hasel_ros in AMENT_PREFIX_PATH'):
        executable('plant')


def test_a_held_domain_is_not_handed_out_again(tmp_path, monkeypatch):
    monkeypatch.setattr(domain, 'LOCK_DIRECTORY', tmp_path)
    monkeypatch.setattr(domain, 'DOMAINS', range(5, 7))
    first, first_lock = domain.claim_domain()
    second, second_lock = domain.claim_domain()
    assert {first, second} == {5, 6}
    with pytest.raises(domain.DomainsExhausted, match='all 2 ROS domains are held'):
        domain.claim_domain()
    first_lock.close()
    assert domain.claim_domain()[0] == first
    second_lock.close()


def test_consecutive_claims_rotate_through_the_domains(tmp_path, monkeypatch):
    # A freed domain is handed out again only after every other one.
    monkeypatch.setattr(domain, 'LOCK_DIRECTORY', tmp_path)
    monkeypatch.setattr(domain, 'DOMAINS', range(5, 8))
    monkeypatch.setattr(domain, '_next_start', None)
    claimed = []
    for _ in range(6):
        number, lock = domain.claim_domain()
        claimed.append(number)
        lock.close()
    assert sorted(claimed[:3]) == [5, 6, 7] and claimed[3:] == claimed[:3]


def fixture_names(path):
    """Return the names of the functions decorated with pytest.fixture in ``path``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef) and any(
                'fixture' in ast.unparse(decorator) for decorator in node.decorator_list):
            names.add(node.name)
    return names


def test_plugin_fixtures_do_not_clash_with_ours(repo):
    plugin = fixture_names(repo / 'hasel_ros' / 'testing' / 'plugin.py')
    assert plugin == {'hasel_domain', 'hasel_probe', 'hasel_stack'}
    ours = set().union(*(fixture_names(path) for path in (repo / 'test').glob('*.py')))
    assert 'ros_domain' in ours and not plugin & ours
