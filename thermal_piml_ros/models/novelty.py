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
The novelty score: how far a (state, loads) request lies from the training data.

A request (dense start temperatures ``T0``, dense loads ``Q``) is described by
``4 S`` features (:func:`state_features`): per surface the min, max and mean start
temperature and the total absorbed load. :meth:`NoveltyScore.fit` standardizes them by
the training split's mean and std and whitens them by its covariance (eigenvalues
floored at :data:`EIGEN_FLOOR` x the largest): a Mahalanobis metric, in which loads or
temperatures that move against the way the orbit moves them together count, not only
their size. The **score** of a request is its whitened distance to the nearest training
sample (brute force over the training split), so it is 0 on a training sample.

**The decision rule** (:meth:`NoveltyScore.floor`, used by
:class:`~thermal_piml_ros.models.piml.PimlModel`):

* ``threshold``: the largest leave-one-out nearest-neighbour distance over the
  training split (how far the farthest training sample lies from all the others).
  A request whose score is above it is *outside the training data*: the PIML model
  then takes its physics floor (a fixed nodalization, no shift).
* ``shift_full``: the :data:`SHIFT_FULL_QUANTILE` quantile of the same leave-one-out
  distances. The PIML-AS shift is scaled by :meth:`NoveltyScore.shift_factor`: 1 up to
  ``shift_full``, linear down to 0 at ``threshold``, 0 beyond (the learned shift
  vanishes where the data never went).

