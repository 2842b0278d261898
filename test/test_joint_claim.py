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

"""The machine-wide joint locks of hasel_ros.nodes.joint_claim, without ROS."""

import subprocess
import sys

import pytest

from hasel_ros.nodes import joint_claim
from hasel_ros.nodes.joint_claim import MachineLocks


@pytest.fixture(autouse=True)
def lock_directory(tmp_path, monkeypatch):
    monkeypatch.setattr(joint_claim, 'LOCK_DIRECTORY', tmp_path / 'joints')
    return tmp_path / 'joints'


def test_a_joint_is_held_once_per_domain_and_topic():
    first = MachineLocks(5, '/a/joint_states')
    assert first.take(['x', 'y']) == ''
    assert MachineLocks(5, '/a/joint_states').take(['y', 'z']) == 'y'
    assert MachineLocks(6, '/a/joint_states').take(['x', 'y']) == ''
    assert MachineLocks(5, '/b/joint_states').take(['x', 'y']) == ''
    first.take(())
    assert MachineLocks(5, '/a/joint_states').take(['x', 'y']) == ''


def test_the_loser_of_a_race_takes_nothing_after_the_joint_it_lost():
    """In sorted order: the winner of the first joint in common gets the others too."""
    winner, loser = MachineLocks(5, '/t'), MachineLocks(5, '/t')
    assert winner.take(['b']) == ''
    assert loser.take(['c', 'b', 'a']) == 'b'           # holds 'a', never tried 'c'
    assert winner.take(['b', 'c']) == ''


def test_a_rename_moves_the_lock():
    plant = MachineLocks(5, '/t')
    plant.take(['old'])
    assert plant.take(['new']) == ''
    assert MachineLocks(5, '/t').take(['old']) == ''
    assert MachineLocks(5, '/t').take(['new']) == 'new'


def test_the_lock_goes_with_a_process_that_is_killed(lock_directory):
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time\n'
         'from hasel_ros.nodes import joint_claim\n'
         f'joint_claim.LOCK_DIRECTORY = joint_claim.Path({str(lock_directory)!r})\n'
         'locks = joint_claim.MachineLocks(5, "/t")\n'
         'print(locks.take(["x"]) or "held", flush=True)\n'
         'time.sleep(60)\n'], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'held'
        assert MachineLocks(5, '/t').take(['x']) == 'x'
    finally:
        holder.kill()
        holder.wait()
    assert MachineLocks(5, '/t').take(['x']) == ''
