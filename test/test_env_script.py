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

"""tools/env.sh, sourced into a user's shell: it sets the environment and leaves the shell be."""

import os
import shutil
import subprocess

REPORT = ('echo "alive $? $PWD $-"; echo "$HASEL_ROS_BIN"; echo "$AMENT_PREFIX_PATH"; '
          'command -v python')
"""Shell lines run after sourcing: status, directory, options, then the environment."""


def source(script, cwd):
    """Source ``script`` in a fresh bash at ``cwd``, in a bare environment; return the result."""
    bare = {'PATH': '/usr/bin:/bin', 'HOME': os.environ.get('HOME', str(cwd))}
    return subprocess.run(['bash', '-c', f'set +e; source "$1"; {REPORT}', 'bash', str(script)],
                          cwd=cwd, env=bare, capture_output=True, text=True, timeout=60)


def test_sourcing_sets_the_environment_and_the_shell_survives(repo, tmp_path):
    assert (repo / 'install' / 'setup.bash').is_file(), 'no install tree: run tools/setup.sh'
    result = source(repo / 'tools' / 'env.sh', tmp_path)
    status, binaries, prefixes, python = result.stdout.splitlines()
    alive, code, directory, options = status.split(' ')
    assert (alive, code, directory) == ('alive', '0', str(tmp_path)), result.stderr
    assert 'e' not in options and 'u' not in options
    assert binaries == str(repo / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros')
    assert (repo / 'install' / 'hasel_ros' / 'lib' / 'hasel_ros' / 'predict').is_file()
    assert {str(repo / 'install' / 'hasel_ros'), str(repo / '.venv')} <= set(prefixes.split(':'))
    assert python == str(repo / '.venv' / 'bin' / 'python')


def test_sourcing_before_the_build_fails_and_the_shell_survives(repo, tmp_path):
    checkout = tmp_path / 'checkout'
    (checkout / 'tools').mkdir(parents=True)
    shutil.copy(repo / 'tools' / 'env.sh', checkout / 'tools' / 'env.sh')
    result = source(checkout / 'tools' / 'env.sh', tmp_path)
    assert result.stdout.splitlines()[0].split(' ')[:3] == ['alive', '1', str(tmp_path)]
    assert 'run tools/setup.sh first' in result.stderr
