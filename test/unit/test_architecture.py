# Copyright 2026 thermal_piml_ros developers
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
The package's architecture, checked on its source files.

No import cycles, a core that imports no ROS, and the layer rule. ``docs/architecture.md``
cites the tables below.

The import graph is built with :mod:`ast` from every module under ``thermal_piml_ros/``
and ``training/`` (installed as ``thermal_piml_ros.training``: ``training/x.py`` is
``thermal_piml_ros.training.x``). Every import statement counts, also those inside
functions, classes, ``try`` and ``if TYPE_CHECKING`` blocks; relative imports are
resolved. Imports made at run time by ``importlib.import_module(name)`` are not seen (the
CLI, the top layer, loads its subcommands that way).
"""
from __future__ import annotations

import ast
from collections import deque
import dataclasses
import pathlib

from helpers import REPO_ROOT
import pytest

PACKAGE = 'thermal_piml_ros'

#: The layer of each subpackage of ``thermal_piml_ros``. A module may import from its own
#: subpackage and from lower layers only; ``node`` and ``training`` share layer 7, so
#: neither may import the other. The top-level ``thermal_piml_ros/__init__.py`` is exempt.
LAYERS = {
    'common': 0,
    'geometry': 1,
    'radiation': 2,
    'physics': 3,
    'models': 4,
    'learning': 5,
    'estimation': 6,
    'node': 7,
    'training': 7,
    'cli': 8,
}

#: The core: subpackages that import no ROS, no training code, no node and no CLI.
CORE = ('common', 'geometry', 'radiation', 'physics', 'models', 'learning', 'estimation')

#: ROS, by top-level module name: these names, names starting with ``ROS_PREFIXES`` and
#: names ending with ``ROS_SUFFIXES`` (``rosbags`` is a plain Python library, not ROS).
ROS_MODULES = frozenset({'rclpy', 'rcl_interfaces', 'ament_index_python', 'builtin_interfaces',
                         'diagnostic_msgs', 'sensor_msgs', 'std_msgs',
                         'thermal_piml_interfaces'})
ROS_PREFIXES = ('rosidl', 'launch')
ROS_SUFFIXES = ('_msgs',)

#: Parts of the package the core must not import (nor anything below them).
CORE_FORBIDDEN = (f'{PACKAGE}.training', f'{PACKAGE}.node', f'{PACKAGE}.cli')

#: Where the modules' sources are: module-name prefix -> folder.
SOURCE_ROOTS = {PACKAGE: REPO_ROOT / 'thermal_piml_ros',
                f'{PACKAGE}.training': REPO_ROOT / 'training'}


# ============================================================================ the checker

@dataclasses.dataclass(frozen=True)
class Module:
    name: str
    source: str
    is_package: bool = False
    path: str = '<memory>'


@dataclasses.dataclass(frozen=True)
class Import:
    importer: str
    imported: str
    line: int

    def __str__(self) -> str:
        return f'{self.importer} imports {self.imported} (line {self.line})'


def discover_modules(roots: dict) -> dict:
    """Return {module name: Module} for every ``*.py`` file under each root folder."""
    modules = {}
    for prefix, root in roots.items():
        for f in sorted(pathlib.Path(root).rglob('*.py')):
            parts = f.relative_to(root).with_suffix('').parts
            if '__pycache__' in parts:
                continue
            is_package = parts[-1] == '__init__'
            if is_package:
                parts = parts[:-1]
            name = '.'.join((prefix,) + parts)
            if name in modules:
                raise AssertionError(f'module {name} found twice: {modules[name].path}, {f}')
            modules[name] = Module(name, f.read_text(), is_package, str(f))
    return modules


def modules_from_sources(sources: dict) -> dict:
    """Modules from ``{name: source}``; a name ending in ``.__init__`` is a package."""
    out = {}
    for name, source in sources.items():
        is_package = name.endswith('.__init__')
        name = name.removesuffix('.__init__')
        out[name] = Module(name, source, is_package)
    return out


def module_imports(module: Module, known) -> list:
    """
    Every import statement of ``module`` as Import(importer, imported module, line).

    ``from X import n`` imports the module ``X.n`` when that is a module of ``known``,
    else ``X`` (a name defined in X, or an external module).
    """
    tree = ast.parse(module.source, filename=module.path)
    package = module.name if module.is_package else module.name.rpartition('.')[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [Import(module.name, alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split('.') if package else []
                if node.level - 1 >= len(parts):
                    raise AssertionError(f'{module.path}:{node.lineno}: relative import '
                                         f'beyond the top-level package in {module.name}')
                base = '.'.join(parts[:len(parts) - (node.level - 1)])
                base = f'{base}.{node.module}' if node.module else base
            else:
                base = node.module
            for alias in node.names:
                candidate = f'{base}.{alias.name}'
                found.append(Import(module.name, candidate if candidate in known else base,
                                    node.lineno))
    return sorted(found, key=lambda i: (i.line, i.imported))


def import_graph(modules: dict) -> dict:
    """Return {module name: [Import, ...]} for every module (external imports included)."""
    known = set(modules)
    return {name: module_imports(m, known) for name, m in modules.items()}


@dataclasses.dataclass(frozen=True)
class Cycle:
    path: tuple            # (m0, m1, ..., m0)
    lines: tuple           # lines[k]: the line of path[k] that imports path[k + 1]
    members: tuple         # the whole strongly connected component

    def __str__(self) -> str:
        if len(self.path) == 2:
            return f'import cycle: {self.path[0]} imports itself (line {self.lines[0]})'
        steps = ' -> '.join(f'{m} (line {n})' for m, n in zip(self.path, self.lines))
        text = f'import cycle: {steps} -> {self.path[-1]}'
        if len(self.members) > len(self.path) - 1:
            text += f' [all in the cycle group: {", ".join(self.members)}]'
        return text


def find_cycles(graph: dict) -> list:
    """One shortest Cycle per strongly connected group of modules that import each other."""
    edges = {m: {} for m in graph}
    for m, imports in graph.items():
        for imp in imports:
            if imp.imported in edges:
                edges[m].setdefault(imp.imported, imp.line)
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def strong(v):                                  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            groups.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    cycles = []
    for group in groups:
        start = group[0]
        if len(group) == 1 and start not in edges[start]:
            continue
        inside = set(group)
        parent = {}
        queue = deque([start])
        while queue:                                # shortest way back to start
            v = queue.popleft()
            if start in edges[v]:
                break
            for w in sorted(edges[v]):
                if w in inside and w not in parent and w != start:
                    parent[w] = v
                    queue.append(w)
        back = [v]                                  # v imports start: walk back to it
        while back[-1] != start:
            back.append(parent[back[-1]])
        path = back[::-1] + [start]
        cycles.append(Cycle(tuple(path), tuple(edges[a][b] for a, b in zip(path, path[1:])),
                            tuple(group)))
    return cycles


def subpackage(name: str):
    """'geometry' for thermal_piml_ros.geometry.mesh; None for the top-level package."""
    parts = name.split('.')
    return parts[1] if parts[0] == PACKAGE and len(parts) > 1 else None


def is_internal(name: str) -> bool:
    return name == PACKAGE or name.startswith(PACKAGE + '.')


def is_ros(name: str) -> bool:
    top = name.split('.')[0]
    return top in ROS_MODULES or top.startswith(ROS_PREFIXES) or top.endswith(ROS_SUFFIXES)


def core_violations(graph: dict) -> list:
    """List the imports of ROS, training, node or cli by a module of a core subpackage."""
    bad = []
    for importer, imports in sorted(graph.items()):
        if subpackage(importer) not in CORE:
            continue
        for imp in imports:
            name = imp.imported
            if is_ros(name) or any(name == f or name.startswith(f + '.')
                                   for f in CORE_FORBIDDEN):
                bad.append(imp)
    return bad


def modules_outside_the_layers(graph: dict) -> list:
    """Modules (other than the top-level package) whose subpackage has no layer."""
    return sorted(m for m in graph if m != PACKAGE and subpackage(m) not in LAYERS)


def layer_violations(graph: dict) -> list:
    """
    List (Import, reason) for every import that breaks the layer rule.

    That is every import of a module of the package from a higher or equal layer than the
    importer's (its own subpackage excepted).
    """
    bad = []
    for importer, imports in sorted(graph.items()):
        own = subpackage(importer)
        if importer == PACKAGE or own not in LAYERS:
            continue                                # exempt / reported on its own
        for imp in imports:
            if not is_internal(imp.imported) or imp.imported == PACKAGE:
                continue
            theirs = subpackage(imp.imported)
            if theirs == own:
                continue
            if theirs not in LAYERS:
                bad.append((imp, f'{theirs!r} is in no layer'))
            elif LAYERS[theirs] >= LAYERS[own]:
                bad.append((imp, f'{own} (layer {LAYERS[own]}) may not import {theirs} '
                                 f'(layer {LAYERS[theirs]})'))
    return bad


# ============================================================================ the package

@pytest.fixture(scope='module')
def graph():
    return import_graph(discover_modules(SOURCE_ROOTS))


def test_the_graph_covers_every_subpackage_and_the_training_code(graph):
    assert {subpackage(m) for m in graph} - {None} == set(LAYERS)
    assert {PACKAGE, f'{PACKAGE}.node.estimator_node', f'{PACKAGE}.training.bags',
            f'{PACKAGE}.cli.main'} <= set(graph)
    assert sum(len(imports) for imports in graph.values()) > 100


def test_package_has_no_import_cycles(graph):
    cycles = find_cycles(graph)
    assert not cycles, '\n'.join(map(str, cycles))


def test_core_subpackages_import_no_ros_training_node_or_cli(graph):
    bad = core_violations(graph)
    assert not bad, 'the core imports ROS / training / node / cli:\n' + '\n'.join(map(str, bad))


def test_every_module_lies_in_a_layer(graph):
    outside = modules_outside_the_layers(graph)
    assert not outside, f'modules in no layer of LAYERS: {outside}'


def test_modules_import_only_their_own_or_lower_layers(graph):
    bad = layer_violations(graph)
    assert not bad, 'layer rule broken:\n' + '\n'.join(f'{imp}: {why}' for imp, why in bad)


# ============================================================================ the checker can fail

def fabricated(sources: dict) -> dict:
    """
    Return the import graph of in-memory modules.

    {'geometry.a': source} is module thermal_piml_ros.geometry.a; a name ending in
    ``__init__`` is a package.
    """
    return import_graph(modules_from_sources({f'{PACKAGE}.{k}': v for k, v in sources.items()}))


def test_checker_reports_a_two_module_cycle_made_inside_a_function():
    g = fabricated({'geometry.a': 'import numpy\nfrom . import b\n',
                    'geometry.b': 'def f():\n    from thermal_piml_ros.geometry.a import x\n',
                    'geometry.c': 'from .a import y\n'})
    cycles = find_cycles(g)
    assert len(cycles) == 1
    a, b = f'{PACKAGE}.geometry.a', f'{PACKAGE}.geometry.b'
    assert cycles[0].path == (a, b, a) and cycles[0].lines == (2, 2)
    assert str(cycles[0]) == f'import cycle: {a} (line 2) -> {b} (line 2) -> {a}'


def test_checker_reports_a_self_import_and_a_three_module_cycle():
    g = fabricated({'common.x': 'import thermal_piml_ros.common.x\n',
                    'physics.p': 'from ..physics import q\n',
                    'physics.q': 'from . import r\n',
                    'physics.r': 'from thermal_piml_ros.physics.p import solve\n'})
    paths = sorted(c.path for c in find_cycles(g))
    x, p, q, r = (f'{PACKAGE}.{m}' for m in ('common.x', 'physics.p', 'physics.q', 'physics.r'))
    assert paths == [(x, x), (p, q, r, p)]
    assert f'import cycle: {x} imports itself (line 1)' in map(str, find_cycles(g))


def test_checker_reports_an_upward_import_with_its_line():
    g = fabricated({'physics.solver': ('import numpy\n\n\n'
                                       'def f():\n    from ..models import base\n'),
                    'physics.ok': 'from thermal_piml_ros.common.constants import SIGMA\n',
                    'models.base': 'from thermal_piml_ros.physics import solver\n',
                    'common.constants': 'SIGMA = 5.67e-8\n'})
    bad = layer_violations(g)
    assert [(i.importer, i.imported, i.line) for i, _ in bad] == [
        (f'{PACKAGE}.physics.solver', f'{PACKAGE}.models.base', 5)]
    assert 'physics (layer 3) may not import models (layer 4)' in bad[0][1]


def test_checker_reports_node_and_training_importing_each_other():
    g = fabricated({'node.n': 'from thermal_piml_ros.training import bags\n',
                    'training.bags': 'from thermal_piml_ros.node.n import Node\n',
                    'training.tool': 'from thermal_piml_ros.estimation.limits import OK\n',
                    'estimation.limits': 'OK = 0\n',
                    'cli.main': 'from ..node import n\n'})
    bad = sorted((i.importer, i.imported) for i, _ in layer_violations(g))
    assert bad == [(f'{PACKAGE}.node.n', f'{PACKAGE}.training.bags'),
                   (f'{PACKAGE}.training.bags', f'{PACKAGE}.node.n')]


def test_checker_reports_ros_training_and_cli_imports_in_the_core_only():
    g = fabricated({
        'estimation.e': ('import rclpy\nfrom std_msgs.msg import Header\n'
                         'def f():\n    import launch_ros.actions\n'
                         '    from rosidl_runtime_py import convert\n'
                         '    from geometry_msgs.msg import Point\n'
                         '    from thermal_piml_ros.training import bags\n'
                         '    from thermal_piml_ros import cli\n'
                         'import rosbags.rosbag2\nimport numpy\n'),
        'training.bags': 'import rclpy\n', 'cli.__init__': '', 'node.n': 'import rclpy\n'})
    bad = [(i.imported, i.line) for i in core_violations(g)]
    assert bad == [('rclpy', 1), ('std_msgs.msg', 2), ('launch_ros.actions', 4),
                   ('rosidl_runtime_py', 5), ('geometry_msgs.msg', 6),
                   (f'{PACKAGE}.training.bags', 7), (f'{PACKAGE}.cli', 8)]


def test_checker_reports_a_module_outside_the_layers():
    g = fabricated({'__init__': 'from . import stray\n', 'stray': '', 'common.ok': ''})
    assert modules_outside_the_layers(g) == [f'{PACKAGE}.stray']
    assert layer_violations(g) == []                    # the top-level package is exempt


def test_discovery_maps_training_files_into_the_package(tmp_path):
    files = {'pkg/__init__.py': '', 'pkg/common/__init__.py': '',
             'pkg/common/io.py': 'from . import __name__ as n\n',
             'training/__init__.py': '', 'training/bags.py': 'from .. import common\n',
             'training/evaluation/__init__.py': 'from .metrics import mae\n',
             'training/evaluation/metrics.py': 'from ..bags import read\nfrom ... import node\n',
             'training/presets/default.yaml': 'x: 1\n'}
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    modules = discover_modules({PACKAGE: tmp_path / 'pkg',
                                f'{PACKAGE}.training': tmp_path / 'training'})
    t = f'{PACKAGE}.training'
    assert sorted(modules) == [PACKAGE, f'{PACKAGE}.common', f'{PACKAGE}.common.io', t,
                               f'{t}.bags', f'{t}.evaluation', f'{t}.evaluation.metrics']
    g = import_graph(modules)
    assert [i.imported for i in g[f'{t}.evaluation.metrics']] == [f'{t}.bags', PACKAGE]
    assert [i.imported for i in g[f'{t}.evaluation']] == [f'{t}.evaluation.metrics']
    assert [i.imported for i in g[f'{t}.bags']] == [f'{PACKAGE}.common']
    assert [i.imported for i in g[f'{PACKAGE}.common.io']] == [f'{PACKAGE}.common']
