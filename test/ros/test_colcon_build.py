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
A colcon workspace built from this repository, and the installed node started from it.

The checkout's files (those git tracks or would add: ``git ls-files --cached --others
--exclude-standard``; CI runs on a fresh clone, so that is the clone) are copied into
``<ws>/src/thermal_piml_ros`` and built with the command docs/ros_node.md gives
(``colcon build --base-paths src src/thermal_piml_ros/interfaces``). With the PyPI ROS
wheels (ament_cmake in this venv) the build gets what that setup needs: the venv on
``AMENT_PREFIX_PATH`` / ``CMAKE_PREFIX_PATH`` / ``PATH``, ``Python3_EXECUTABLE`` = this
Python, and the wheels' CMake include paths already rewritten (scripts/setup.sh runs
scripts/fix_ros_cmake_paths.py). The install space is then sourced (``install/setup.bash``;
the venv is not chained into it, so it is appended to ``AMENT_PREFIX_PATH`` as the docs
say) and used: the package and its training code come from the install space (no
top-level ``training`` package), ``thermal-piml generate`` finds the interface ``.msg``
files through the ament index, and the INSTALLED ``thermal_estimator`` answers a
prediction and publishes ``/diagnostics``.
"""
import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import time

from helpers import REPO_ROOT
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(900)]

VENV = pathlib.Path(sys.prefix)
#: ROS from PyPI wheels in this venv (else a sourced /opt/ros/jazzy provides it).
WHEELS = (VENV / 'share' / 'ament_cmake').is_dir()
PKG = 'thermal_piml_ros'
IFACE = 'thermal_piml_interfaces'
COLCON_BUILD = ['colcon', 'build', '--base-paths', 'src', f'src/{PKG}/interfaces',
                '--event-handlers', 'console_direct-', '--cmake-args', '-DBUILD_TESTING=OFF']
PY_DIR = f'python{sys.version_info.major}.{sys.version_info.minor}'

PROBE = """
import json
import thermal_piml_ros
from ament_index_python.packages import get_package_share_directory
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.training import bags
print(json.dumps({'package': thermal_piml_ros.__file__, 'msg_dir': str(bags.msg_dir()),
                  'spacecraft': str(shipped('config', 'spacecraft.yaml')),
                  'sensor_msgs': get_package_share_directory('sensor_msgs')}))
"""


def copy_checkout(dest: pathlib.Path) -> int:
    """Copy the files git tracks or would add (working-tree content) to ``dest``."""
    out = subprocess.run(['git', '-C', str(REPO_ROOT), 'ls-files', '-z', '--cached',
                          '--others', '--exclude-standard'],
                         capture_output=True, check=True).stdout.decode()
    n = 0
    for rel in filter(None, out.split('\0')):
        src = REPO_ROOT / rel
        if src.is_file() and not src.is_symlink():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
            n += 1
    return n


def prepend(env: dict, name: str, *paths) -> None:
    old = [p for p in env.get(name, '').split(os.pathsep) if p]
    env[name] = os.pathsep.join([str(p) for p in paths] + old)


def build_env() -> dict:
    """Return the environment of the build: this one, plus the venv prefix for the wheels."""
    env = dict(os.environ)
    if WHEELS:
        prepend(env, 'AMENT_PREFIX_PATH', VENV)
        prepend(env, 'CMAKE_PREFIX_PATH', VENV)
        prepend(env, 'PATH', VENV / 'bin')
    return env


def install_env(ws: pathlib.Path, domain_id: int) -> dict:
    """
    Return the environment after ``source install/setup.bash``, with local DDS.

    For the wheels, the venv is appended to ``AMENT_PREFIX_PATH`` after sourcing.
    """
    base = dict(os.environ)
    script = 'source install/setup.bash'
    if WHEELS:          # a fresh shell: nothing of the build's prefix paths
        for name in ('AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH'):
            base.pop(name, None)
        script += f' && export AMENT_PREFIX_PATH="$AMENT_PREFIX_PATH:{VENV}"'
    out = subprocess.run(['bash', '-c', script + ' && env -0'], cwd=ws, env=base,
                         capture_output=True, check=True).stdout.decode()
    env = dict(line.split('=', 1) for line in out.split('\0') if '=' in line)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain_id),
               PYTHONUNBUFFERED='1')
    env.pop('ROS_LOCALHOST_ONLY', None)
    return env


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Return the workspace, built with colcon (fails with the build's log tail)."""
    if WHEELS:
        stale = [p.name for p in (VENV / 'share').glob('*/cmake/*.cmake')
                 if '/opt/python/cp311-cp311' in p.read_text(errors='replace')]
        assert not stale, (f'{len(stale)} CMake files of the ROS wheels still name the '
                           'build machine include paths: run scripts/fix_ros_cmake_paths.py')
    ws = tmp_path_factory.mktemp('colcon_ws')
    assert copy_checkout(ws / 'src' / PKG) > 50
    cmd = COLCON_BUILD + ([f'-DPython3_EXECUTABLE={sys.executable}'] if WHEELS else [])
    env = build_env()
    assert shutil.which('colcon', path=env['PATH']), 'colcon is not installed ' \
        '(colcon-common-extensions, requirements.txt)'
    t0 = time.monotonic()
    r = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=800)
    seconds = time.monotonic() - t0
    print(f'colcon build: {seconds:.1f} s')
    assert r.returncode == 0, f'colcon build failed:\n{(r.stdout + r.stderr)[-4000:]}'
    return ws


