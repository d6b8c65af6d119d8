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

"""Shipped files: the source checkout, then the install prefixes in ament index order."""
import sys

from thermal_piml_ros.common import paths


def _prefix(root, text):
    f = root / 'share' / paths.PACKAGE / 'config' / 'spacecraft.yaml'
    f.parent.mkdir(parents=True)
    f.write_text(text)
    return f


def test_an_overlay_on_ament_prefix_path_wins_over_sys_prefix(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, '_SOURCE_ROOT', tmp_path / 'no_checkout')
    venv = _prefix(tmp_path / 'venv', 'venv')
    overlay = _prefix(tmp_path / 'install', 'overlay')
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'venv'))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'install'))
    assert paths.shipped('config', 'spacecraft.yaml') == overlay
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path / "venv"}:{tmp_path / "install"}')
    assert paths.shipped('config', 'spacecraft.yaml') == venv
    monkeypatch.delenv('AMENT_PREFIX_PATH')
    assert paths.shipped('config', 'spacecraft.yaml') == venv


def test_the_source_checkout_comes_first(tmp_path, monkeypatch):
    src = tmp_path / 'checkout'
    (src / 'config').mkdir(parents=True)
    (src / 'config' / 'spacecraft.yaml').write_text('src')
    monkeypatch.setattr(paths, '_SOURCE_ROOT', src)
    _prefix(tmp_path / 'install', 'overlay')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'install'))
    assert paths.share_roots()[0] == src
    assert paths.shipped('config', 'spacecraft.yaml') == src / 'config' / 'spacecraft.yaml'
