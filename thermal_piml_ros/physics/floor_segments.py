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
The physics floor's segments in one XLA call: fine part, heat-balance correction, solve.

One floor segment at a fixed coarse nodalization (LF's) starts from the coarse state
``x``, the fine part ``F`` and the up-sampled coarse field ``Uc = U x`` and holds its
dense loads ``Q``:

1. the quasi-steady fine part ``G`` of ``Uc`` under ``Q`` and the relaxation of ``F``
   towards it (:func:`~.fine_structure.continued`);
2. the heat-balance correction ``tau`` at ``Uc + F(t_end)``
   (:func:`~.coarse_correction.heat_balance_correction`);
3. the coarse solve over the segment's pieces with the down-sampled loads plus ``tau``;
   every piece end is ``U x + F(t)``, floored at 0 K.

:func:`solve_floor_segments` runs R such segments one after another (each from the end
of the one before) in one ``lax.scan``; the numpy functions of the two modules are the
reference it is tested against (``test/unit/test_floor_segments.py``).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.fine_structure import (coarse_weights, dense_decay_operator,
                                                     FINE_TOLERANCE_K, nearest_level,
                                                     QS_ITERATIONS, surface_response)
from thermal_piml_ros.physics.resampling import (load_downsampler, temperature_downsampler,
                                                 upsampler)
from thermal_piml_ros.physics.segment_solver import piece_count


class FloorConstants(NamedTuple):
    """The arrays of one floor nodalization (on device); see the module docstring."""

    dense_op: object        # the dense fixed network's Operator (internal order)
    dense_perm: object      # (P_d,) external index of every internal dense node (pads: N)
    dense_inv: object       # (N,) internal position of every external dense node
    rad_loss: object        # (N,)
    capacity: object        # (N,)
    owner: object           # (N,) surface of every dense node
    counts: object          # (S,) dense nodes per surface
    cubes: object           # (J,) temperature levels cubed
    groups: tuple           # per node count: (surfaces (S_g,), nodes (S_g, n), R (S_g, J, n, n))
    coarse_op: object       # the coarse fixed network's Operator
    to_coarse: object       # (P, N): (L U)^-1 L, internal coarse rows
    down_q: object          # (P, N): load down-sampling, internal coarse rows
    up: object              # (N, P): up-sampling, internal coarse columns
    dt: float


@functools.lru_cache(maxsize=8)
def floor_constants(physics, nodalization: tuple) -> FloorConstants:
    """Build the :class:`FloorConstants` of a coarse nodalization's fixed network (once)."""
    sc = physics.sc
    nod = tuple(int(n) for n in nodalization)
    net = physics.network(nod, 'fixed')
    op = dense_decay_operator(physics)
    dn = op.network
    N = sc.n_dense
    perm_d = np.full(dn.n_pad, N)
    perm_d[:len(dn.perm)] = dn.perm
    counts = np.diff(sc.dense_offsets)
    by_size = {}
    for s, n in enumerate(nod):
        R = surface_response(physics, s, int(n))
        if R is not None:
            by_size.setdefault(int(counts[s]), []).append((s, R))
    groups = tuple((np.array([s for s, _ in g]),
                    np.stack([np.arange(sc.dense_offsets[s], sc.dense_offsets[s + 1])
                              for s, _ in g]),
                    np.stack([R for _, R in g])) for g in by_size.values())
    p = np.asarray(net.perm)
    to_coarse = (coarse_weights(sc, nod) @ temperature_downsampler(sc, nod))[p]
    return jax.device_put(FloorConstants(
        dn.op, perm_d, np.asarray(dn.inv_perm), op.rad_loss, op.capacity,
        op.owner, counts, op.levels ** 3, groups, net.op, to_coarse,
        load_downsampler(sc, nod)[p], upsampler(sc, nod)[:, p], float(sc.solver.dt)))


def _internal(c: FloorConstants, v, fill: float):
    return jnp.concatenate([v, jnp.full(1, fill, v.dtype)])[c.dense_perm]


def _dense_power(c: FloorConstants, T, Q):
    """Return the dense model's net heat flow at T (N,) K under Q (N,) W, external order."""
    return solver.power(c.dense_op, _internal(c, T, 1.0), _internal(c, Q, 0.0))[c.dense_inv]


def _conduction(c: FloorConstants, v):
    """``K v`` (N,) of the dense conduction (the dense network's stencil), external order."""
    return -c.dense_op.cond.power(_internal(c, v, 0.0))[c.dense_inv]


def _per_surface(c: FloorConstants, v):
    return jax.ops.segment_sum(v, c.owner, num_segments=c.counts.shape[0])


def _quasi_steady(c: FloorConstants, Uc, Q):
    """:func:`~.fine_structure.quasi_steady` (N,) of one field (its chord steps)."""
    k = nearest_level(c.cubes, (_per_surface(c, Uc) / c.counts) ** 3, jnp)
    blocks = [(nodes, R[jnp.arange(surfaces.shape[0]), k[surfaces]])
              for surfaces, nodes, R in c.groups]
    G = jnp.zeros_like(Uc)
    p0 = _dense_power(c, Uc, Q)
    for _ in range(QS_ITERATIONS):
        p = _power_near(c, p0, Uc, G)
        for nodes, R in blocks:
            G = G.at[nodes].add(jnp.einsum('sij,sj->si', R, p[nodes]))
    return G, p0


def _power_near(c: FloorConstants, p0, T, X):
    """:meth:`~.fine_structure.DenseDecayOperator.power_near`."""
    return p0 - _conduction(c, X) - c.rad_loss * ((T + X) ** 4 - T ** 4)


def _segment(c: FloorConstants, carry, inputs):
    x, F, Uc = carry
    Q, steps = inputs
    G, p0 = _quasi_steady(c, Uc, Q)
    big = _per_surface(c, (jnp.maximum(jnp.abs(F), jnp.abs(G)) > FINE_TOLERANCE_K)
                       .astype(Uc.dtype)) > 0
    keep = big[c.owner]
    F, G = jnp.where(keep, F, 0.0), jnp.where(keep, G, 0.0)
    D = F - G
    T = Uc + F
    num = _per_surface(c, D * _conduction(c, D) + 4.0 * c.rad_loss * T ** 3 * D * D)
    den = _per_surface(c, c.capacity * D * D)
    rate = jnp.where(den > 0, jnp.maximum(num, 0.0) / jnp.where(den > 0, den, 1.0),
                     0.0)[c.owner]
    t = jnp.cumsum(steps) * c.dt                                        # (K,)
    fine = G + D * jnp.exp(-t[:, None] * rate)                          # (K, N)
    F_end = fine[-1]
    # the heat-balance correction at Uc + F(t_end)
    rates = c.to_coarse @ (_power_near(c, p0, Uc, F_end) / c.capacity)
    q = c.down_q @ Q
    own = solver.power(c.coarse_op, x, q)
    inv_c = c.coarse_op.inv_c
    tau = jnp.where(inv_c > 0, rates / jnp.where(inv_c > 0, inv_c, 1.0) - own, 0.0)

    def piece(xc, n):
        xc = solver.rollout(c.coarse_op, xc, q + tau, n)
        return xc, xc
    xs = jax.lax.scan(piece, x, steps)[1]                               # (K, P)
    coarse = jnp.maximum(xs @ c.up.T, 0.0)                              # U x, floored
    dense = jnp.maximum(coarse + fine, 0.0)
    return (xs[-1], F_end, coarse[-1]), (dense, xs[-1], F_end, coarse[-1])


@jax.jit
def _floor_segments(c: FloorConstants, x, F, Uc, Q_seg, steps):
    return jax.lax.scan(functools.partial(_segment, c), (x, F, Uc), (Q_seg, steps))[1]


def solve_floor_segments(physics, net, x, F, Uc, Q_seg, piece_steps, pad_to: int = 1) -> tuple:
    """
    Solve R floor segments one after another; return per segment (dense, x, F, Uc) at its end.

    ``net``: the fixed coarse network (LF's nodalization); ``x`` (P,) its internal
    coarse state, ``F`` and ``Uc`` (N,) K the fine part and ``U x`` at the first
    segment's start; ``Q_seg`` (R, N) W the loads of every segment; ``piece_steps``: per
    segment the solver steps of its pieces (padded to one :func:`piece_count`, and R to
    ``pad_to`` with segments of no steps, so few shapes compile). Returns (list of
    (K_r, N) dense states at every piece end, (R, P) coarse ends, (R, N) fine parts at the
    ends, (R, N) ``U x`` at the ends). The caller checks stability.
    """
    R = len(piece_steps)
    K = piece_count(max(len(p) for p in piece_steps))
    R_pad = max(R, int(pad_to))
    steps = np.zeros((R_pad, K), np.int64)
    for r, p in enumerate(piece_steps):
        steps[r, :len(p)] = p
    Q = np.zeros((R_pad, physics.sc.n_dense))
    Q[:R] = np.asarray(Q_seg, float).reshape(R, -1)
    c = floor_constants(physics, tuple(net.nodalization))
    dense, xs, Fs, Ucs = (np.asarray(a)[:R] for a in _floor_segments(
        c, np.asarray(x, float), np.asarray(F, float), np.asarray(Uc, float), Q, steps))
    return [dense[r, :len(p)] for r, p in enumerate(piece_steps)], xs, Fs, Ucs
