"""Code style (ament_flake8 settings: 99 columns) as a test."""
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent.parent      # test/unit/ -> repository


@pytest.mark.linter
def test_code_passes_flake8():
    r = subprocess.run([sys.executable, '-m', 'flake8', 'thermal_piml_ros', 'training', 'test',
                        'scripts'], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
