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
Option presets of the data commands: ``presets/default.yaml`` and ``presets/quick.yaml``.

The default preset is the one place where the defaults of ``generate``, ``reference``
and ``dataset`` are written; ``--quick`` overrides some of them. Options given on the
command line win over both (:func:`thermal_piml_ros.cli.common.resolve`).
"""
from __future__ import annotations

import pathlib

import yaml

PRESET_DIR = pathlib.Path(__file__).resolve().parent / 'presets'


def load_preset(name: str) -> dict:
    """
    Load the preset ``name`` as {command: {option: value}}.

    A missing or broken file is an error.
    """
    path = PRESET_DIR / f'{name}.yaml'
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f'preset {path}: {exc.strerror or exc}') from None
    except yaml.YAMLError:
        raise ValueError(f'preset {path}: not valid YAML') from None
    if not isinstance(data, dict):
        raise ValueError(f'preset {path}: must be a mapping of command -> options')
    return data


def preset_options(command: str, quick: bool = False) -> dict:
    """Return the default options of ``command``, with the quick preset's on top when ``quick``."""
    out = dict(load_preset('default').get(command) or {})
    if quick:
        out.update(load_preset('quick').get(command) or {})
    return out
