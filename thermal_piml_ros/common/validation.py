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
Validators of the inputs every layer accepts: dense node vectors and orbit angles.

Each returns the checked value or raises ``ValueError`` with a one-line message that
names the input (``loads_w: non-finite value at dense node 12``).
"""
from __future__ import annotations

import math

import numpy as np


def check_dense(name: str, x, n_dense: int, *, kelvin: bool) -> np.ndarray:
    """``x`` as a float array (..., n_dense): finite, and non-negative when ``kelvin``."""
    try:
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f'{name}: must be an array of numbers') from None
    if x.ndim < 1 or x.shape[-1] != n_dense:
        raise ValueError(f'{name}: expected {n_dense} values (one per dense node), '
                         f'got {x.shape[-1] if x.ndim else "a scalar"}')
    if not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.isfinite(x).reshape(-1, n_dense).all(0))[0])
        raise ValueError(f'{name}: non-finite value at dense node {bad}')
    if kelvin and np.any(x < 0):
        bad = int(np.flatnonzero((x < 0).reshape(-1, n_dense).any(0))[0])
        raise ValueError(f'{name}: negative kelvin temperature at dense node {bad}')
    return x


def _float(value, name: str) -> float:
    """``float(value)`` (a huge integer becomes inf), else ValueError naming ``name``."""
    try:
        return float(value)
    except OverflowError:
        return math.inf
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {type(value).__name__}') from None


def check_beta(beta_deg, name: str = 'beta_deg') -> float:
    """Check the beta angle, deg: finite and within [-90, 90]."""
    b = _float(beta_deg, name)
    if not math.isfinite(b) or abs(b) > 90.0:
        raise ValueError(f'{name} must be within [-90, 90] deg, got {b:g}')
    return b


def check_orbit_angle(orbit_angle_deg, name: str = 'orbit_angle_deg') -> float:
    """Check the orbit angle, deg: finite; returned in [0, 360)."""
    a = _float(orbit_angle_deg, name)
    if not math.isfinite(a):
        raise ValueError(f'{name} must be finite, got {a:g}')
    a %= 360.0
    return 0.0 if a >= 360.0 else a      # -1e-200 % 360 rounds to 360.0
