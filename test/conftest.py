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
Shared test setup: the installed package, JAX settings, a private on-disk cache, fixtures.

The fixtures serve both test trees (``test/unit``: no ROS process; ``test/ros``: real nodes).

The tests import ``thermal_piml_ros`` as installed by ``scripts/setup.sh`` (the
``training/`` folder installs as ``thermal_piml_ros.training``), so the session stops
at once when that installation is older than this checkout.
"""
import os
import pathlib

from hypothesis import settings
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent

# One cache for the whole test session (view factors are ray traced once, then reused).
os.environ.setdefault('THERMAL_PIML_CACHE', str(ROOT / 'build' / 'test-cache'))

import thermal_piml_ros  # noqa: E402
from thermal_piml_ros.common.jax_setup import configure_jax  # noqa: E402

configure_jax()

# Hypothesis: CI (CI=true) draws the same examples every run, so a run fails only on a
# change, not on a new random draw; other runs explore (a failure found there becomes an
# example test, e.g. test_td_export.test_header_names_with_line_breaks_...).
settings.register_profile('ci', derandomize=True, print_blob=True)
if os.environ.get('CI') == 'true':
    settings.load_profile('ci')


def _stale_modules() -> list:
    installed = pathlib.Path(thermal_piml_ros.__file__).parent
    pairs = [(ROOT / 'thermal_piml_ros', installed), (ROOT / 'training', installed / 'training')]
    stale = []
    for src, dst in pairs:
        for f in src.rglob('*.py'):
            twin = dst / f.relative_to(src)
            if not twin.is_file() or twin.read_bytes() != f.read_bytes():
                stale.append(str(f.relative_to(ROOT)))
    return stale


def pytest_sessionstart(session):
    if pathlib.Path(thermal_piml_ros.__file__).parent == ROOT / 'thermal_piml_ros':
        return      # run from the checkout itself (python -m pytest): nothing can be stale
    stale = _stale_modules()
    if stale:
        pytest.exit(f'the installed thermal_piml_ros differs from this checkout ({stale[0]} and '
                    f'{len(stale) - 1} more): run scripts/setup.sh', returncode=3)


# ----------------------------------------------------------------------------- shared fixtures
# Functions that take arguments (plate_spacecraft(...), run_cli(...)) are in helpers.py.

@pytest.fixture(scope='session')
def sc():
    """Return the default spacecraft (``config/spacecraft.yaml``; frozen, so safe to share)."""
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    return load_spacecraft()


@pytest.fixture(scope='session')
def td_sc():
    """Return the small two-surface spacecraft of the TD fixtures (``test/fixtures/td``)."""
    from helpers import TD_SPACECRAFT

    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    return load_spacecraft(TD_SPACECRAFT)
