"""The in-surface conduction stencil.

2D surfaces: a 5-point finite-difference (finite-volume) stencil on the n x n
cell grid; the conductance between neighbouring cells is
``k t (shared edge length) / (centre distance)``. 1D surfaces (cylinders): a
3-point stencil with ``k (2 pi r t) / dl``. Edges of a surface are insulated and
surfaces do not conduct to each other (the paper's assumption).

The stencil is stored as a neighbour table (N, 4) of node indices and matching
conductances, so one gather evaluates it for any nodalization (padded entries
point at the node itself with conductance 0).
"""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

MAX_NEIGHBOURS = 4


def surface_edges(surface, n: int):
    """Conduction edges of one surface at n nodes per dimension.

    Returns (a, b, geom): local node indices (E,) with a < b and the conductance
    per unit ``k * t`` (E,), so that ``G = k t geom``.
    """
    if surface.is_2d:
        idx = np.arange(n * n).reshape(n, n)           # idx[i, j] = i * n + j
        lu, lv = surface.length_u, surface.length_v
        a_u, b_u = idx[:-1, :].ravel(), idx[1:, :].ravel()   # neighbours along u
        a_v, b_v = idx[:, :-1].ravel(), idx[:, 1:].ravel()   # neighbours along v
        g_u = np.full(a_u.size, (lv / n) / (lu / n))
        g_v = np.full(a_v.size, (lu / n) / (lv / n))
        return (np.concatenate([a_u, a_v]), np.concatenate([b_u, b_v]),
                np.concatenate([g_u, g_v]))
    dl = surface.length / n
    a = np.arange(n - 1)
    return a, a + 1, np.full(n - 1, 2.0 * math.pi * surface.radius / dl)


def neighbour_table(n_nodes: int, edge_i: np.ndarray, edge_j: np.ndarray, n_pad: int | None = None):
    """(n_pad, 4) neighbour indices and (n_pad, 4) slot of each edge end, for :func:`gather_edges`.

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


def scatter_edge_conductance(g_edge, slot_i, slot_j, n_pad: int):
    """(n_pad, 4) conductance table from per-edge conductances (E,); differentiable."""
    flat = jnp.zeros(n_pad * MAX_NEIGHBOURS, dtype=g_edge.dtype)
    flat = flat.at[slot_i].set(g_edge).at[slot_j].set(g_edge)
    return flat.reshape(n_pad, MAX_NEIGHBOURS)


def conduction_power(T, nbr, g_nbr):
    """Net conducted power into every node, W: sum_k G_ik (T_nbr(i,k) - T_i).

    Node-first layout: T (N,) or (N, B) temperatures, K; nbr (N, 4) int;
    g_nbr (N, 4) conductances, W/K.
    """
    extra = (None,) * (T.ndim - 1)
    return jnp.sum(g_nbr[(Ellipsis,) + extra] * (T[nbr] - T[:, None]), axis=1)


def laplacian_matrix(n_nodes: int, edge_i, edge_j, g_edge) -> np.ndarray:
    """Dense conduction matrix K (N, N) with power = -K @ T (for tests and the stability check)."""
    K = np.zeros((n_nodes, n_nodes))
    np.add.at(K, (edge_i, edge_j), -g_edge)
    np.add.at(K, (edge_j, edge_i), -g_edge)
    np.add.at(K, (edge_i, edge_i), g_edge)
    np.add.at(K, (edge_j, edge_j), g_edge)
    return K
