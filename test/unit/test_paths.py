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
