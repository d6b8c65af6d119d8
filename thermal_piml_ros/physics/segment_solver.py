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
One segment of a PIML forecast in one XLA call.

A segment holds one padded nodalization and one load vector; the forecast's output times
split it into pieces. :func:`solve_segment` returns the dense state at every piece end,
as :meth:`~.embedded_model.PhysicsSolver.solve_network` does piece by piece (down-sample,
explicit steps, :func:`~.embedded_model.dense_output`), but in one compiled function per
padding bucket and piece count: the resampling, a ``lax.scan`` over the pieces and the
up-sampling run in XLA.

The maps of :mod:`.resampling` are block-diagonal by surface and, on a 2D surface, the
Kronecker product of one 1D map with itself, so ``kron(A, A) vec(X) = vec(A X A^T)``.
:class:`SeparableMaps` keeps them in that form: per surface a left and a right 1D map
padded to ``m`` coarse nodes per dimension (a 1D surface's right map is the 1x1
identity), so every nodalization has arrays of one shape (kilobytes, not a (P, N_d)
matrix per map). The explicit steps are those of :func:`.explicit_solver.rollout`; the
resampled vectors equal the matrix products up to float reassociation (1e-9 K checked
against the piece-by-piece path in ``test/unit/test_fast_paths.py``). At the dense
nodalization the maps are the identity and the result is the solver's state itself.
The physics floor's segments have their own solver (:mod:`.floor_segments`).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.resampling import linear_1d, overlap_1d, spline_1d


class SeparableMaps(NamedTuple):
    """
    The resampling maps of one nodalization in separable form (a pytree).

    S surfaces, ``nd`` dense and ``m`` (the most) coarse nodes per dimension, P padded
    coarse nodes, N_d dense nodes; grids are (S, rows, columns), a 1D surface in column 0.

    t_left, t_right: (S, m, nd) temperature down-sampling (linear interpolation).
    q_left, q_right: (S, m, nd) load down-sampling (area overlap).
    u_left, u_right: (S, nd, m) up-sampling (cubic spline).
    to_coarse: (P,) flat (S, m, m) grid position of every padded node; pads: S m m.
    to_grid: (S m m,) padded node of every coarse grid position; unused: P.
    dense_grid: (S nd nd,) dense node of every dense grid position; unused: N_d.
    grid_dense: (N_d,) flat (S, nd, nd) grid position of every dense node.
    is_dense: () bool, the dense nodalization (the maps are the identity).
    """

    t_left: object
    t_right: object
    q_left: object
    q_right: object
    u_left: object
    u_right: object
    to_coarse: object
    to_grid: object
    dense_grid: object
    grid_dense: object
    is_dense: object


def grid_size(sc: Spacecraft) -> int:
    """Return ``m``: the most coarse nodes per dimension (one array shape per spacecraft)."""
    return max(sc.node_limits.max, sc.node_limits.dense)


def _grid_index(sc: Spacecraft, nodalization, m: int) -> np.ndarray:
    """Return the flat (S, m, m) grid position of every node of ``nodalization``."""
    out = []
    for s, (surface, n) in enumerate(zip(sc.surfaces, nodalization)):
        i = np.arange(n)
        local = (i[:, None] * m + i[None, :]).ravel() if surface.is_2d else i * m
        out.append(s * m * m + local)
    return np.concatenate(out)


