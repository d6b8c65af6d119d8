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
The physics floor's refinement: the dense mesh on a surface whose load the floor cannot place.

The physics floor (:mod:`.piml`) solves a request outside the training data at a coarse
*base* nodalization (LF's). Its coarse cells hold each cell's power as if spread evenly over
the cell, so a load concentrated inside a cell (30 W on a 2 x 2 patch of dense nodes) is
smeared, and the surface's hot spot is missed by tens of K.

**Misplaced load** of surface ``s`` at the base nodalization (:func:`misplaced_load`): the
power that would have to move for every base cell to hold its power evenly,

    m_s = 1/2 sum_{i in s} |Q_i - (B D Q)_i|    (W)

with ``D`` the flux-preserving load down-sampler and ``B`` the spread of each cell's power
back over its dense nodes by area. It is 0 for a load uniform within every base cell.

**The rule** (:class:`FloorRefinement`, fitted on the training split): a surface whose
misplaced load lies above ``REFINE_FACTOR`` x its largest over the training split plus
``REFINE_MARGIN_W`` is solved at the dense count, the other surfaces at the base. The
orbit's own loads (shadow edges included) are the training split's, so they refine
nothing; an instrument spread by area misplaces nothing. The rule reads the loads only:
a hot spot in the start state alone does not refine (the floor then smears it as LF does).
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy import sparse
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.resampling import load_downsampler

REFINEMENT_VERSION = 1
REFINE_FACTOR = 1.5           # x the training split's largest misplaced load of the surface
REFINE_MARGIN_W = 1.0         # W added to that limit (a surface that never had a load)
WARM_REFINED = 2              # warm-up builds the networks of up to this many refined surfaces


def spread_back(sc: Spacecraft, nodalization: tuple) -> np.ndarray:
    """Return the (N, n) map from coarse cell powers to dense node powers, even by area."""
    D = load_downsampler(sc, tuple(nodalization))
    # equal node areas within a surface: a node's share of a cell is its overlap fraction
    return (D / D.sum(axis=1, keepdims=True)).T


def resampling_maps(sc: Spacecraft, nodalization: tuple) -> tuple:
    """Return (D, B) of :func:`misplaced_load` as sparse matrices (few nonzeros per node)."""
    return (sparse.csr_matrix(load_downsampler(sc, tuple(nodalization))),
            sparse.csr_matrix(spread_back(sc, nodalization)))


def misplaced_load(sc: Spacecraft, nodalization: tuple, Q, maps=None) -> np.ndarray:
    """
    Return the (M, S) misplaced load (W) of dense loads ``Q`` (M, N) at ``nodalization``.

    See the module docstring; ``maps``: :func:`resampling_maps` when precomputed.
    """
    Q = np.atleast_2d(np.asarray(Q, float))
    D, B = resampling_maps(sc, nodalization) if maps is None else maps
    back = np.asarray((B @ (D @ Q.T))).T
    return 0.5 * np.add.reduceat(np.abs(Q - back), sc.dense_offsets[:-1], axis=1)


class FloorRefinement:
    """
    Which surfaces the physics floor solves at the dense count (module docstring).

    :param base: the floor's base nodalization (the one fitted at).
    :param train_max_w: (S,) the largest misplaced load per surface over the training split.
    """

    def __init__(self, sc: Spacecraft, base, train_max_w, n_fit: int = 0,
                 factor: float = REFINE_FACTOR, margin_w: float = REFINE_MARGIN_W):
        self.sc = sc
        self.base = sc.check_nodalization(base)
        self.train_max_w = np.asarray(train_max_w, float)
        self.factor, self.margin_w = float(factor), float(margin_w)
        self.n_fit = int(n_fit)
        S = len(sc.surfaces)
        if self.train_max_w.shape != (S,) or not np.isfinite(self.train_max_w).all() or \
                (self.train_max_w < 0).any():
            raise ValueError(f'floor refinement: train_max_w must be {S} finite values >= 0')
        if not (np.isfinite(self.factor) and self.factor >= 1.0 and
                np.isfinite(self.margin_w) and self.margin_w >= 0.0):
            raise ValueError(f'floor refinement: factor must be >= 1 and margin_w >= 0, got '
                             f'{self.factor!r}, {self.margin_w!r}')
        self.limit_w = self.factor * self.train_max_w + self.margin_w
        self.dense = np.asarray(sc.dense_nodalization, np.int64)
        self._maps = resampling_maps(sc, self.base)

    @classmethod
    def fit(cls, sc: Spacecraft, base, Q) -> 'FloorRefinement':
        """Fit on the training split's dense loads ``Q`` (M, N) W at the base nodalization."""
        m = misplaced_load(sc, tuple(base), Q)
        if len(m) == 0 or not np.isfinite(m).all():
            raise ValueError(f'floor refinement: needs finite training loads, got {len(m)} rows')
        return cls(sc, base, m.max(axis=0), len(m))

    def misplaced(self, Q) -> np.ndarray:
        """Return the (M, S) misplaced load of ``Q`` (M, N) at the base nodalization, W."""
        return misplaced_load(self.sc, self.base, Q, maps=self._maps)

    def refine(self, Q) -> tuple:
        """
        Return ((M, S) int floor nodalizations, (M, S) bool refined) for loads ``Q`` (M, N).

        A refined surface has the dense count, every other the base count.
        """
        refined = self.misplaced(Q) > self.limit_w
        nod = np.where(refined, self.dense, np.asarray(self.base, np.int64))
        return nod, refined

    def warm_nodalizations(self, max_refined: int = WARM_REFINED) -> list:
        """Return the base with every set of up to ``max_refined`` surfaces refined (warm-up)."""
        out = []
        for k in range(1, max_refined + 1):
            for surfaces in itertools.combinations(range(len(self.base)), k):
                nod = list(self.base)
                for s in surfaces:
                    nod[s] = int(self.dense[s])
                out.append(tuple(nod))
        return out

    # ------------------------------------------------------------------ storage
    def to_dict(self) -> dict:
        """Return the plain dict stored in a checkpoint (``floor_refinement``)."""
        return {'version': REFINEMENT_VERSION, 'measure': 'misplaced load at the base, W',
                'base': list(self.base), 'train_max_w': self.train_max_w.tolist(),
                'factor': self.factor, 'margin_w': self.margin_w, 'n_fit': self.n_fit}

    @classmethod
    def from_dict(cls, d, sc: Spacecraft) -> 'FloorRefinement':
        """Rebuild from :meth:`to_dict` output (ValueError, one line, when it does not fit)."""
        if not isinstance(d, dict) or d.get('version') != REFINEMENT_VERSION:
            raise ValueError(f'floor refinement: not version {REFINEMENT_VERSION} data')
        try:
            return cls(sc, d['base'], d['train_max_w'], int(d.get('n_fit', 0)),
                       float(d['factor']), float(d['margin_w']))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'floor refinement: bad data ({type(exc).__name__}: {exc})') \
                from None
