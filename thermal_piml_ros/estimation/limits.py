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
Surface limit levels (REP-107: OK / WARN / ERROR / STALE) and the limit check.

Per surface: ERROR when any node is outside ``[min_k, max_k]``, WARN when any node is
within ``warn_margin_k`` of a limit, OK otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import pathlib
from typing import Mapping, Sequence

from thermal_piml_ros.common.safe_read import load_yaml, read_text

# REP-107 / diagnostic_msgs levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}


@dataclass(frozen=True)
class SurfaceLimits:
    """Operating limits of one surface, K."""

    min_k: float
    max_k: float
    warn_margin_k: float = 0.0

    def problem(self) -> str | None:
        """Why these limits are invalid, or None."""
        vals = (self.min_k, self.max_k, self.warn_margin_k)
        if not all(math.isfinite(v) for v in vals):
            return 'limits must be finite'
        if self.min_k < 0:
            return f'min_k must be >= 0 K, got {self.min_k:g}'
        if not self.max_k > self.min_k:
            return f'max_k ({self.max_k:g} K) must be > min_k ({self.min_k:g} K)'
        if self.warn_margin_k < 0:
            return f'warn_margin_k must be >= 0, got {self.warn_margin_k:g}'
        if 2 * self.warn_margin_k >= self.max_k - self.min_k:
            return (f'warn_margin_k ({self.warn_margin_k:g} K) must be less than half of '
                    f'max_k - min_k ({self.max_k - self.min_k:g} K)')
        return None


@dataclass(frozen=True)
class LimitCheck:
    """Result of the limit check of one surface."""

    surface: str
    level: int
    message: str
    min_k: float
    max_k: float
    mean_k: float
    limits: SurfaceLimits


def limit_level(t_min: float, t_max: float, lim: SurfaceLimits) -> tuple:
    """(level, message) of a surface whose nodes span [t_min, t_max] K."""
    if not (math.isfinite(t_min) and math.isfinite(t_max)):
        return ERROR, 'non-finite temperature in the estimate'
    if t_max > lim.max_k:
        return ERROR, f'above max limit: {t_max:.2f} K > {lim.max_k:.2f} K'
    if t_min < lim.min_k:
        return ERROR, f'below min limit: {t_min:.2f} K < {lim.min_k:.2f} K'
    if t_max > lim.max_k - lim.warn_margin_k:
        return WARN, (f'within {lim.warn_margin_k:g} K of max limit: {t_max:.2f} K '
                      f'(max {lim.max_k:.2f} K)')
    if t_min < lim.min_k + lim.warn_margin_k:
        return WARN, (f'within {lim.warn_margin_k:g} K of min limit: {t_min:.2f} K '
                      f'(min {lim.min_k:.2f} K)')
    return OK, f'within limits: {t_min:.2f}..{t_max:.2f} K in [{lim.min_k:.2f}, {lim.max_k:.2f}] K'


def check_limits(names: Sequence[str], mins, maxs, means,
                 limits: Mapping[str, SurfaceLimits]) -> list:
    """One :class:`LimitCheck` per surface (surfaces without limits are skipped)."""
    out = []
    for name, lo, hi, mean in zip(names, mins, maxs, means):
        lim = limits.get(name)
        if lim is None:
            continue
        level, msg = limit_level(float(lo), float(hi), lim)
        out.append(LimitCheck(name, level, msg, float(lo), float(hi), float(mean), lim))
    return out


#: The node's ``default_limits.*`` defaults (node/parameters.py), for surfaces a params
#: file does not list.
DEFAULT_LIMITS = SurfaceLimits(173.15, 373.15, 10.0)


def limits_from_params_file(path, surface_names: Sequence[str]) -> dict:
    """
    Read {surface: SurfaceLimits} from a node params file, without ROS.

    The file is keyed ``thermal_estimator`` or a ``/**`` wildcard, then
    ``ros__parameters``: ``default_limits`` and ``limits.<surface>``. Bad content raises
    ``ValueError`` with one line naming the key.
    """
    p = pathlib.Path(path)
    doc = load_yaml(read_text(p, 'params file'), f'params file {p}')
    params = None
    if isinstance(doc, dict):
        for key, value in doc.items():
            if str(key).split('/')[-1] in ('thermal_estimator', '**') and isinstance(value, dict):
                params = value.get('ros__parameters')
                break
    if not isinstance(params, dict):
        raise ValueError(f'params file {p}: no "/**: ros__parameters:" (or '
                         f'"thermal_estimator: ros__parameters:") section')
    fields = ('min_k', 'max_k', 'warn_margin_k')

    def read(where: str, group, base: SurfaceLimits) -> SurfaceLimits:
        if group is None:
            return base
        if not isinstance(group, dict):
            raise ValueError(f'params file {p}: {where} must be a mapping')
        values = []
        for f in fields:
            v = group.get(f, getattr(base, f))
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f'params file {p}: {where}.{f} must be a number, got {v!r}')
            values.append(float(v))
        lim = SurfaceLimits(*values)
        problem = lim.problem()
        if problem:
            raise ValueError(f'params file {p}: {where}: {problem}')
        return lim
    default = read('default_limits', params.get('default_limits'), DEFAULT_LIMITS)
    groups = params.get('limits') or {}
    if not isinstance(groups, dict):
        raise ValueError(f'params file {p}: limits must be a mapping')
    unknown = sorted(set(groups) - set(surface_names))
    if unknown:
        raise ValueError(f'params file {p}: limits.{unknown[0]}: unknown surface')
    return {s: read(f'limits.{s}', groups.get(s), default) for s in surface_names}
