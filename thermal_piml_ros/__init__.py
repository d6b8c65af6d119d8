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
thermal_piml_ros: fast physics-informed spacecraft surface-temperature predictions.

Subpackages, lowest layer first (``docs/architecture.md``): :mod:`.common`,
:mod:`.geometry`, :mod:`.radiation`, :mod:`.physics`, :mod:`.models`, :mod:`.learning`,
:mod:`.estimation` (the core, which imports no ROS), then :mod:`.node` (rclpy),
:mod:`.training` (offline data and training) and :mod:`.cli` (the ``thermal-piml``
commands).
"""
import importlib.util as _util
import pathlib as _pathlib
import sys as _sys

__version__ = '0.1.0'

# The repository keeps training/ at its top level; setup.py installs it as
# thermal_piml_ros/training. In a source checkout, map the name onto that folder.
_HERE = _pathlib.Path(__file__).resolve().parent
_CHECKOUT_TRAINING = _HERE.parent / 'training'
if not (_HERE / 'training').is_dir() and (_CHECKOUT_TRAINING / '__init__.py').is_file():
    _spec = _util.spec_from_file_location(
        f'{__name__}.training', _CHECKOUT_TRAINING / '__init__.py',
        submodule_search_locations=[str(_CHECKOUT_TRAINING)])
    _sys.modules[_spec.name] = _util.module_from_spec(_spec)
    _spec.loader.exec_module(_sys.modules[_spec.name])
