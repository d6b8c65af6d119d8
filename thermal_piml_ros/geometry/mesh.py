"""Per-surface meshes: node positions, areas and the thermal network geometry.

A *nodalization* is a tuple with one entry per surface: nodes per dimension
(n x n cells on a rectangle, n cells along a cylinder). :func:`node_mesh`
returns the geometry of the whole spacecraft at one nodalization, with nodes in
the SPEC section 4 order. Material properties enter later (see
:mod:`thermal_piml_ros.physics.network`), so everything here is pure geometry:

* capacity per node = rho c_p t * ``area``  (2D: cell area; 1D: 2 pi r dl);
* conductance of an edge = k t * ``edge_geom`` (2D: shared edge length /
  centre distance; 1D: 2 pi r / dl) -- see :mod:`thermal_piml_ros.physics.conduction`.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from thermal_piml_ros.geometry.spacecraft import Spacecraft, Surface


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


def cell_centres(n: int) -> np.ndarray:
    """Cell-centre parameters (k + 1/2)/n, k = 0..n-1, on [0, 1]."""
    return (np.arange(n) + 0.5) / n


def surface_node_positions(surface: Surface, n: int) -> np.ndarray:
    """(tau, 3) node centres of one surface at n nodes per dimension, SPEC section 4 order."""
    c = cell_centres(n)
    if surface.is_2d:
        ii, jj = np.meshgrid(c, c, indexing='ij')
        pts = (np.asarray(surface.origin)[None, :] + ii.reshape(-1, 1) * np.asarray(surface.u)
               + jj.reshape(-1, 1) * np.asarray(surface.v))
        return pts
    return np.asarray(surface.origin)[None, :] + c[:, None] * np.asarray(surface.axis)[None, :]


def surface_node_areas(surface: Surface, n: int) -> np.ndarray:
    """(tau,) radiating area of one side of each node (2D) or its lateral area (1D), m^2."""
    tau = surface.node_count(n)
    return np.full(tau, surface.area / tau)


@dataclass(frozen=True, eq=False)
class NodeMesh:
    """Geometry of a spacecraft at one nodalization (all arrays in SPEC section 4 order).

    Attributes:
      nodalization: nodes per dimension, per surface.
      offsets: (S + 1,) start index of every surface's nodes; offsets[-1] = N.
      positions: (N, 3) node centres, m.
      areas: (N,) radiating area per side (2D) or lateral area (1D), m^2.
      surface_of: (N,) surface index of every node.
      material_of: (N,) index into ``material_names`` of every node.
      edge_i, edge_j: (E,) node indices of the conduction edges (i < j).
      edge_geom: (E,) conductance per unit k*t, i.e. G_ij = k t edge_geom.
      edge_material: (E,) material index of every edge.
    """

    nodalization: tuple
    offsets: np.ndarray
    positions: np.ndarray
    areas: np.ndarray
    surface_of: np.ndarray
    material_of: np.ndarray
    material_names: tuple
    edge_i: np.ndarray
    edge_j: np.ndarray
    edge_geom: np.ndarray
    edge_material: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.offsets[-1])

    def surface_slice(self, s: int) -> slice:
        return slice(int(self.offsets[s]), int(self.offsets[s + 1]))


@functools.lru_cache(maxsize=4096)
def _node_mesh(sc: Spacecraft, nodalization: tuple) -> NodeMesh:
    mat_names = tuple(sc.materials)
    offsets = sc.offsets(nodalization)
    pos, areas, surf, mats, ei, ej, eg, em = [], [], [], [], [], [], [], []
    for s, (surface, n) in enumerate(zip(sc.surfaces, nodalization)):
        m = mat_names.index(surface.material)
        tau = surface.node_count(n)
        pos.append(surface_node_positions(surface, n))
        areas.append(surface_node_areas(surface, n))
        surf.append(np.full(tau, s))
        mats.append(np.full(tau, m))
        a, b, g = surface_edges(surface, n)
        ei.append(a + offsets[s])
        ej.append(b + offsets[s])
        eg.append(g)
        em.append(np.full(len(a), m))
    return NodeMesh(
        nodalization=nodalization, offsets=offsets, positions=np.concatenate(pos),
        areas=np.concatenate(areas), surface_of=np.concatenate(surf).astype(int),
        material_of=np.concatenate(mats).astype(int), material_names=mat_names,
        edge_i=np.concatenate(ei).astype(int), edge_j=np.concatenate(ej).astype(int),
        edge_geom=np.concatenate(eg).astype(float), edge_material=np.concatenate(em).astype(int))


def node_mesh(sc: Spacecraft, nodalization=None) -> NodeMesh:
    """Mesh of ``sc`` at ``nodalization`` (default: the dense nodalization). Cached."""
    nod = sc.dense_nodalization if nodalization is None else tuple(int(n) for n in nodalization)
    return _node_mesh(sc, nod)


def dense_mesh(sc: Spacecraft) -> NodeMesh:
    return node_mesh(sc, sc.dense_nodalization)


def cylinder_frame(surface: Surface):
    """Unit axis and two unit vectors perpendicular to it (for cylinders)."""
    a = np.asarray(surface.axis, float)
    a = a / np.linalg.norm(a)
    trial = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, trial)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return a, e1, e2


def radiating_areas(sc: Spacecraft, nodalization) -> np.ndarray:
    """(N,) radiating area of every node: one side x sides (2D) or lateral area (1D), m^2."""
    out = []
    for surface, n in zip(sc.surfaces, nodalization):
        tau = surface.node_count(n)
        sides = surface.sides if surface.is_2d else 1
        out.append(np.full(tau, surface.area * sides / tau))
    return np.concatenate(out)
