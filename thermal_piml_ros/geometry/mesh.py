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
Per-surface meshes: node positions, areas and the thermal network geometry.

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

from dataclasses import dataclass
import functools
import math

import numpy as np

from thermal_piml_ros.geometry.spacecraft import Spacecraft, SpacecraftError, Surface


def surface_edges(surface, n: int):
    """
    Conduction edges of one surface at n nodes per dimension.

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
    """
    Geometry of a spacecraft at one nodalization (all arrays in SPEC section 4 order).

    Fields:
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
    """Return the unit axis and two unit vectors perpendicular to it (for cylinders)."""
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


# ----------------------------------------------------------------------------- conductors
#
# Conductors between surfaces (Spacecraft.conductors) become *links*: node pairs (i, j)
# at any nodalization. A contact line is sampled at CONTACT_SAMPLES points per edge; each
# sample's length goes to the pair (cell of a holding the point, cell of b holding its
# projection), so the links lie on the edge nodes of both surfaces and the contact
# length is the same at every nodalization. A contact link is the contact conductance
# in series with the in-plane conduction of the half cell on each side (cell centre to
# the edge), so it converges as the mesh is refined:
#
#     g = length / (1/h + half_i / (k t)_i + half_j / (k t)_j)
#
# (half = 0 on a side where the contact lies inside the surface, e.g. a cylinder's foot
# on a face). W/K conductors (surface, node) have half = 0: g = value * geom.

CONTACT_SAMPLES = 240       # samples per rectangle edge / cylinder end circle
_EDGE_TOL = 1e-9


def surface_params(surface: Surface, points: np.ndarray):
    """
    (params (M, 2) in [0, 1] (v column 0 for 1D), distance (M,)) of points to a surface.

    The params are those of the nearest point of the surface (a rectangle: along u, v;
    a cylinder's lateral surface: along the axis).
    """
    p = np.asarray(points, float) - np.asarray(surface.origin, float)
    if surface.is_2d:
        u, v = np.asarray(surface.u, float), np.asarray(surface.v, float)
        s = np.clip(p @ u / (u @ u), 0.0, 1.0)
        t = np.clip(p @ v / (v @ v), 0.0, 1.0)
        near = s[:, None] * u + t[:, None] * v
        return np.stack([s, t], axis=1), np.linalg.norm(p - near, axis=1)
    a = np.asarray(surface.axis, float)
    t_raw = p @ a / (a @ a)
    t = np.clip(t_raw, 0.0, 1.0)
    radial = np.linalg.norm(p - t_raw[:, None] * a, axis=1)
    dist = np.hypot((t_raw - t) * np.linalg.norm(a), radial - surface.radius)
    return np.stack([t, np.zeros_like(t)], axis=1), dist


def cell_of(surface: Surface, n: int, params: np.ndarray) -> np.ndarray:
    """Local node index (SPEC section 4 order) of the cell holding each params row."""
    k = np.clip(np.floor(np.asarray(params) * n), 0, n - 1).astype(int)
    return k[:, 0] * n + k[:, 1] if surface.is_2d else k[:, 0]


def half_cell(surface: Surface, n: int, params: np.ndarray) -> np.ndarray:
    """
    Return the (M,) half-cell distance, m, of each point across the boundary it lies on.

    The distance from the centre of the cell holding each point to the boundary the point
    lies on (half a cell across that boundary); 0 for points inside the surface.
    """
    prm = np.asarray(params, float)
    on = (prm <= _EDGE_TOL) | (prm >= 1.0 - _EDGE_TOL)
    if surface.is_2d:
        return np.where(on[:, 0], surface.length_u / n / 2,
                        np.where(on[:, 1], surface.length_v / n / 2, 0.0))
    return np.where(on[:, 0], surface.length / n / 2, 0.0)


def boundary_samples(surface: Surface):
    """
    (edges (E, K, 3) sample points, lengths (E, K) m) along a surface's boundary.

    A rectangle's four edges, a cylinder's two end circles; K = CONTACT_SAMPLES.
    """
    c = (np.arange(CONTACT_SAMPLES) + 0.5) / CONTACT_SAMPLES
    o = np.asarray(surface.origin, float)
    if surface.is_2d:
        u, v = np.asarray(surface.u, float), np.asarray(surface.v, float)
        edges = [o + c[:, None] * u, o + v + c[:, None] * u,
                 o + c[:, None] * v, o + u + c[:, None] * v]
        lengths = [surface.length_u] * 2 + [surface.length_v] * 2
    else:
        a, e1, e2 = cylinder_frame(surface)
        ang = 2.0 * math.pi * c
        ring = surface.radius * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
        edges = [o + ring, o + np.asarray(surface.axis, float) + ring]
        lengths = [2.0 * math.pi * surface.radius] * 2
    dl = np.array(lengths)[:, None] / CONTACT_SAMPLES * np.ones((1, CONTACT_SAMPLES))
    return np.stack(edges), dl


def contact_samples(sc: Spacecraft, conductor):
    """
    Return (first, second, points (M, 3), lengths (M,)) of a contact.

    The points lie on the boundary of ``first`` within ``max_gap`` of ``second``; an edge
    counts when at least half of it lies that close (so a neighbouring edge does not leak
    in at a corner).
    """
    for first, second in ((conductor.a, conductor.b), (conductor.b, conductor.a)):
        sa, sb = (sc.surfaces[sc.surface_index(x)] for x in (first, second))
        edges, dl = boundary_samples(sa)
        pts, lens = [], []
        for e in range(len(edges)):
            dist = surface_params(sb, edges[e])[1]
            if np.median(dist) <= conductor.max_gap:
                keep = dist <= conductor.max_gap
                pts.append(edges[e][keep])
                lens.append(dl[e][keep])
        if pts:
            return first, second, np.concatenate(pts), np.concatenate(lens)
    return None


