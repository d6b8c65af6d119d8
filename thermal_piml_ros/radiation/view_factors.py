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
Monte Carlo view factors between dense nodes, to space and to the Earth.

Every dense node emits ``n_rays`` diffuse (cosine-weighted) rays from points
spread over its own area: rectangles from the side ``u x v`` points to (both
sides, half the rays each, for ``sides = 2``), cylinders from the outer lateral
surface about the local radial normal. Rays are traced against every part of
the spacecraft (:mod:`thermal_piml_ros.radiation.raytrace`); a ray that

* hits the radiating side of node j counts for ``F[i, j]``;
* hits the back of a one-sided rectangle or the inside of a cylinder is
  blocked (absorbed by an insulated, non-radiating face) and counts for
  nobody; its share ends up in ``F_space`` (reported as ``F_blocked``);
* escapes counts for space; if it also points into the Earth's disc (the cone
  of half-angle asin(R / (R + h)) about +Z, nadir) it counts for ``F_earth`` and
  is binned by the point of the Earth it reaches (for the albedo model in
  :mod:`thermal_piml_ros.radiation.environment_loads`).

Sampling is randomized quasi-Monte Carlo: one scrambled Sobol set of
``n_rays`` points in 4D (2 for the position, 2 for the direction), shifted by
a per-node random offset (Cranley-Patterson rotation). The estimate is
unbiased; its error is at most that of plain Monte Carlo, so the stated
standard error per entry, ``sqrt(F (1 - F) / n_rays)``, is a conservative bound.

Reciprocity is enforced on the exchange ``G_ij = (A_i F_ij + A_j F_ji) / 2``
(``A = A_rad``), rescaled symmetrically so that each row keeps its raw sum (so
``F_space`` stays the raw escape fraction), then ``F = G / A`` and ``F_space =
1 - sum_j F_ij`` (the summation rule holds to round-off); see
:func:`enforce_reciprocity`. ``A_rad`` is the radiating area: a rectangle node's area times its
number of sides, a cylinder node's lateral area.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import sys
import warnings

import numpy as np

from thermal_piml_ros.geometry.mesh import cylinder_frame, dense_mesh, radiating_areas
from thermal_piml_ros.geometry.orbit import earth_half_angle_rad, limb_central_angle_rad
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.radiation.raytrace import (build_scene, first_hits_grouped, node_index,
                                                 side_candidates)

DEFAULT_RAYS = 32768                 # rays per dense node
EARTH_RINGS = 24                     # Earth bins: rings of equal central-angle width ...
EARTH_AZIMUTHS = 36                  # ... times azimuth sectors
RAYS_PER_BATCH = 1 << 15             # small batches stay in cache: faster


@dataclass(frozen=True, eq=False)
class ViewFactorData:
    """
    Diffuse view factors of the dense mesh (SPEC section 4 order), N nodes.

    F: (N, N) from node i to node j, relative to A_rad[i].
    F_space: (N,) 1 - sum_j F[i, j] (space includes the Earth).
    A_rad: (N,) radiating area per node, m^2.
    stderr_max: largest standard error of any entry (F, F_space, F_earth).
    n_rays: rays per node.
    F_earth: (N,) view factor to the Earth's disc (part of F_space).
    earth_weights: (N, K) F_earth split over K Earth bins (rows sum to F_earth).
    earth_normals: (K, 3) outward Earth surface normal at each bin centre, body frame.
    F_blocked: (N,) fraction of rays absorbed by non-radiating faces.
    stderr_rms: rms standard error over the non-zero entries.
    reciprocity_error: reciprocity of the raw (not yet symmetrized) surface-to-surface
      view factors, max |A_a F_ab - A_b F_ba| / min(A_a, A_b) (view-factor units): an
      independent check of the tracer (emission and reception of every primitive).
    """

    F: np.ndarray
    F_space: np.ndarray
    A_rad: np.ndarray
    stderr_max: float
    n_rays: int
    seed: int = 0
    F_earth: np.ndarray | None = None
    earth_weights: np.ndarray | None = None
    earth_normals: np.ndarray | None = None
    F_blocked: np.ndarray | None = None
    stderr_rms: float = 0.0
    reciprocity_error: float = 0.0

    @property
    def n_nodes(self) -> int:
        return len(self.A_rad)


