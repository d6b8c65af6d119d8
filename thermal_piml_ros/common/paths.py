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

"""Where the shipped files (config/, models/) are: the source tree or the installed share/."""
from __future__ import annotations

import os
import pathlib
import sys

PACKAGE = 'thermal_piml_ros'
_SOURCE_ROOT = pathlib.Path(__file__).resolve().parent.parent


def share_roots() -> list:
    """Candidate roots, most specific first: the source checkout, then install prefixes."""
    roots = []
    if (_SOURCE_ROOT / 'config' / 'spacecraft.yaml').exists():
        roots.append(_SOURCE_ROOT)
    # Install prefixes in ament index order (a colcon install space overlays the venv),
    # then the interpreter's own prefix.
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) + [sys.prefix]
    for prefix in prefixes:
        if prefix:
            share = pathlib.Path(prefix) / 'share' / PACKAGE
            if share.is_dir() and share not in roots:
                roots.append(share)
    return roots or [_SOURCE_ROOT]


def shipped(*parts: str) -> pathlib.Path:
    """
    Return the path of a shipped file: the first root where it exists.

    Else where it would be in the first root. Example:
    ``shipped('config', 'spacecraft.yaml')``.
    """
    for root in share_roots():
        p = root.joinpath(*parts)
        if p.exists():
            return p
    return share_roots()[0].joinpath(*parts)


def cache_dir() -> pathlib.Path:
    """
    Return the on-disk cache folder (view factors, orbit loads).

    $THERMAL_PIML_CACHE (``~`` expanded) or ~/.cache/<pkg>.
    """
    env = os.environ.get('THERMAL_PIML_CACHE')
    return pathlib.Path(env).expanduser() if env else pathlib.Path.home() / '.cache' / PACKAGE