@functools.lru_cache(maxsize=4096)
def separable_maps(sc: Spacecraft, nodalization: tuple, n_pad: int) -> SeparableMaps:
    """Return the :class:`SeparableMaps` of ``nodalization`` padded to ``n_pad`` (on device)."""
    nd, m = sc.node_limits.dense, grid_size(sc)
    S = len(sc.surfaces)
    left = {k: np.zeros((S, m, nd)) for k in ('t', 'q')}
    right = {k: np.zeros((S, m, nd)) for k in ('t', 'q')}
    u_left, u_right = np.zeros((S, nd, m)), np.zeros((S, nd, m))
    for s, (surface, n) in enumerate(zip(sc.surfaces, nodalization)):
        n = int(n)
        for k, make in (('t', linear_1d), ('q', overlap_1d)):
            left[k][s, :n] = make(n, nd)
            if surface.is_2d:
                right[k][s, :n] = left[k][s, :n]
            else:
                right[k][s, 0, 0] = 1.0
        u_left[s, :, :n] = spline_1d(n, nd)
        if surface.is_2d:
            u_right[s] = u_left[s]
        else:
            u_right[s, 0, 0] = 1.0
    coarse = _grid_index(sc, nodalization, m)
    to_coarse = np.full(n_pad, S * m * m)
    to_coarse[:coarse.size] = coarse
    to_grid = np.full(S * m * m, n_pad)
    to_grid[coarse] = np.arange(coarse.size)
    dense = _grid_index(sc, sc.dense_nodalization, nd)
    dense_grid = np.full(S * nd * nd, dense.size)
    dense_grid[dense] = np.arange(dense.size)
    return jax.device_put(SeparableMaps(
        left['t'], right['t'], left['q'], right['q'], u_left, u_right,
        to_coarse.astype(np.int32), to_grid.astype(np.int32), dense_grid.astype(np.int32),
        dense.astype(np.int32), np.asarray(tuple(nodalization) == sc.dense_nodalization)))


def _down(left, right, maps: SeparableMaps, x, fill: float):
    """Down-sample dense (N_d,) to padded coarse (P,): ``left X right^T`` per surface."""
    S, m, nd = left.shape
    X = jnp.concatenate([x, jnp.zeros(1)])[maps.dense_grid].reshape(S, nd, nd)
    y = jnp.matmul(jnp.matmul(left, X), jnp.swapaxes(right, 1, 2))        # (S, m, m)
    return jnp.concatenate([y.reshape(-1), jnp.full(1, fill)])[maps.to_coarse]


def _up(maps: SeparableMaps, x):
    """Up-sample padded coarse (K, P) to dense (K, N_d): ``u_left X u_right^T`` per surface."""
    S, nd, m = maps.u_left.shape
    K = x.shape[0]
    X = jnp.concatenate([x, jnp.zeros((K, 1))], axis=1)[:, maps.to_grid].reshape(K, S, m, m)
    z = jnp.matmul(jnp.matmul(maps.u_left, X), jnp.swapaxes(maps.u_right, 1, 2))
    return z.reshape(K, -1)[:, maps.grid_dense]


# The segment's products are small: XLA's intra-op thread pool costs more than it overlaps
# on a loaded 2-core machine (one-orbit piml-a forecast, medians of 24 interleaved, load
# 6.4-7.1: 167 -> 154 ms; identical results).
@functools.partial(jax.jit, static_argnames=('increment',),
                   compiler_options={'xla_cpu_multi_thread_eigen': False})
def _segment(op, maps: SeparableMaps, T0, Q, steps, increment: bool):
    x0 = _down(maps.t_left, maps.t_right, maps, T0, 1.0)
    q = _down(maps.q_left, maps.q_right, maps, Q, 0.0)

    def piece(x, n):
        x = solver.rollout(op, x, q, n)
        return x, x
    xs = jax.lax.scan(piece, x0, steps)[1]                               # (K, P)
    out = jnp.maximum(T0 + _up(maps, xs - x0) if increment else _up(maps, xs), 0.0)
    direct = xs[:, jnp.minimum(jnp.arange(T0.shape[-1]), xs.shape[-1] - 1)]
    return jnp.where(maps.is_dense, direct, out)


def piece_count(n: int) -> int:
    """Return the padded piece count compiled for ``n`` pieces: 2, 4, 8, ..."""
    p = 2
    while p < n:
        p *= 2
    return p


def solve_segment(net, maps: SeparableMaps, T0, Q, piece_steps,
                  increment: bool = True) -> np.ndarray:
    """
    Return the dense states (K, N_d) after each of K pieces of ``piece_steps`` steps.

    ``net`` is the padded network of the segment's nodalization, ``maps`` its
    :func:`separable_maps`; T0, Q: dense (N_d,); the loads are held over every piece.
    ``increment`` as in :func:`~.embedded_model.dense_output`. The piece count is padded
    (:func:`piece_count`; padding pieces have 0 steps). The caller checks stability.
    """
    K = len(piece_steps)
    steps = np.zeros(piece_count(K), np.int64)
    steps[:K] = piece_steps
    return np.asarray(_segment(net.op, maps, np.asarray(T0, float), np.asarray(Q, float),
                               steps, increment))[:K]
