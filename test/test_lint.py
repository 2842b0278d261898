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

"""The ament_python template's lint tests: flake8 and pep257 rules (ruff), copyright."""

import subprocess
import sys

import pytest

LICENSE_LINES = ('# Copyright 2026 The hasel_ros authors',
                 '# Licensed under the Apache License, Version 2.0 (the "License");')


def python_sources(repo):
    tracked = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard',
                              '*.py'], cwd=repo, capture_output=True, text=True, check=True)
    return [repo / name for name in tracked.stdout.split()]


@pytest.mark.linter
def test_flake8_and_pep257_rules(repo):
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', str(repo)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.linter
def test_copyright_headers(repo):
    sources = python_sources(repo)
    assert sources
    missing = [str(path.relative_to(repo)) for path in sources
               if not all(line in path.read_text() for line in LICENSE_LINES)]
    assert not missing, f'no Apache-2.0 copyright header in {missing}'


@pytest.mark.linter
def test_the_license_file_is_the_apache_2_text_that_package_xml_and_setup_py_name(repo):
    text = (repo / 'LICENSE').read_text()
    assert text.lstrip().startswith('Apache License\n                           Version 2.0, '
                                    'January 2004\n')
    assert 'END OF TERMS AND CONDITIONS' in text and 'APPENDIX: How to apply' in text
    assert '<license>Apache-2.0</license>' in (repo / 'package.xml').read_text()
    assert "license='Apache-2.0'" in (repo / 'setup.py').read_text()
