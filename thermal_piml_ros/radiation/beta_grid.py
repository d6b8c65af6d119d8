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
Orbit loads at any beta without a ray-tracing stall: a beta grid with interpolation.

The per-beta loads table of :mod:`.cache` costs about 1.2 s of ray tracing (and 4.8 MB)
for the shipped spacecraft. A :class:`BetaGrid` computes those tables once, at the grid
betas ``-90, -90 + step, ..., 90`` (stored in the radiation disk cache like any other
table), and serves every other beta by interpolating the sunlit solar and albedo loads
linearly in beta between the two neighbouring grid tables; the eclipse is still
evaluated exactly at the requested beta and angle. At a grid beta the loads are the
table's own. :meth:`BetaGrid.install` makes :func:`.cache.orbit_loads` and
:func:`.cache.loads_at` use the grid for that spacecraft (a ROS node does this at start).

Interpolation error (``DEFAULT_STEP_DEG`` = 2 deg, the shipped spacecraft, measured with
:func:`interpolation_error` at betas 1, 3, 5, 41, 43, 45 against the direct
computation): per dense node at most 0.43 W, 9 % of the largest node load (rms 0.014 W,
99th percentile 0.025 W; the largest errors sit at moving shadow edges); the spacecraft
total at most 1.9 W of about 1,900 W (0.1 %). That is the size of the error the 1-deg
orbit-angle table already has between whole degrees (0.34 W max, 0.011 W rms at beta
40). For a surface without shadows (solar ``~ cos`` of the sun angle) the error is below
``step^2 / 8`` (radians) of the node's peak load.
"""
from __future__ import annotations

from dataclasses import dataclass
import logging
import math
import threading
import time

import numpy as np

from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.radiation import cache

DEFAULT_STEP_DEG = 2.0
log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class BlendedTable:
    """
    Loads table at an off-grid beta: ``(1 - w) lo + w hi`` of two grid tables.

    Evaluated lazily per angle (nothing of size (361, N) is stored).
    """

    lo: object
    hi: object
    w: float
    beta: float

    @property
    def earth_ir(self) -> np.ndarray:
        return (1.0 - self.w) * self.lo.earth_ir + self.w * self.hi.earth_ir

    @property
    def f_earth(self) -> np.ndarray:
        return self.lo.f_earth

    def interpolate(self, angles: np.ndarray):
        return self._blend(self.lo.interpolate(angles), self.hi.interpolate(angles))

    def at_angle(self, theta: float):
        return self._blend(self.lo.at_angle(theta), self.hi.at_angle(theta))

    def _blend(self, lo, hi):
        (s0, a0), (s1, a1) = lo, hi
        return (1.0 - self.w) * s0 + self.w * s1, (1.0 - self.w) * a0 + self.w * a1


class BetaGrid:
    """
    The loads tables of ``sc`` at ``step_deg`` spacing over [-90, 90] deg.

    And the interpolated loads in between (see the module docstring).
    """

    def __init__(self, sc: Spacecraft, step_deg: float = DEFAULT_STEP_DEG,
                 n_rays: int | None = None, seed: int = 0):
        step = float(step_deg)
        if not math.isfinite(step) or step <= 0 or step > 90:
            raise ValueError(f'beta grid step must be within (0, 90] deg, got {step_deg!r}')
        k = round(180.0 / step)
        if abs(k * step - 180.0) > 1e-9:
            raise ValueError(f'beta grid step must divide 180 deg, got {step_deg!r}')
        self.sc = sc
        self.step = step
        self.n_rays, self.seed = n_rays, seed
        self.betas = np.round(-90.0 + step * np.arange(k + 1), 9)

    def bracket(self, beta: float) -> tuple:
        """(beta_lo, beta_hi, w): beta = (1 - w) beta_lo + w beta_hi, both on the grid."""
        pos = (float(beta) + 90.0) / self.step
        i = min(max(int(math.floor(pos)), 0), len(self.betas) - 2)
        w = pos - i
        return float(self.betas[i]), float(self.betas[i + 1]), w

    def on_grid(self, beta: float) -> bool:
        return bool(np.any(np.abs(self.betas - float(beta)) <= 1e-9))

    def table(self, beta: float):
        """Return the loads table at ``beta``: the grid's own at a grid beta, else a blend."""
        if self.on_grid(beta):
            return cache.exact_table(self.sc, beta, self.n_rays, self.seed)
        lo, hi, w = self.bracket(beta)
        return BlendedTable(cache.exact_table(self.sc, lo, self.n_rays, self.seed),
                            cache.exact_table(self.sc, hi, self.n_rays, self.seed), w, beta)

    def _provide(self, beta: float):
        return None if self.on_grid(beta) else self.table(beta)

    def install(self) -> 'BetaGrid':
        """Serve :func:`.cache.orbit_loads` / :func:`.cache.loads_at` of ``sc`` from the grid."""
        cache.set_table_provider(self.sc, self._provide, self.n_rays, self.seed)
        return self

    def uninstall(self) -> None:
        cache.set_table_provider(self.sc, None, self.n_rays, self.seed)

    def missing(self) -> list:
        """Return the grid betas whose table is not in the disk cache yet."""
        return [float(b) for b in self.betas
                if not cache.table_on_disk(self.sc, b, self.n_rays, self.seed)]

    def fill(self, stop: threading.Event | None = None, load: bool = True) -> dict:
        """
        Compute the missing grid tables (into the disk cache), then load the grid.

        With ``load`` it brings the grid into memory as far as the cache limit allows. Stops
        early when ``stop`` is set. Returns {'computed': n, 'loaded': n, 'seconds': s}.
        """
        t0 = time.perf_counter()
        missing = self.missing()
        if missing:
            log.info('beta grid of %s: computing %d of %d tables (step %g deg)',
                     self.sc.name, len(missing), len(self.betas), self.step)
        computed = loaded = 0
        for b in missing:
            if stop is not None and stop.is_set():
                break
            cache.exact_table(self.sc, b, self.n_rays, self.seed)
            computed += 1
        if load:
            budget = cache._MEMORY['limit']
            for b in self.betas:
                if stop is not None and stop.is_set():
                    break
                if cache.memory_usage()[1] + 5e6 > budget:
                    break
                cache.exact_table(self.sc, float(b), self.n_rays, self.seed)
                loaded += 1
        seconds = time.perf_counter() - t0
        log.info('beta grid of %s ready: %d tables computed, %d in memory, %.1f s',
                 self.sc.name, computed, loaded, seconds)
        return {'computed': computed, 'loaded': loaded, 'seconds': seconds}


def interpolation_error(grid: BetaGrid, betas) -> dict:
    """
    Compare the grid loads with the direct per-beta computation at ``betas``.

    Over all orbit angles of the table, sunlit: {'max_W', 'rms_W', 'p99_W', 'total_max_W'}
    (per dense node, and of the spacecraft total). Computes the direct tables (about 1.2 s
    each, uncached ones).
    """
    diffs, totals = [], []
    angles = np.arange(360) * cache.TABLE_STEP_DEG
    for beta in betas:
        s_g, a_g = grid.table(beta).interpolate(angles)
        s_d, a_d = cache.exact_table(grid.sc, beta, grid.n_rays, grid.seed).interpolate(angles)
        d = (s_g + a_g) - (s_d + a_d)
        diffs.append(d.ravel())
        totals.append(np.abs(d.sum(axis=1)))
    d = np.abs(np.concatenate(diffs))
    return {'max_W': float(d.max()), 'rms_W': float(np.sqrt(np.mean(d ** 2))),
            'p99_W': float(np.quantile(d, 0.99)),
            'total_max_W': float(np.concatenate(totals).max())}
