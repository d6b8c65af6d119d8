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

"""io_utils: atomic writes leave nothing half-written; patched_environ restores the environment."""
import os

import pytest

from thermal_piml_ros.common.io_utils import atomic_path, patched_environ, write_json_atomic


def test_atomic_path_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / 'out.json'
    write_json_atomic(target, {'a': 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('half')
            raise RuntimeError('interrupted')
    assert target.read_text().strip().startswith('{') and '"a": 1' in target.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.json']


def test_patched_environ_sets_unsets_and_restores(monkeypatch):
    monkeypatch.setenv('TPR_KEEP', 'old')
    monkeypatch.delenv('TPR_NEW', raising=False)
    with pytest.raises(KeyError):
        with patched_environ({'TPR_KEEP': None, 'TPR_NEW': 'set'}):
            assert 'TPR_KEEP' not in os.environ and os.environ['TPR_NEW'] == 'set'
            raise KeyError('restored even on an exception')
    assert os.environ['TPR_KEEP'] == 'old' and 'TPR_NEW' not in os.environ


def test_cache_dir_expands_a_home_relative_environment_variable(monkeypatch, tmp_path):
    from thermal_piml_ros.common.paths import cache_dir
    monkeypatch.setenv('HOME', str(tmp_path))
    monkeypatch.setenv('THERMAL_PIML_CACHE', '~/thermal-cache')
    assert cache_dir() == tmp_path / 'thermal-cache'
    monkeypatch.delenv('THERMAL_PIML_CACHE')
    assert cache_dir() == tmp_path / '.cache' / 'thermal_piml_ros'
