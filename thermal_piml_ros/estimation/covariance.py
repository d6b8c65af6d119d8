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
The estimate's covariance: one full block per surface (:class:`SurfaceCovariance`).

Nodes of one surface are correlated, nodes of different surfaces are not, so the dense
covariance is block diagonal with one ``(n_s, n_s)`` block per surface (at most 100 x 100
for the shipped spacecraft: 80 kB a block). The spatial structure is the Gaussian kernel
``rho_jk = exp(-d_jk^2 / (2 L^2))`` of the node distance ``d_jk`` (``L``: the correlation
length; ``L = 0``: the identity). The initial covariance is ``P0 * rho`` and process
noise adds ``q * dt * rho``, so every block stays symmetric positive semi-definite.

A point measurement of node ``k`` with variance ``R`` is a scalar Kalman update of its
surface's block ``P`` in the Joseph form, which keeps the block symmetric positive
semi-definite in floating point (the plain ``P - K c^T`` loses that after many updates):

    c = P[:, k],   S = c_k + R,   K = c / S
    P <- (I - K e_k^T) P (I - K e_k^T)^T + R K K^T

Because the kernel, the initial covariance and every update share that structure, the
gains of repeated readings of one sensor are ``rho_jk`` times the sensor node's own gain:
a neighbour moves by at most as much as the measured node, in the same direction, and
the measured node moves by ``c_k / S < 1`` of the innovation, so a sequence of readings
cannot drive any node past the range of its prior and the readings (no overshoot).
"""
from __future__ import annotations

import numpy as np


def kernel_blocks(positions: np.ndarray, slices, length_m: float) -> list:
    """Per surface, the (n_s, n_s) Gaussian correlation kernel of its node positions (m)."""
    out = []
    for sl in slices:
        p = positions[sl]
        d2 = np.sum((p[:, None, :] - p[None, :, :]) ** 2, axis=-1)
        if length_m > 0:
            rho = np.exp(-0.5 * d2 / (length_m * length_m))
        else:
            rho = np.eye(len(p))
        out.append(rho)
    return out


class SurfaceCovariance:
    """
    Block-diagonal covariance of the dense estimate, K^2 (see the module docstring).

    :param positions: (N, 3) dense node centres, m.
    :param slices: the dense slice of each surface (``Spacecraft.dense_slices()``).
    :param variance_k2: initial variance of every node.
    :param length_m: correlation length ``L``.
    :param min_variance_k2: lower bound of every node's variance.
    :param max_variance_k2: upper bound of every node's variance.
    """

    def __init__(self, positions, slices, variance_k2: float, length_m: float,
                 min_variance_k2: float = 1e-6, max_variance_k2: float = 1e4):
        self.positions = np.asarray(positions, float)
        self.slices = list(slices)
        self.min_variance_k2 = float(min_variance_k2)
        self.max_variance_k2 = float(max_variance_k2)
        n = self.positions.shape[0]
        self._surface = np.empty(n, int)
        self._local = np.empty(n, int)
        for s, sl in enumerate(self.slices):
            self._surface[sl] = s
            self._local[sl] = np.arange(sl.stop - sl.start)
        self._length_m = None
        self._rho: list = []
        self.reset(variance_k2, length_m)

    def kernels(self, length_m: float) -> list:
        """Return the correlation kernel blocks for ``length_m`` (cached for the last length)."""
        if length_m != self._length_m:
            self._rho = kernel_blocks(self.positions, self.slices, float(length_m))
            self._length_m = length_m
        return self._rho

    def reset(self, variance_k2: float, length_m: float) -> None:
        """Every block back to ``variance_k2 * rho``."""
        self.blocks = [float(variance_k2) * r for r in self.kernels(length_m)]

    def locate(self, node: int) -> tuple:
        """(surface index, index within the surface) of dense node ``node``."""
        return int(self._surface[node]), int(self._local[node])

    def diagonal(self) -> np.ndarray:
        """(N,) variance of every node, K^2."""
        return np.concatenate([np.diag(b) for b in self.blocks])

    def variance(self, node: int) -> float:
        s, j = self.locate(node)
        return float(self.blocks[s][j, j])

    def grow(self, amount_k2: float, length_m: float) -> None:
        """Process noise: add ``amount_k2 * rho`` to every block, then cap the variances."""
        if amount_k2 > 0:
            for b, r in zip(self.blocks, self.kernels(length_m)):
                b += amount_k2 * r
        self._bound()

    def inflate(self, node: int, amount_k2: float, length_m: float) -> None:
        """
        Add ``amount_k2 * rho`` to the block of ``node``'s surface.

        That surface's estimate is doubted as a whole, with the same spatial structure.
        """
        s, _ = self.locate(node)
        self.blocks[s] = self.blocks[s] + float(amount_k2) * self.kernels(length_m)[s]
        self._bound(s)

    def update(self, node: int, R: float) -> tuple:
        """
        Joseph-form update for a reading of ``node`` with variance ``R``.

        Returns (surface slice, gain (n_s,), innovation variance S). The caller moves the
        estimate of the surface by ``gain * innovation``.
        """
        s, j = self.locate(node)
        P = self.blocks[s]
        c = P[:, j].copy()
        S = float(c[j] + R)
        K = c / S
        A = P - np.outer(K, c)                 # (I - K e_j^T) P
        P_new = A - np.outer(A[:, j], K) + R * np.outer(K, K)
        self.blocks[s] = 0.5 * (P_new + P_new.T)
        self._bound(s)
        return self.slices[s], K, S

    def _bound(self, s: int | None = None) -> None:
        """
        Bring the variances into [min, max].

        Scale rows/columns down (D P D) above the cap, add to the diagonal below the floor;
        both keep a block PSD.
        """
        for i in (range(len(self.blocks)) if s is None else (s,)):
            b = self.blocks[i]
            d = np.diag(b).copy()
            if np.any(d > self.max_variance_k2):
                scale = np.sqrt(np.minimum(1.0, self.max_variance_k2 / np.maximum(d, 1e-300)))
                b *= scale[:, None] * scale[None, :]
                d = np.diag(b).copy()
            low = d < self.min_variance_k2
            if np.any(low):
                b[np.flatnonzero(low), np.flatnonzero(low)] += self.min_variance_k2 - d[low]
