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
package.xml: a valid manifest that declares every dependency the code imports.

Every top-level module imported by the package (``thermal_piml_ros/``, ``training/``,
``launch/``) that is neither the standard library nor the package itself maps to its
rosdep key in ``IMPORT_KEYS`` and must be a run dependency (``<depend>`` or
``<exec_depend>``); a module imported only by ``test/`` or ``scripts/`` may be any
dependency. An imported module with no entry fails the test: add it to ``IMPORT_KEYS``
and its key to package.xml. A declared key that nothing imports must be in
``NOT_IMPORTED`` with the reason.
"""
import ast
import re
import sys

from catkin_pkg.package import parse_package
from helpers import REPO_ROOT
import pytest

#: Top-level import name -> rosdep key (a ROS package name, or a rosdistro key).
IMPORT_KEYS = {
    'ament_flake8': 'ament_flake8',
    'ament_index_python': 'ament_index_python',
    'ament_pep257': 'ament_pep257',
    'builtin_interfaces': 'builtin_interfaces',
    'diagnostic_msgs': 'diagnostic_msgs',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy',
    'rosgraph_msgs': 'rosgraph_msgs',
    'sensor_msgs': 'sensor_msgs',
    'std_msgs': 'std_msgs',
    'thermal_piml_interfaces': 'thermal_piml_interfaces',
    'catkin_pkg': 'python3-catkin-pkg',
    'distributed': 'python3-distributed-pip',
    'hypothesis': 'python3-hypothesis',
    'jax': 'python3-jax-pip',
    'matplotlib': 'python3-matplotlib',
    'mpl_toolkits': 'python3-matplotlib',
    'numpy': 'python3-numpy',
    'pytest': 'python3-pytest',
    'rosbags': 'python3-rosbags-pip',
    'scipy': 'python3-scipy',
    'threadpoolctl': 'python3-threadpoolctl-pip',
    'torch': 'python3-torch',
    'tqdm': 'python3-tqdm',
    'yaml': 'python3-yaml',
}

#: Declared keys that no import statement names, and why they are declared.
NOT_IMPORTED = {
    'ament_copyright': 'the copyright check of the ament_python template (no wheel here: '
                       'test/unit/test_ament_lint.py checks what it checks)',
    'python3-flake8': 'ament_flake8 runs flake8 (test/unit/test_ament_lint.py)',
    'python3-pytest-timeout': 'pytest plugin (pytest.ini: timeout)',
    'python3-colcon-common-extensions': 'test/ros/test_colcon_build.py runs colcon',
}

#: The package's own top-level modules (and the tests' helper modules).
FIRST_PARTY = {'thermal_piml_ros', 'helpers', 'conftest'}
RUNTIME_DIRS = ('thermal_piml_ros', 'training', 'launch')
TEST_DIRS = ('test', 'scripts')


def imported_modules(source: str) -> set:
    """Return the top-level names of the absolute imports in ``source``."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def third_party_imports(dirs) -> dict:
    """Return {top-level module: first file importing it} over the .py files in ``dirs``."""
    found = {}
    for d in dirs:
        for path in sorted((REPO_ROOT / d).rglob('*.py')):
            rel = str(path.relative_to(REPO_ROOT))
            for name in imported_modules(path.read_text()):
                if name not in sys.stdlib_module_names and name not in FIRST_PARTY:
                    found.setdefault(name, rel)
    return found


def undeclared(imports: dict, declared: set) -> list:
    """Return one line per import whose key is unknown or not in ``declared``."""
    problems = []
    for name, where in sorted(imports.items()):
        key = IMPORT_KEYS.get(name)
        if key is None:
            problems.append(f'{name} (imported by {where}) has no rosdep key in IMPORT_KEYS')
        elif key not in declared:
            problems.append(f'{name} (imported by {where}): {key} is not declared')
    return problems


@pytest.fixture(scope='module')
def package():
    return parse_package(str(REPO_ROOT / 'package.xml'))


def run_keys(package) -> set:
    return {d.name for d in package.build_export_depends + package.exec_depends}


def all_keys(package) -> set:
    return run_keys(package) | {d.name for d in package.build_depends + package.test_depends}


def test_manifest_is_valid_and_licensed(package):
    package.validate()
    assert package.package_format == 3
    assert package.name == 'thermal_piml_ros'
    assert [str(lic) for lic in package.licenses] == ['Apache-2.0']
    setup_py = (REPO_ROOT / 'setup.py').read_text()
    assert re.search(r"license='Apache-2\.0'", setup_py)
    assert f"version='{package.version}'" in setup_py
    text = (REPO_ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'END OF TERMS AND CONDITIONS' in text
    assert package.exports[0].tagname == 'build_type'
    assert package.exports[0].content == 'ament_python'


def test_every_runtime_import_is_a_run_dependency(package):
    assert not undeclared(third_party_imports(RUNTIME_DIRS), run_keys(package))


def test_every_test_import_is_declared(package):
    assert not undeclared(third_party_imports(TEST_DIRS), all_keys(package))


def test_every_declared_dependency_is_used(package):
    used = set(IMPORT_KEYS.values()) | set(NOT_IMPORTED)
    assert sorted(all_keys(package) - used) == []


def test_no_retired_or_invented_keys(package):
    # python3-threadpoolctl is not a rosdep key (issue 11); a pip-only package takes the
    # rosdistro convention python3-<name>-pip.
    keys = all_keys(package)
    assert 'python3-threadpoolctl' not in keys
    for name in ('jax', 'threadpoolctl', 'distributed', 'rosbags'):
        assert IMPORT_KEYS[name] == f'python3-{name}-pip' and IMPORT_KEYS[name] in keys


def test_pip_keys_are_documented(package):
    doc = (REPO_ROOT / 'docs' / 'ros_node.md').read_text()
    missing = [k for k in sorted(all_keys(package)) if k.endswith('-pip') and f'`{k}`' not in doc]
    assert missing == []


def test_the_checker_finds_undeclared_imports():
    source = ('import os\nimport numpy.linalg\nfrom rclpy.node import Node\n'
              'from . import sibling\n'
              'def f():\n    try:\n        import foo_bar\n    except ImportError:\n'
              '        pass\n')
    names = imported_modules(source)
    assert names == {'os', 'numpy', 'rclpy', 'foo_bar'}
    imports = dict.fromkeys(names - {'os'}, 'x.py')
    problems = undeclared(imports, {'python3-numpy'})
    assert problems == ['foo_bar (imported by x.py) has no rosdep key in IMPORT_KEYS',
                        'rclpy (imported by x.py): rclpy is not declared']