@pytest.fixture(scope='module')
def env(workspace, ros_domain_id):
    return install_env(workspace, ros_domain_id)


def test_install_space_layout(workspace):
    install = workspace / 'install'
    site = install / PKG / 'lib' / PY_DIR / 'site-packages'
    top = sorted(p.name for p in site.iterdir())
    assert PKG in top
    assert all(name.startswith(PKG) for name in top), top     # no top-level training
    assert (site / PKG / 'training' / 'bags.py').is_file()
    assert (site / PKG / 'training' / 'presets' / 'quick.yaml').is_file()
    for script in ('thermal_estimator', 'thermal-piml'):
        assert os.access(install / PKG / 'lib' / PKG / script, os.X_OK), script
    share = install / PKG / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    for rel in ('package.xml', 'config/thermal_estimator.yaml', 'config/spacecraft.yaml',
                'launch/thermal_estimator.launch.py', 'models/piml_a.pt'):
        assert (share / PKG / rel).is_file(), rel
    assert (install / IFACE / 'share' / IFACE / 'msg' / 'ThermalState.msg').is_file()


def test_install_space_is_what_python_uses(workspace, env, tmp_path):
    r = subprocess.run([sys.executable, '-c', PROBE], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    install = workspace / 'install'
    assert pathlib.Path(got['package']).is_relative_to(install / PKG)
    assert pathlib.Path(got['msg_dir']) == install / IFACE / 'share' / IFACE / 'msg'
    assert pathlib.Path(got['spacecraft']).is_relative_to(install / PKG / 'share' / PKG)
    assert pathlib.Path(got['sensor_msgs']).is_dir()


def test_generate_from_the_install_space(workspace, env, tmp_path):
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    from thermal_piml_ros.training import bags
    spacecraft = workspace / 'src' / PKG / 'test' / 'fixtures' / 'td' / 'spacecraft.yaml'
    out = tmp_path / 'bags'
    cli = workspace / 'install' / PKG / 'lib' / PKG / 'thermal-piml'
    r = subprocess.run([str(cli), 'generate', '--spacecraft', str(spacecraft), '--orbits', '1',
                        '--cadence', '600', '--workers', '1', '--out', str(out)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    paths = bags.list_bags(out)
    assert len(paths) == 1
    rec = bags.read_orbit_bag(paths[0], n_dense=load_spacecraft(spacecraft).n_dense)
    assert len(rec) > 1 and rec.temperatures_k.min() > 0


def test_installed_node_serves(workspace, env, running_node, tmp_path):
    share = workspace / 'install' / PKG / 'share' / PKG
    script = workspace / 'install' / PKG / 'lib' / PKG / 'thermal_estimator'
    with running_node(env=env, executable=[str(script)], cwd=tmp_path,
                      params_file=share / 'config' / 'thermal_estimator.yaml') as (node, client):
        resp = client.call(model='lf', beta_deg=30.0, orbit_angle_deg=90.0)
        assert resp.success, resp.message
        assert resp.model == 'lf'
        assert len(resp.temperatures_k) > 0
        assert all(math.isfinite(t) and t > 0 for t in resp.temperatures_k)
        diags = client.wait_for(client.latest_diagnostics, 60, '/diagnostics of the node')
        assert any(name.startswith('thermal_estimator:') for name in diags)
        assert node.alive()
