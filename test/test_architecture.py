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
The layers of doc/architecture.md, read off the source with ast.

Low to high: settings and parallel; model; analysis; control; hardware, safety and
the loop's transport; config and the plant's loop (in a thread or a process of its
own); cli and nodes; testing.  A module imports only from its own layer or lower
ones, the package's imports have no circle, no class is over 250 lines, no function
over 60, and only cli imports dask.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / 'hasel_ros'

LAYERS = {
    'settings': 0, 'parallel': 0,
    'model': 1,
    'analysis': 2, 'sensing': 2,
    'control': 3,
    'hardware': 4, 'safety': 4, 'loop_transport': 4,
    'config': 5, 'plant_loop': 5, 'sample_span': 5, 'sampler': 5, 'loop_process': 5,
    'loop_changes': 5,
    'cli': 6, 'nodes': 6,
    'testing': 7,
}
"""The layer of each subpackage or top-level module of hasel_ros."""

MAX_CLASS_LINES = 250
MAX_FUNCTION_LINES = 60


def modules():
    """Return {dotted name: path} of every module of hasel_ros."""
    found = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
        found['.'.join(parts).removesuffix('.__init__')] = path
    return found


def layer(name):
    """Return the layer of module ``name`` (hasel_ros itself: the top)."""
    parts = name.split('.')
    return LAYERS[parts[1]] if len(parts) > 1 else max(LAYERS.values())


def imported(path, name):
    """Return the hasel_ros modules that the module ``name`` at ``path`` imports."""
    known = modules()
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            base = node.module
            if node.level:          # relative imports
                base = '.'.join(name.split('.')[:-node.level] + [node.module])
            names.add(base)
            names.update(f'{base}.{alias.name}' for alias in node.names
                         if f'{base}.{alias.name}' in known)
    return {imported for imported in names
            if imported.split('.')[0] == 'hasel_ros' and imported in known}


def test_every_module_has_a_layer():
    assert {name.split('.')[1] for name in modules() if '.' in name} <= set(LAYERS)


@pytest.mark.parametrize('name', sorted(modules()))
def test_nothing_imports_from_a_higher_layer(name):
    path = modules()[name]
    upward = sorted(other for other in imported(path, name) if layer(other) > layer(name))
    assert not upward, f'{name} (layer {layer(name)}) imports {upward}'


def test_the_imports_have_no_circle():
    graph = {name: imported(path, name) - {name} for name, path in modules().items()}
    # a package imports its submodules' names only through them: drop package -> child edges
    graph = {name: {other for other in edges if not other.startswith(name + '.')}
             for name, edges in graph.items()}
    done, stack = set(), []

    def visit(node):
        if node in stack:
            raise AssertionError('import circle: ' + ' -> '.join(stack[stack.index(node):]
                                                                 + [node]))
        if node in done:
            return
        stack.append(node)
        for other in sorted(graph.get(node, ())):
            visit(other)
        stack.pop()
        done.add(node)

    for name in sorted(graph):
        visit(name)


CLUSTER_PACKAGES = ('dask', 'distributed')
"""What only the tools (hasel_ros/cli/) may import: the library takes any Executor."""


def test_nothing_in_the_library_imports_dask():
    found = []
    for name, path in modules().items():
        if name.startswith('hasel_ros.cli.') or name == 'hasel_ros.cli':
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([alias.name for alias in node.names] if isinstance(node, ast.Import) else
                     [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            found += [f'{name}: {imported}' for imported in names
                      if imported.split('.')[0] in CLUSTER_PACKAGES]
    assert not found, found


def test_classes_and_functions_stay_small():
    too_long = []
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            lines = getattr(node, 'end_lineno', 0) - getattr(node, 'lineno', 0) + 1
            if isinstance(node, ast.ClassDef) and lines > MAX_CLASS_LINES or isinstance(
                    node, (ast.FunctionDef, ast.AsyncFunctionDef)) and lines > MAX_FUNCTION_LINES:
                too_long.append(f'{name}.{node.name}: {lines} lines')
    assert not too_long, too_long
