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
Moving fields between the dense mesh and a coarse nodalization.

Every map is a linear operator, precomputed once per nodalization as a matrix
(block-diagonal by surface) and cached:

* :func:`load_downsampler` -- the paper's flux-preserving area-overlap
  algorithm: each dense cell's power is split among the coarse cells it
  overlaps in proportion to the overlapping area, so every column sums to 1 and
  the total power of every surface is identical on every nodalization.
* :func:`temperature_downsampler` -- bilinear (2D) / linear (1D) interpolation
  of the dense cell-centre field at the coarse cell centres.
* :func:`upsampler` -- cubic-spline interpolation (tensor-product, not-a-knot;
  linear for 2 nodes, quadratic for 3) of the coarse field at the dense centres.
* :func:`coarse_view_factors` -- view-factor lookup: a coarse emitting node takes
  the row of its nearest dense node; the receiving side is aggregated with the
  same area-overlap weights; reciprocity A_i F_ij = A_j F_ji is then enforced
  by symmetrizing the exchange area; each coarse cell keeps the area average of
  its dense cells' blocked fraction and space takes the remainder.

At the dense nodalization every map is the identity (to round-off).
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.interpolate import CubicSpline

from thermal_piml_ros.geometry.mesh import cell_centres, radiating_areas
from thermal_piml_ros.geometry.spacecraft import Spacecraft


def overlap_1d(n_coarse: int, n_dense: int) -> np.ndarray:
    """(n_coarse, n_dense): fraction of dense cell d's length inside coarse cell c."""
    edges_c = np.linspace(0.0, 1.0, n_coarse + 1)
    edges_d = np.linspace(0.0, 1.0, n_dense + 1)
    lo = np.maximum(edges_c[:-1, None], edges_d[None, :-1])
    hi = np.minimum(edges_c[1:, None], edges_d[None, 1:])
    w = np.clip(hi - lo, 0.0, None) * n_dense
    return w / w.sum(axis=0, keepdims=True)       # exact partition of each dense cell


def linear_1d(n_coarse: int, n_dense: int) -> np.ndarray:
    """(n_coarse, n_dense): linear interpolation weights of dense centres at coarse centres."""
    xd, xc = cell_centres(n_dense), cell_centres(n_coarse)
    eye = np.eye(n_dense)
    return np.stack([np.interp(xc, xd, eye[k]) for k in range(n_dense)], axis=1)


def spline_1d(n_coarse: int, n_dense: int) -> np.ndarray:
    """(n_dense, n_coarse): cubic-spline interpolation of coarse centres at dense centres."""
    xd, xc = cell_centres(n_dense), cell_centres(n_coarse)
    if n_coarse == 1:
        return np.ones((n_dense, 1))
    if n_coarse == n_dense:
        return np.eye(n_dense)
    spline = CubicSpline(xc, np.eye(n_coarse), axis=0, bc_type='not-a-knot', extrapolate=True)
    return spline(xd)


def _block_diag(sc: Spacecraft, nodalization, make_1d, coarse_rows: bool) -> np.ndarray:
    nd = sc.node_limits.dense
    off_c = sc.offsets(nodalization)
    off_d = sc.dense_offsets
    shape = (off_c[-1], off_d[-1]) if coarse_rows else (off_d[-1], off_c[-1])
    M = np.zeros(shape)
    for s, (surface, n) in enumerate(zip(sc.surfaces, nodalization)):
        m1 = make_1d(n, nd)
        block = np.kron(m1, m1) if surface.is_2d else m1
        rc = slice(off_c[s], off_c[s + 1])
        rd = slice(off_d[s], off_d[s + 1])
        if coarse_rows:
            M[rc, rd] = block
        else:
            M[rd, rc] = block
    return M


@functools.lru_cache(maxsize=2048)
def load_downsampler(sc: Spacecraft, nodalization: tuple) -> np.ndarray:
    """(N_coarse, N_dense) flux-preserving area-overlap matrix: Q_coarse = W @ Q_dense."""
    return _block_diag(sc, nodalization, overlap_1d, coarse_rows=True)


@functools.lru_cache(maxsize=2048)
def temperature_downsampler(sc: Spacecraft, nodalization: tuple) -> np.ndarray:
    """(N_coarse, N_dense) bilinear / linear interpolation: T_coarse = L @ T_dense."""
    return _block_diag(sc, nodalization, linear_1d, coarse_rows=True)


@functools.lru_cache(maxsize=2048)
def upsampler(sc: Spacecraft, nodalization: tuple) -> np.ndarray:
    """(N_dense, N_coarse) cubic-spline interpolation: T_dense = U @ T_coarse."""
    return _block_diag(sc, nodalization, spline_1d, coarse_rows=False)


def nearest_dense_index(sc: Spacecraft, nodalization) -> np.ndarray:
    """(N_coarse,) dense node nearest to every coarse node (ties go to the higher index)."""
    nd = sc.node_limits.dense
    off_d = sc.dense_offsets
    out = []
    for s, (surface, n) in enumerate(zip(sc.surfaces, nodalization)):
        k = np.clip(np.floor(cell_centres(n) * nd), 0, nd - 1).astype(int)
        if surface.is_2d:
            local = (k[:, None] * nd + k[None, :]).ravel()
        else:
            local = k
        out.append(local + off_d[s])
    return np.concatenate(out)


def coarse_view_factors(sc: Spacecraft, nodalization, F_dense: np.ndarray,
                        F_space_dense: np.ndarray):
    """
    View factors (N_c, N_c) and to space (N_c,) at a coarse nodalization.

    F_dense: (N_d, N_d) dense node-to-node view factors relative to the emitter's
    radiating area; F_space_dense: (N_d,). The dense rows may sum to less than 1:
    the remainder ``b = 1 - sum_j F_ij - F_space,i`` is blocked (rays ending on an
    insulated face, returned to the emitter, see ``default_view_factors``). A
    coarse cell keeps the area average of its dense cells' blocked fraction, so
    the blocked exchange area ``sum A b`` is the same on every nodalization.
    Returns (F, F_space) with reciprocity exact and
    ``sum_j F_ij + F_space,i + b_i = 1`` (``b_i`` lowered where the cell's
    nearest-node row leaves less than it).
    """
    nod = tuple(int(n) for n in nodalization)
    near = nearest_dense_index(sc, nod)
    W = load_downsampler(sc, nod)                       # receiving-side aggregation
    F = F_dense[near] @ W.T
    A = radiating_areas(sc, nod)
    G = 0.5 * (A[:, None] * F + (A[:, None] * F).T)
    F = G / A[:, None]
    row = F.sum(axis=1)
    if np.any(row > 1.0):                               # round-off above 1: scale symmetrically
        scale = np.minimum(1.0, 1.0 / np.where(row > 0, row, 1.0))
        G = G * np.minimum(scale[:, None], scale[None, :])
        F = G / A[:, None]
    A_d = radiating_areas(sc, sc.dense_nodalization)
    blocked_d = np.clip(1.0 - F_dense.sum(axis=1) - F_space_dense, 0.0, 1.0)
    blocked = (W @ (A_d * blocked_d)) / np.where(A > 0, A, 1.0)
    F_space = np.clip(1.0 - F.sum(axis=1) - blocked, 0.0, 1.0)
    return F, F_space
