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
The in-surface conduction stencil.

2D surfaces: a 5-point finite-difference (finite-volume) stencil on the n x n
cell grid; the conductance between neighbouring cells is
``k t (shared edge length) / (centre distance)``. 1D surfaces (cylinders): a
3-point stencil with ``k (2 pi r t) / dl``. Edges of a surface are insulated and
surfaces do not conduct to each other (the paper's assumption), unless the spacecraft
file declares conductors: those become *links* (node pairs with a conductance, see
:func:`~thermal_piml_ros.geometry.mesh.conductor_links`) added on top of the stencil by
:class:`LinkedStencil`.

Two storage forms evaluate the same stencil: a neighbour table (one gather, any
node order; padded entries point at the node itself with conductance 0) and,
when all edges join nodes a fixed index distance apart, shifted differences
(no gather; much faster in batches). :func:`build_stencil` picks the form.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

MAX_NEIGHBOURS = 4


def neighbour_table(n_nodes: int, edge_i: np.ndarray, edge_j: np.ndarray,
                    n_pad: int | None = None):
    """
    (n_pad, 4) neighbour indices and (n_pad, 4) slot of each edge end, for :func:`gather_edges`.

    Returns (nbr, slot_i, slot_j): ``nbr[i, k]`` is the k-th neighbour of node i (i
    itself where unused); ``slot_i[e]``/``slot_j[e]`` are the flat positions
    ``i * 4 + k`` where edge e is stored for its two ends.
    """
    n_pad = n_nodes if n_pad is None else n_pad
    nbr = np.tile(np.arange(n_pad)[:, None], (1, MAX_NEIGHBOURS))
    fill = np.zeros(n_pad, dtype=int)
    slot_i = np.empty(len(edge_i), dtype=int)
    slot_j = np.empty(len(edge_i), dtype=int)
    for e, (i, j) in enumerate(zip(edge_i, edge_j)):
        if fill[i] >= MAX_NEIGHBOURS or fill[j] >= MAX_NEIGHBOURS:
            raise ValueError('a node has more than 4 conduction neighbours')
        nbr[i, fill[i]] = j
        slot_i[e] = i * MAX_NEIGHBOURS + fill[i]
        fill[i] += 1
        nbr[j, fill[j]] = i
        slot_j[e] = j * MAX_NEIGHBOURS + fill[j]
        fill[j] += 1
    return nbr, slot_i, slot_j


@jax.tree_util.register_pytree_node_class
class GatherStencil:
    """
    Neighbour-table form: nbr (P, 4) node indices (self where unused), g (P, 4) W/K.

    Works for any node order; used for variable (padded) nodalizations.
    """

    def __init__(self, nbr, g):
        self.nbr, self.g = nbr, g

    def tree_flatten(self):
        return (self.nbr, self.g), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(*children)

    def power(self, T):
        """Net conducted power into every node, W. T: (P,) or (P, B), node-first."""
        extra = (None,) * (T.ndim - 1)
        return jnp.sum(self.g[(Ellipsis,) + extra] * (T[self.nbr] - T[:, None]), axis=1)

    def row_sum(self):
        return np.asarray(self.g, float).sum(axis=1)


@jax.tree_util.register_pytree_node_class
class ShiftStencil:
    """
    Constant-offset form: edge (i, i + d) for each static offset d, g (K, P) W/K at i.

    When every edge joins nodes a fixed distance apart (HF: 1 and 10, LF: 1 and 3),
    conduction is a few contiguous shifted differences -- no gather, which makes
    batched solves several times faster.
    """

    def __init__(self, offsets, g):
        self.offsets, self.g = tuple(int(d) for d in offsets), g

    def tree_flatten(self):
        return (self.g,), self.offsets

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(aux, children[0])

    def power(self, T):
        extra = (None,) * (T.ndim - 1)
        out = jnp.zeros_like(T)
        for k, d in enumerate(self.offsets):
            flux = self.g[k, :-d][(Ellipsis,) + extra] * (T[d:] - T[:-d])  # into node i
            pad_lo = [(0, d)] + [(0, 0)] * (T.ndim - 1)
            pad_hi = [(d, 0)] + [(0, 0)] * (T.ndim - 1)
            out = out + jnp.pad(flux, pad_lo) - jnp.pad(flux, pad_hi)
        return out

    def row_sum(self):
        g = np.asarray(self.g, float)
        total = g.sum(axis=0)
        for k, d in enumerate(self.offsets):
            total[d:] += g[k, :-d]
        return total


@jax.tree_util.register_pytree_node_class
class LinkedStencil:
    """
    A stencil plus conductor links: edges (i[l], j[l]) with conductance g[l] W/K.

    Links join nodes of different surfaces (any index distance), so they are kept as a
    short list beside the in-surface stencil; padded entries are (0, 0) with g = 0.
    """

    def __init__(self, base, i, j, g):
        self.base, self.i, self.j, self.g = base, i, j, g

    def tree_flatten(self):
        return (self.base, self.i, self.j, self.g), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(*children)

    def power(self, T):
        extra = (None,) * (T.ndim - 1)
        flux = self.g[(Ellipsis,) + extra] * (T[self.j] - T[self.i])     # into node i
        return self.base.power(T) + jnp.zeros_like(T).at[self.i].add(flux).at[self.j].add(-flux)

    def row_sum(self):
        g = np.asarray(self.g, float)
        n = len(np.asarray(self.base.row_sum()))
        i, j = np.asarray(self.i), np.asarray(self.j)
        return (self.base.row_sum() + np.bincount(i, weights=g, minlength=n)
                + np.bincount(j, weights=g, minlength=n))


def link_stencil(base, n_links: int, link_i, link_j, g_link, xp=np):
    """Return ``base`` plus links, padded to ``n_links`` entries (one shape per padding bucket)."""
    pad = n_links - len(link_i)
    if pad < 0:
        raise ValueError(f'{len(link_i)} links > n_links {n_links}')
    i = np.concatenate([np.asarray(link_i, int), np.zeros(pad, int)]).astype(np.int32)
    j = np.concatenate([np.asarray(link_j, int), np.zeros(pad, int)]).astype(np.int32)
    g = xp.concatenate([g_link, xp.zeros(pad)])
    return LinkedStencil(base, i, j, g)


MAX_SHIFT_OFFSETS = 3


def build_stencil(n_pad: int, edge_i, edge_j, g_edge, xp=np, allow_shift: bool = True):
    """
    Build the conduction stencil for edges (i, j) in internal order with conductances g_edge.

    Uses :class:`ShiftStencil` when the edges have at most ``MAX_SHIFT_OFFSETS``
    distinct index distances (and ``allow_shift``), else :class:`GatherStencil`; padded
    layouts always gather so that every nodalization in a bucket has one pytree structure.
    ``g_edge`` may be a JAX array.
    """
    lo, hi = np.minimum(edge_i, edge_j), np.maximum(edge_i, edge_j)
    dist = hi - lo
    offsets = np.unique(dist)
    g_ext = xp.concatenate([g_edge, xp.zeros(1)])
    n_edges = len(edge_i)
    if allow_shift and 0 < len(offsets) <= MAX_SHIFT_OFFSETS:
        slots = np.full((len(offsets), n_pad), n_edges)
        for k, d in enumerate(offsets):
            sel = np.flatnonzero(dist == d)
            slots[k, lo[sel]] = sel
        return ShiftStencil(offsets, g_ext[slots])
    nbr, slot_i, slot_j = neighbour_table(n_pad, edge_i, edge_j)
    slot_edge = np.full(n_pad * MAX_NEIGHBOURS, n_edges)
    slot_edge[slot_i] = np.arange(n_edges)
    slot_edge[slot_j] = np.arange(n_edges)
    return GatherStencil(nbr.astype(np.int32), g_ext[slot_edge].reshape(n_pad, MAX_NEIGHBOURS))


def laplacian_matrix(n_nodes: int, edge_i, edge_j, g_edge) -> np.ndarray:
    """
    Dense conduction matrix K (N, N) with power = -K @ T (for tests and the stability check).

    Repeated edges add up (so stencil edges and conductor links may be passed together).
    """
    K = np.zeros((n_nodes, n_nodes))
    np.add.at(K, (edge_i, edge_j), -g_edge)
    np.add.at(K, (edge_j, edge_i), -g_edge)
    np.add.at(K, (edge_i, edge_i), g_edge)
    np.add.at(K, (edge_j, edge_j), g_edge)
    return K
