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
pytest fixtures of the hasel_ros integration-test kit (entry point ``pytest11: hasel_ros``).

- ``hasel_domain``: the test's own ROS_DOMAIN_ID, with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, set in the environment of the
  test and of every process it starts; returns the id;
- ``hasel_probe``: a ``Probe`` on that domain (``record(topic)``,
  ``wait_for_topics(topics)``, ``spin_until(condition, timeout)``, ``node``);
- ``hasel_stack``: ``hasel_stack(namespace=..., preset=... or params=...,
  parameters={...}, nodes=('plant', 'command', 'observer') or ('bringup',),
  simulated_time=..., time_scale=...)`` starts a ``Stack`` of installed
  executables; at the end of the test each stack gets SIGINT and the test
  fails unless every process exits with status 0 (killed after
  STOP_TIMEOUT otherwise) and the last voltage_command and joint_states
  effort are 0 V.  Process logs go to the test's ``tmp_path``.

rclpy is imported only when a fixture is used, so the plugin costs a
ROS-free test session nothing.
"""

import pytest


@pytest.fixture
def hasel_domain(monkeypatch):
    """Return a ROS domain id that no other test on this machine holds; set it for processes."""
    from hasel_ros.testing.domain import claim_domain
    domain, lock = claim_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    yield domain
    lock.close()


@pytest.fixture
def hasel_probe(hasel_domain):
    """Yield a Probe: the test's own node on the test's domain."""
    from hasel_ros.testing.probe import Probe
    probe = Probe(hasel_domain)
    yield probe
    probe.close()


@pytest.fixture
def hasel_stack(hasel_probe, tmp_path):
    """Return a function that starts a Stack; every stack is stopped at 0 V after the test."""
    from hasel_ros.testing.stack import Stack
    stacks = []

    def start(namespace='', **options):
        """Start a Stack in ``namespace``; options as Stack takes them."""
        log_directory = tmp_path / f'stack{len(stacks)}'
        log_directory.mkdir()
        stacks.append(Stack(hasel_probe, log_directory, namespace=namespace, **options))
        return stacks[-1]
    yield start
    failures = []
    for stack in reversed(stacks):
        try:
            stack.stop()
        except AssertionError as error:
            failures.append(str(error))
    assert not failures, '\n'.join(failures)
