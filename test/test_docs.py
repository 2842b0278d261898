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

"""doc/: the generated parameter tables are those of the code."""

import importlib.util
import re

import pytest


@pytest.fixture(scope='module')
def parameter_table(repo):
    """Import tools/parameter_table.py."""
    spec = importlib.util.spec_from_file_location('parameter_table',
                                                  repo / 'tools' / 'parameter_table.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_interface_holds_the_current_parameter_tables(repo, parameter_table):
    path = repo / 'doc' / 'interface.md'
    text = path.read_text()
    assert text == parameter_table.replace_between_markers(text, parameter_table.tables()), (
        'doc/interface.md: the parameter tables are out of date; run '
        'python tools/parameter_table.py --write doc/interface.md')


def test_the_tables_name_every_parameter_once_per_node(parameter_table):
    tables = parameter_table.tables()
    for node, table in parameter_table.NODES.items():
        own = tables.split(f'`{node}`, besides')[1].split('\n\n`')[0]
        for name in table:
            shared = name in parameter_table.ACTUATOR
            assert own.count(f'| `{name}` |') == (0 if shared else 1), (node, name)
    for name in parameter_table.ACTUATOR:
        assert tables.count(f'| `{name}` |') == 1, name


def anchors(path):
    """Return the anchors of a markdown page's headings, as GitHub makes them."""
    found, counts = set(), {}
    for line in path.read_text().splitlines():
        heading = re.match(r'^#{1,6} (.*)$', line)
        if not heading:
            continue
        slug = re.sub(r'[^\w\- ]', '', heading.group(1).strip().lower()).replace(' ', '-')
        counts[slug] = counts.get(slug, -1) + 1
        found.add(slug if not counts[slug] else f'{slug}-{counts[slug]}')
    return found


def test_every_link_between_the_pages_reaches_a_file_and_its_heading(repo):
    pages = [repo / 'README.md', *sorted((repo / 'doc').glob('*.md'))]
    broken = []
    for page in pages:
        text = re.sub(r'^```.*?^```', '', page.read_text(), flags=re.S | re.M)
        for target in re.findall(r'\]\(([^)\s]+)\)', text):
            if re.match(r'^[a-z]+:', target):
                continue                                    # http:, https:, mailto:
            name, _, anchor = target.partition('#')
            linked = (page.parent / name).resolve() if name else page
            if not linked.exists():
                broken.append(f'{page.name}: {target} (no such file)')
            elif anchor and linked.suffix == '.md' and anchor not in anchors(linked):
                broken.append(f'{page.name}: {target} (no such heading)')
    assert not broken, '\n'.join(broken)