def node_surface(sc: Spacecraft) -> np.ndarray:
    """(N,) surface index of every dense node."""
    return np.repeat(np.arange(len(sc.surfaces)), np.diff(sc.dense_offsets))


def earth_bin_normals(sc: Spacecraft, rings: int = EARTH_RINGS,
                      azimuths: int = EARTH_AZIMUTHS) -> np.ndarray:
    """(K, 3) Earth surface normal (body frame) at the centre of each Earth bin."""
    lam0 = limb_central_angle_rad(sc.environment)
    lam = (np.arange(rings) + 0.5) / rings * lam0
    phi = (np.arange(azimuths) + 0.5) / azimuths * 2.0 * math.pi
    ll, pp = np.meshgrid(lam, phi, indexing='ij')
    return np.stack([np.sin(ll) * np.cos(pp), np.sin(ll) * np.sin(pp), -np.cos(ll)],
                    axis=-1).reshape(-1, 3)


def earth_bin_of(dirs: np.ndarray, sc: Spacecraft, rings: int = EARTH_RINGS,
                 azimuths: int = EARTH_AZIMUTHS) -> np.ndarray:
    """Earth bin of every direction (R, 3) that points into the Earth's disc."""
    env = sc.environment
    big_h = (env.earth_radius_km + env.altitude_km) / env.earth_radius_km
    psi = np.arccos(np.clip(dirs[:, 2], -1.0, 1.0))
    lam = np.arcsin(np.clip(big_h * np.sin(psi), 0.0, 1.0)) - psi
    ring = np.clip((lam / limb_central_angle_rad(env) * rings).astype(int), 0, rings - 1)
    phi = np.mod(np.arctan2(dirs[:, 1], dirs[:, 0]), 2.0 * math.pi)
    az = np.clip((phi / (2.0 * math.pi) * azimuths).astype(int), 0, azimuths - 1)
    return ring * azimuths + az


def _node_geometry(sc: Spacecraft):
    """Per dense node: kind (0 rect, 1 cyl), cell corner, cell edges, normal/frame, sides."""
    mesh = dense_mesh(sc)
    n_nodes = mesh.n_nodes
    corner = np.zeros((n_nodes, 3))
    eu = np.zeros((n_nodes, 3))
    ev = np.zeros((n_nodes, 3))
    e3 = np.zeros((n_nodes, 3))       # rect: unit normal; cyl: unit axis
    e1 = np.zeros((n_nodes, 3))       # rect: unit u; cyl: radial frame e1
    e2 = np.zeros((n_nodes, 3))       # rect: unit normal x u; cyl: radial frame e2
    radius = np.zeros(n_nodes)
    two = np.zeros(n_nodes, bool)
    kind = np.zeros(n_nodes, int)
    for s, surface in enumerate(sc.surfaces):
        sl = mesh.surface_slice(s)
        n = mesh.nodalization[s]
        k = np.arange(n)
        if surface.is_2d:
            u, v = np.asarray(surface.u, float), np.asarray(surface.v, float)
            ii, jj = np.meshgrid(k, k, indexing='ij')
            corner[sl] = (np.asarray(surface.origin) + ii.reshape(-1, 1) / n * u
                          + jj.reshape(-1, 1) / n * v)
            eu[sl], ev[sl] = u / n, v / n
            nrm = surface.normal
            t1 = u / np.linalg.norm(u)
            e3[sl], e1[sl], e2[sl] = nrm, t1, np.cross(nrm, t1)
            two[sl] = surface.sides == 2
        else:
            ax, f1, f2 = cylinder_frame(surface)
            corner[sl] = np.asarray(surface.origin) + k[:, None] / n * np.asarray(surface.axis)
            eu[sl] = np.asarray(surface.axis) / n
            e3[sl], e1[sl], e2[sl] = ax, f1, f2
            radius[sl] = surface.radius
            kind[sl] = 1
    return {'kind': kind, 'corner': corner, 'eu': eu, 'ev': ev, 'e1': e1, 'e2': e2, 'e3': e3,
            'radius': radius, 'two': two, 'surface': mesh.surface_of}