Cost per request (one 830-node state of the default spacecraft; 2256 training
samples): about 50 us (features 11 us, whitening 2 us, nearest neighbour 17 us; timeit,
docs/learning.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from thermal_piml_ros.geometry.spacecraft import Spacecraft

NOVELTY_VERSION = 1
STD_FLOOR = 1e-6              # a feature that never varies in training: its std
EIGEN_FLOOR = 1e-3            # whitening: covariance eigenvalues floored at this x the largest
SHIFT_FULL_QUANTILE = 0.999   # leave-one-out quantile up to which the PIML-AS shift is whole


def state_features(sc: Spacecraft, T0, Q, offsets=None) -> np.ndarray:
    """
    Return (M, 4 S) features: per surface min, max, mean start temperature, total load.

    ``T0``, ``Q``: (M, N) dense K and W; ``offsets``: the dense surface offsets
    (default: from ``sc``).
    """
    T0 = np.atleast_2d(np.asarray(T0, float))
    Q = np.atleast_2d(np.asarray(Q, float))
    off = sc.dense_offsets if offsets is None else offsets
    start = off[:-1]
    return np.concatenate([np.minimum.reduceat(T0, start, axis=1),
                           np.maximum.reduceat(T0, start, axis=1),
                           np.add.reduceat(T0, start, axis=1) / np.diff(off),
                           np.add.reduceat(Q, start, axis=1)], axis=1)


@dataclass(frozen=True)
class FloorDecision:
    """What :meth:`NoveltyScore.floor` decides for B requests (arrays of shape (B,))."""

    score: np.ndarray
    outside: np.ndarray           # bool: score > threshold (the physics floor)
    shift_factor: np.ndarray      # in [0, 1]
    threshold: float
    # (B, S) bool: the surfaces the floor solves at the dense count (a row outside the
    # data only; models/floor_refinement.py), or None
    refined: np.ndarray | None = None


class NoveltyScore:
    """
    The fitted score and its thresholds (see the module docstring).

    :param mean, std: (F,) feature standardization.
    :param whiten: (F, F) whitening matrix (standardized features -> whitened).
    :param reference: (M, F) whitened training features.
    :param threshold: above it a request is outside the training data.
    :param shift_full: up to it the PIML-AS shift is whole.
    """

    def __init__(self, sc: Spacecraft, mean, std, whiten, reference, threshold: float,
                 shift_full: float, n_fit: int | None = None):
        self.offsets = sc.dense_offsets
        self.sc = sc
        self.mean = np.asarray(mean, float)
        self.std = np.asarray(std, float)
        self.whiten = np.asarray(whiten, float)
        self.reference = np.asarray(reference, float)
        self.threshold = float(threshold)
        self.shift_full = float(shift_full)
        self.n_fit = int(len(self.reference) if n_fit is None else n_fit)
        F = 4 * len(sc.surfaces)
        if self.mean.shape != (F,) or self.std.shape != (F,) or \
                self.whiten.shape != (F, F) or self.reference.ndim != 2 or \
                self.reference.shape[1] != F or len(self.reference) == 0:
            raise ValueError(f'novelty score: shapes do not fit {len(sc.surfaces)} surfaces '
                             f'({F} features)')
        arrays = (self.mean, self.std, self.whiten, self.reference)
        if not all(np.isfinite(a).all() for a in arrays) or not (self.std > 0).all():
            raise ValueError('novelty score: non-finite or zero-std values')
        if not 0.0 <= self.shift_full <= self.threshold < np.inf:
            raise ValueError(f'novelty score: thresholds must satisfy 0 <= shift_full '
                             f'<= threshold < inf, got {self.shift_full!r}, '
                             f'{self.threshold!r}')
        self._ref2 = np.einsum('ij,ij->i', self.reference, self.reference)

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(cls, sc: Spacecraft, T0, Q) -> 'NoveltyScore':
        """
        Fit the score on the training split: (M, N) dense start states ``T0`` (K), loads ``Q`` (W).

        The thresholds come from the leave-one-out nearest-neighbour distances of the
        same samples (module docstring).
        """
        f = state_features(sc, T0, Q)
        if len(f) < 2 or not np.isfinite(f).all():
            raise ValueError(f'novelty score: needs at least 2 finite training samples, got '
                             f'{len(f)}')
        mean = f.mean(axis=0)
        std = np.maximum(f.std(axis=0), STD_FLOOR)
        w, V = np.linalg.eigh(np.atleast_2d(np.cov(((f - mean) / std).T)))
        A = V / np.sqrt(np.maximum(w, EIGEN_FLOOR * max(float(w.max()), STD_FLOOR)))
        z = ((f - mean) / std) @ A
        d, _ = cKDTree(z).query(z, k=2)
        loo = d[:, 1]                       # the nearest other sample (0 for a duplicate)
        return cls(sc, mean, std, A, z, float(loo.max()),
                   float(np.quantile(loo, SHIFT_FULL_QUANTILE)), len(f))

    # ------------------------------------------------------------------ scoring
    def score(self, T0, Q) -> np.ndarray:
        """Return the (B,) scores of dense states ``T0`` (B, N) K and loads ``Q`` (B, N) W."""
        return self.score_features(state_features(self.sc, T0, Q, self.offsets))

    def score_features(self, f, chunk: int = 512) -> np.ndarray:
        """
        Return the (B,) scores of raw :func:`state_features` rows ``f`` (B, 4 S).

        Brute force (one (M, F) x (F, B) product; a k-d tree in 44 dimensions is slower for
        points far from the data): the nearest sample by the expanded squared distance,
        then its exact distance.
        """
        z = ((np.atleast_2d(np.asarray(f, float)) - self.mean) / self.std) @ self.whiten
        out = np.empty(len(z))
        for a in range(0, len(z), chunk):
            zc = z[a:a + chunk]
            near = np.argmin(self._ref2[:, None] - 2.0 * (self.reference @ zc.T), axis=0)
            out[a:a + chunk] = np.sqrt(np.sum((zc - self.reference[near]) ** 2, axis=1))
        return out

    def shift_factor(self, score) -> np.ndarray:
        """Return the PIML-AS shift factor of ``score``: 1 up to shift_full, 0 from threshold."""
        s = np.asarray(score, float)
        span = self.threshold - self.shift_full
        if span <= 0:
            return np.where(s > self.threshold, 0.0, 1.0)
        return np.minimum(np.maximum((self.threshold - s) / span, 0.0), 1.0)

    def floor(self, T0, Q) -> FloorDecision:
        """Return the floor decision of dense ``T0``, ``Q`` (B, N)."""
        s = self.score(T0, Q)
        out = s > self.threshold
        return FloorDecision(s, out, np.where(out, 0.0, self.shift_factor(s)), self.threshold)

    # ------------------------------------------------------------------ storage
    def to_dict(self) -> dict:
        """Return the plain dict stored in a checkpoint (``novelty``)."""
        return {'version': NOVELTY_VERSION, 'features': 'per-surface min/max/mean T0, total Q',
                'mean': self.mean.tolist(), 'std': self.std.tolist(),
                'whiten': self.whiten.tolist(), 'reference': self.reference.tolist(),
                'threshold': self.threshold, 'shift_full': self.shift_full,
                'shift_full_quantile': SHIFT_FULL_QUANTILE, 'n_fit': self.n_fit}

    @classmethod
    def from_dict(cls, d, sc: Spacecraft) -> 'NoveltyScore':
        """Rebuild from :meth:`to_dict` output (ValueError, one line, when it does not fit)."""
        if not isinstance(d, dict) or d.get('version') != NOVELTY_VERSION:
            raise ValueError(f'novelty score: not version {NOVELTY_VERSION} data')
        try:
            return cls(sc, d['mean'], d['std'], d['whiten'], d['reference'],
                       float(d['threshold']), float(d['shift_full']), d.get('n_fit'))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'novelty score: bad data ({type(exc).__name__}: {exc})') from None