def check_contacts(sc: Spacecraft) -> None:
    """Every contact conductor touches: else SpacecraftError naming it."""
    for i, c in enumerate(sc.conductors):
        if c.kind == 'contact' and contact_samples(sc, c) is None:
            raise SpacecraftError(
                f'conductors[{i}] ({c.name}): surfaces {c.a} and {c.b} share no edge within '
                f'max_gap = {c.max_gap:g} m (no edge of one lies on the other)')


def _dense_params(surface: Surface, nd: int, index: int) -> np.ndarray:
    """(1, 2) params of dense node ``index`` of a surface (its cell centre)."""
    if surface.is_2d:
        return (np.array([[index // nd, index % nd]]) + 0.5) / nd
    return np.array([[(index + 0.5) / nd, 0.0]])


@dataclass(frozen=True, eq=False)
class Links:
    """
    Conductor links at one nodalization (SPEC order), see the section comment.

    i, j: (L,) node indices; geom: (L,) contact length, m (contacts) or the share of the
    conductor's W/K (others); half_i, half_j: (L,) half-cell distance, m, on each side
    (0 for W/K conductors); conductor: (L,) index into ``Spacecraft.conductors``.
    """

    i: np.ndarray
    j: np.ndarray
    geom: np.ndarray
    half_i: np.ndarray
    half_j: np.ndarray
    conductor: np.ndarray

    def __len__(self) -> int:
        return len(self.i)

    def conductances(self, values, kt_i, kt_j):
        """
        Return (L,) W/K from the conductor values (C,) and (k t) of both ends' materials (L,).

        The arrays may be numpy or JAX arrays.
        """
        v = values[self.conductor]
        return self.geom * v / (1.0 + v * (self.half_i / kt_i + self.half_j / kt_j))


@functools.lru_cache(maxsize=4096)
def _links(sc: Spacecraft, nodalization: tuple) -> Links:
    offsets = sc.offsets(nodalization)
    nd = sc.node_limits.dense
    cols = {k: [] for k in ('i', 'j', 'geom', 'half_i', 'half_j', 'conductor')}
    for k, c in enumerate(sc.conductors):
        if c.kind == 'contact':
            first, second, pts, lens = contact_samples(sc, c)
            sa, sb = sc.surface_index(first), sc.surface_index(second)
            A, B = sc.surfaces[sa], sc.surfaces[sb]
            na, nb = nodalization[sa], nodalization[sb]
            pa, pb = surface_params(A, pts)[0], surface_params(B, pts)[0]
            i = cell_of(A, na, pa) + offsets[sa]
            j = cell_of(B, nb, pb) + offsets[sb]
            g, hi, hj = lens, half_cell(A, na, pa), half_cell(B, nb, pb)
        elif c.kind == 'surface':
            sa, sb = sc.surface_index(c.a), sc.surface_index(c.b)
            ta = sc.surfaces[sa].node_count(nodalization[sa])
            tb = sc.surfaces[sb].node_count(nodalization[sb])
            i = np.repeat(np.arange(ta), tb) + offsets[sa]
            j = np.tile(np.arange(tb), ta) + offsets[sb]
            g = np.full(ta * tb, 1.0 / (ta * tb))       # equal node areas within a surface
            hi = hj = np.zeros(ta * tb)
        else:
            sa, sb = sc.surface_index(c.a), sc.surface_index(c.b)
            A, B = sc.surfaces[sa], sc.surfaces[sb]
            i = cell_of(A, nodalization[sa], _dense_params(A, nd, c.index_a)) + offsets[sa]
            j = cell_of(B, nodalization[sb], _dense_params(B, nd, c.index_b)) + offsets[sb]
            g, hi, hj = np.ones(1), np.zeros(1), np.zeros(1)
        # merge repeated pairs (many contact samples fall on one pair of cells; the half
        # distances of one pair agree, so their length-weighted mean is that value)
        pair, inv = np.unique(np.stack([i, j], axis=1), axis=0, return_inverse=True)
        inv = np.ravel(inv)
        keep = pair[:, 0] != pair[:, 1]
        geom = np.bincount(inv, weights=g, minlength=len(pair))
        w = np.where(geom > 0, geom, 1.0)
        cols['i'].append(pair[keep, 0])
        cols['j'].append(pair[keep, 1])
        cols['geom'].append(geom[keep])
        cols['half_i'].append((np.bincount(inv, weights=g * hi, minlength=len(pair)) / w)[keep])
        cols['half_j'].append((np.bincount(inv, weights=g * hj, minlength=len(pair)) / w)[keep])
        cols['conductor'].append(np.full(int(keep.sum()), k))
    out = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in cols.items()}
    for k in ('i', 'j', 'conductor'):
        out[k] = out[k].astype(int)
    return Links(**out)


def conductor_links(sc: Spacecraft, nodalization=None) -> Links:
    """Return the conductor links of ``sc`` at ``nodalization`` (default dense; any n). Cached."""
    nod = sc.dense_nodalization if nodalization is None else tuple(int(n) for n in nodalization)
    return _links(sc, nod)


def max_links(sc: Spacecraft) -> int:
    """
    Return an upper bound of ``len(conductor_links(sc, nod))`` over nodalizations to dense.

    The padded layout pads its links to it, so one bucket keeps one shape.
    """
    total = 0
    for c in sc.conductors:
        if c.kind == 'contact':
            total += 4 * CONTACT_SAMPLES
        elif c.kind == 'surface':
            total += (sc.surfaces[sc.surface_index(c.a)].node_count(sc.node_limits.dense)
                      * sc.surfaces[sc.surface_index(c.b)].node_count(sc.node_limits.dense))
        else:
            total += 1
    return total