def _emit(geo: dict, nodes: np.ndarray, q: np.ndarray):
    """
    Return origins, directions (c * n, 3) and back-side flags (c * n,) of the rays.

    The rays of ``nodes`` (c,), from unit samples ``q`` (c, n, 4). All nodes in one call
    are of one kind.
    """
    g = {k: v[nodes][:, None] for k, v in geo.items()}
    sin_t = np.sqrt(q[..., 2])[..., None]
    cos_t = np.sqrt(1.0 - q[..., 2])[..., None]
    phi = 2.0 * math.pi * q[..., 3][..., None]
    if geo['kind'][nodes[0]] == 0:
        two = g['two'][..., None]
        back = two & (q[..., 0] >= 0.5)[..., None]
        a = np.where(two, np.mod(2.0 * q[..., 0], 1.0)[..., None], q[..., 0][..., None])
        pos = g['corner'] + a * g['eu'] + q[..., 1][..., None] * g['ev']
        sign = np.where(back, -1.0, 1.0)
        d = (sin_t * np.cos(phi) * g['e1'] + sin_t * np.sin(phi) * g['e2']
             + cos_t * sign * g['e3'])
    else:
        az = 2.0 * math.pi * q[..., 1][..., None]
        radial = np.cos(az) * g['e1'] + np.sin(az) * g['e2']
        pos = g['corner'] + q[..., 0][..., None] * g['eu'] + g['radius'][..., None] * radial
        tang = np.cross(g['e3'], radial)
        d = sin_t * np.cos(phi) * g['e3'] + sin_t * np.sin(phi) * tang + cos_t * radial
        back = np.zeros(q.shape[:2], bool)
    return pos.reshape(-1, 3), d.reshape(-1, 3), back.reshape(-1)


def _sobol(n: int, seed: int) -> np.ndarray:
    from scipy.stats import qmc
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')          # balance warning for n not a power of 2
        return qmc.Sobol(d=4, scramble=True, seed=seed).random(n)


def compute_view_factors(sc: Spacecraft, n_rays: int | None = None, seed: int = 0,
                         progress: bool = False) -> ViewFactorData:
    """Trace ``n_rays`` rays per dense node (default :data:`DEFAULT_RAYS`); no caching."""
    n_rays = DEFAULT_RAYS if n_rays is None else int(n_rays)
    if n_rays < 1:
        raise ValueError(f'n_rays must be >= 1, got {n_rays}')
    mesh = dense_mesh(sc)
    n_nodes = mesh.n_nodes
    scene = build_scene(sc)
    geo = _node_geometry(sc)
    offsets = np.asarray(mesh.offsets)
    n_dim = np.asarray(mesh.nodalization, int)
    is_2d = np.array([s.is_2d for s in sc.surfaces])
    normals = earth_bin_normals(sc)
    n_bins = len(normals)
    cos_rho = math.cos(earth_half_angle_rad(sc.environment))

    rng = np.random.default_rng(seed)
    base = _sobol(n_rays, seed)
    shifts = rng.random((n_nodes, 4))

    counts = np.zeros((n_nodes, n_nodes))
    earth = np.zeros((n_nodes, n_bins))
    blocked = np.zeros(n_nodes)
    masks = side_candidates(scene)
    per = max(1, RAYS_PER_BATCH // n_rays)
    chunks = []
    for s in range(len(sc.surfaces)):
        ids = np.arange(offsets[s], offsets[s + 1])
        chunks += [ids[i:i + per] for i in range(0, len(ids), per)]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_nodes, desc='view factors', unit='node', file=sys.stderr)
    for nodes in chunks:
        c = len(nodes)
        q = np.mod(base[None, :, :] + shifts[nodes][:, None, :], 1.0)
        origins, dirs, back = _emit(geo, nodes, q)
        src = np.repeat(np.arange(c), n_rays)
        surf = geo['surface'][nodes][src]
        hits = first_hits_grouped(scene, origins, dirs, 2 * surf + back, masks, exclude=surf)
        dst = node_index(hits, offsets, n_dim, is_2d)
        rad = hits.radiating
        counts[nodes] += np.bincount(src[rad] * n_nodes + dst[rad],
                                     minlength=c * n_nodes).reshape(c, n_nodes)
        blocked[nodes] += np.bincount(src[(hits.surface >= 0) & ~rad], minlength=c)
        to_earth = (hits.surface < 0) & (dirs[:, 2] > cos_rho)
        bins = earth_bin_of(dirs[to_earth], sc)
        earth[nodes] += np.bincount(src[to_earth] * n_bins + bins,
                                    minlength=c * n_bins).reshape(c, n_bins)
        if bar is not None:
            bar.update(c)
    if bar is not None:
        bar.close()
    return _finish(sc, counts / n_rays, earth / n_rays, blocked / n_rays, normals, n_rays, seed)


def enforce_reciprocity(f_raw: np.ndarray, a_rad: np.ndarray, iterations: int = 200):
    """
    Reciprocal view factors from a raw estimate; return (F, F_space).

    The exchange ``G = A F`` is symmetrized, ``G_ij = (A_i F_ij + A_j F_ji) / 2``, then
    scaled symmetrically, ``G_ij x_i x_j``, so that every row keeps the raw row sum
    (symmetric Sinkhorn iteration; the correction is noise-sized and bounded to a
    factor 2). The space view factor then stays the raw escape fraction (zero for an
    enclosure). Rows still above 1 are scaled down symmetrically;
    ``F_space = 1 - sum_j F_ij``.
    """
    g = a_rad[:, None] * f_raw
    g = 0.5 * (g + g.T)
    target = a_rad * f_raw.sum(axis=1)
    active = (target > 0) & (g.sum(axis=1) > 0)
    x = np.ones(len(a_rad))
    for _ in range(iterations):
        row = x * (g @ x)
        if not active.any() or np.abs(row[active] / target[active] - 1.0).max() < 1e-14:
            break
        x = np.where(active, np.clip(x * np.sqrt(target / np.where(row > 0, row, 1.0)), 0.5, 2.0),
                     x)
    g = g * x[:, None] * x[None, :]
    row = g.sum(axis=1) / a_rad
    scale = np.where(row > 1.0, 1.0 / np.where(row > 0, row, 1.0), 1.0)
    g = g * np.minimum(scale[:, None], scale[None, :])
    g = 0.5 * (g + g.T)                                  # exactly symmetric
    f = g / a_rad[:, None]
    f_space = 1.0 - f.sum(axis=1)
    return f, np.maximum(f_space, 0.0)


def _finish(sc, f_raw, earth, blocked, normals, n_rays, seed) -> ViewFactorData:
    a_rad = radiating_areas(sc, sc.dense_nodalization)
    f, f_space = enforce_reciprocity(f_raw, a_rad)
    f_earth = earth.sum(axis=1)
    over = f_earth > f_space
    if over.any():                        # statistical noise of the symmetrization
        k = np.where(over, f_space / np.where(f_earth > 0, f_earth, 1.0), 1.0)
        earth = earth * k[:, None]
        f_earth = earth.sum(axis=1)

    def se(x):
        return np.sqrt(np.clip(x * (1.0 - x), 0.0, None) / n_rays)

    errs = np.concatenate([se(f_raw).ravel(), se(f_space), se(f_earth)])
    nz = np.concatenate([f_raw.ravel(), f_space, f_earth]) > 0
    rms = float(np.sqrt(np.mean(errs[nz] ** 2))) if nz.any() else 0.0
    # surface-level reciprocity of the raw estimate: an independent check of the tracer
    onehot = np.eye(len(sc.surfaces))[node_surface(sc)]
    g = onehot.T @ (a_rad[:, None] * f_raw) @ onehot
    area = onehot.T @ a_rad
    recip = float((np.abs(g - g.T) / np.minimum(area[:, None], area[None, :])).max())
    return ViewFactorData(F=f, F_space=f_space, A_rad=a_rad, stderr_max=float(errs.max()),
                          n_rays=int(n_rays), seed=int(seed), F_earth=f_earth,
                          earth_weights=earth, earth_normals=normals, F_blocked=blocked,
                          stderr_rms=rms, reciprocity_error=recip)


def surface_view_factors(sc: Spacecraft, vf: ViewFactorData) -> np.ndarray:
    """(S, S) surface-to-surface view factors aggregated from the node ones (area weighted)."""
    mesh = dense_mesh(sc)
    n_s = len(sc.surfaces)
    onehot = np.zeros((vf.n_nodes, n_s))
    onehot[np.arange(vf.n_nodes), mesh.surface_of] = 1.0
    g = onehot.T @ (vf.A_rad[:, None] * vf.F) @ onehot
    return g / (onehot.T @ vf.A_rad)[:, None]
