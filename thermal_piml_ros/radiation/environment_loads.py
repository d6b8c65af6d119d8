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
Absorbed environmental loads per dense node: direct solar, albedo and Earth IR.

All loads are absorbed power per dense node in W (SPEC sections 4 and 6), for a
sun unit vector ``s`` in the body frame (:mod:`thermal_piml_ros.geometry.orbit`).

* **Direct solar**: ``alpha S A_proj f_lit``. ``A_proj`` is the exact projected
  area of the node towards the sun (rectangle: ``A |n . s|`` on the lit
  radiating side, zero on the back of a one-sided face; cylinder segment:
  ``2 r dl sin(angle(axis, s))``). ``f_lit`` is the self-shadowing factor: shadow
  rays are cast towards the sun from a regular grid of sample points on the
  node (``RECT_GRID`` x ``RECT_GRID`` per rectangle cell, ``CYL_AXIAL`` x
  ``CYL_AZIMUTH`` per cylinder segment) and ``f_lit`` is the cosine-weighted
  fraction that no part of the spacecraft blocks. Zero in eclipse (applied by
  the caller, :func:`load_components`).
* **Albedo**: the Earth is a Lambertian reflector of the sun with albedo ``a``;
  a point of the Earth whose local solar zenith angle is ``z`` has radiance
  ``a S max(cos z, 0) / pi``. Integrating over the part of the Earth a node sees
  (with occlusion by the spacecraft, from the view-factor rays binned by the
  Earth point they reach) gives ``alpha a S A_rad sum_k w_k max(n_k . s, 0)``,
  with ``w_k`` the node's view factor to Earth bin k and ``n_k`` the Earth
  normal there. This is the "view factor to the sunlit Earth" weighted by the
  local illumination; it falls off smoothly across the terminator and is not
  zero in eclipse near the terminator (as in reality).
* **Earth IR**: ``epsilon q_IR A_rad F_earth`` (the Earth as a uniform diffuse
  emitter of ``q_IR`` W/m^2 at its surface; a gray node absorbs with its IR
  emissivity). Constant around the orbit for a nadir-pointing spacecraft.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.geometry.mesh import cylinder_frame, dense_mesh
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.radiation.raytrace import any_hit_grouped, build_scene, shadow_candidates

RECT_GRID = 8            # sun sample points per rectangle node: RECT_GRID^2
CYL_AXIAL = 4            # sun sample points per cylinder node: CYL_AXIAL x CYL_AZIMUTH
CYL_AZIMUTH = 32
SHADOW_RAYS_PER_BATCH = 1 << 15


def node_optical_properties(sc: Spacecraft):
    """(alpha (N,), epsilon (N,)) of every dense node."""
    mesh = dense_mesh(sc)
    alpha = np.array([sc.material_of(s).absorptivity for s in sc.surfaces])
    eps = np.array([sc.material_of(s).emissivity for s in sc.surfaces])
    return alpha[mesh.surface_of], eps[mesh.surface_of]


@dataclass(frozen=True, eq=False)
class SunSamples:
    """
    Sample points for the shadow rays, sorted by node.

    Position (P, 3), unit normal (P, 3) (the front normal for rectangles), node (P,),
    surface (P,), two-sided flag (P,), cylinder flag (P,).
    """

    points: np.ndarray
    normals: np.ndarray
    node: np.ndarray
    surface: np.ndarray
    two_sided: np.ndarray
    cylinder: np.ndarray


def sun_samples(sc: Spacecraft, rect_grid: int = RECT_GRID, cyl_axial: int = CYL_AXIAL,
                cyl_azimuth: int = CYL_AZIMUTH) -> SunSamples:
    mesh = dense_mesh(sc)
    pts, nrm, node, surf, two, cyl = [], [], [], [], [], []
    for s, surface in enumerate(sc.surfaces):
        n = mesh.nodalization[s]
        off = int(mesh.offsets[s])
        if surface.is_2d:
            u, v = np.asarray(surface.u, float), np.asarray(surface.v, float)
            c = (np.arange(n * rect_grid) + 0.5) / (n * rect_grid)   # fine grid over the face
            aa, bb = np.meshgrid(c, c, indexing='ij')
            p = np.asarray(surface.origin) + aa.reshape(-1, 1) * u + bb.reshape(-1, 1) * v
            i = (aa.ravel() * n).astype(int)
            j = (bb.ravel() * n).astype(int)
            pts.append(p)
            nrm.append(np.broadcast_to(surface.normal, p.shape))
            node.append(off + i * n + j)
            two.append(np.full(len(p), surface.sides == 2))
            cyl.append(np.zeros(len(p), bool))
        else:
            ax, e1, e2 = cylinder_frame(surface)
            sa = (np.arange(n * cyl_axial) + 0.5) / (n * cyl_axial)
            phi = (np.arange(cyl_azimuth) + 0.5) / cyl_azimuth * 2.0 * math.pi
            ss, pp = np.meshgrid(sa, phi, indexing='ij')
            radial = (np.cos(pp).reshape(-1, 1) * e1 + np.sin(pp).reshape(-1, 1) * e2)
            p = (np.asarray(surface.origin) + ss.reshape(-1, 1) * np.asarray(surface.axis)
                 + surface.radius * radial)
            pts.append(p)
            nrm.append(radial)
            node.append(off + (ss.ravel() * n).astype(int))
            two.append(np.zeros(len(p), bool))
            cyl.append(np.ones(len(p), bool))
        surf.append(np.full(len(pts[-1]), s))
    node = np.concatenate(node)
    order = np.argsort(node, kind='stable')
    return SunSamples(points=np.concatenate(pts)[order], normals=np.concatenate(nrm)[order],
                      node=node[order], surface=np.concatenate(surf)[order],
                      two_sided=np.concatenate(two)[order], cylinder=np.concatenate(cyl)[order])


def node_hulls(sc: Spacecraft):
    """
    Return (hull (N, 4, 3), inflate (N,), surface (N,)) of every dense node.

    The cell corners of a rectangle node, the segment end centres (inflated by the radius)
    of a cylinder node (for :func:`~.raytrace.shadow_candidates`).
    """
    mesh = dense_mesh(sc)
    hull = np.zeros((mesh.n_nodes, 4, 3))
    inflate = np.zeros(mesh.n_nodes)
    for s, surface in enumerate(sc.surfaces):
        sl = mesh.surface_slice(s)
        n = mesh.nodalization[s]
        k = np.arange(n)
        o = np.asarray(surface.origin, float)
        if surface.is_2d:
            u, v = np.asarray(surface.u, float) / n, np.asarray(surface.v, float) / n
            ii, jj = np.meshgrid(k, k, indexing='ij')
            c = o + ii.reshape(-1, 1) * u + jj.reshape(-1, 1) * v
            hull[sl] = np.stack([c, c + u, c + u + v, c + v], axis=1)
        else:
            a = np.asarray(surface.axis, float) / n
            c = o + k[:, None] * a
            hull[sl] = np.stack([c, c + a, c, c + a], axis=1)
            inflate[sl] = surface.radius
    return hull, inflate, mesh.surface_of


def projected_areas(sc: Spacecraft, sun: np.ndarray) -> np.ndarray:
    """(M, N) exact unshadowed projected area of every node towards the sun, m^2."""
    mesh = dense_mesh(sc)
    sun = np.atleast_2d(sun)
    out = np.zeros((len(sun), mesh.n_nodes))
    for s, surface in enumerate(sc.surfaces):
        sl = mesh.surface_slice(s)
        a = mesh.areas[sl][None, :]
        if surface.is_2d:
            c = sun @ surface.normal
            c = np.abs(c) if surface.sides == 2 else np.maximum(c, 0.0)
            out[:, sl] = a * c[:, None]
        else:
            ax = np.asarray(surface.axis) / surface.length
            sin_g = np.sqrt(np.clip(1.0 - (sun @ ax) ** 2, 0.0, None))
            out[:, sl] = a / math.pi * sin_g[:, None]     # 2 r dl sin g = A sin g / pi
    return out


def _row_groups(masks: np.ndarray):
    """Return the unique rows of a (R, S) bool array and the row -> unique index map."""
    if masks.shape[1] <= 62:
        code = masks.astype(np.int64) @ (np.int64(1) << np.arange(masks.shape[1], dtype=np.int64))
        codes, first, inv = np.unique(code, return_index=True, return_inverse=True)
        return masks[first], inv
    uniq, inv = np.unique(masks, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


def lit_fractions(sc: Spacecraft, sun: np.ndarray, samples: SunSamples | None = None):
    """
    (M, N) cosine-weighted fraction of every node that the sun reaches (self-shadowing).

    Nodes that face away from the sun get 0.
    """
    samples = sun_samples(sc) if samples is None else samples
    scene = build_scene(sc)
    n_nodes = dense_mesh(sc).n_nodes
    n_s = len(sc.surfaces)
    sun = np.atleast_2d(np.asarray(sun, float))
    starts = np.searchsorted(samples.node, np.arange(n_nodes + 1))  # samples sorted by node
    counts = np.diff(starts)
    total = np.zeros((len(sun), n_nodes))
    shade = np.zeros_like(total)
    hulls = node_hulls(sc)
    per = 32
    for m0 in range(0, len(sun), per):
        ms = np.arange(m0, min(len(sun), m0 + per))
        cos = np.einsum('pc,mc->pm', samples.normals, sun[ms])         # (P, mb)
        cos = np.where(samples.two_sided[:, None], np.abs(cos), np.maximum(cos, 0.0))
        cos[cos < 1e-12] = 0.0
        total[ms] = np.add.reduceat(cos, starts[:-1], axis=0).T
        # only the parts that can shadow a node for this sun are tested
        cand = shadow_candidates(scene, sun[ms], hulls).reshape(-1, n_s)  # (mb * N, S)
        need = np.flatnonzero(cand.any(axis=1) & (total[ms] > 0).reshape(-1))
        if len(need) == 0:
            continue
        masks, group = _row_groups(cand[need])
        mi, node = np.divmod(need, n_nodes)
        k = counts[node]
        pi = np.repeat(starts[node] - np.cumsum(k) + k, k) + np.arange(k.sum())
        mi, group = np.repeat(mi, k), np.repeat(group, k)
        c = cos[pi, mi]
        lit = c > 0.0
        pi, mi, group, c = pi[lit], mi[lit], group[lit], c[lit]
        blocked = any_hit_grouped(scene, samples.points[pi], sun[ms[mi]], group, masks,
                                  exclude=samples.surface[pi])
        key = mi[blocked] * n_nodes + samples.node[pi[blocked]]
        shade[ms] = np.bincount(key, weights=c[blocked],
                                minlength=len(ms) * n_nodes).reshape(len(ms), n_nodes)
    with np.errstate(invalid='ignore', divide='ignore'):
        lit = np.where(total > 0, 1.0 - shade / np.where(total > 0, total, 1.0), 0.0)
    lit[lit < 1e-9] = 0.0                      # fully shadowed: exactly 0, not round-off
    return lit


def solar_loads(sc: Spacecraft, sun: np.ndarray, samples: SunSamples | None = None) -> np.ndarray:
    """(M, N) absorbed direct solar power, W, for sun unit vectors (M, 3) (ignores eclipse)."""
    sun = np.atleast_2d(np.asarray(sun, float))
    alpha, _ = node_optical_properties(sc)
    return (sc.environment.solar_constant * alpha[None, :] * projected_areas(sc, sun)
            * lit_fractions(sc, sun, samples))


def albedo_loads(sc: Spacecraft, vf, sun: np.ndarray) -> np.ndarray:
    """(M, N) absorbed albedo power, W. ``vf``: :class:`~.viewfactors.ViewFactorData`."""
    sun = np.atleast_2d(np.asarray(sun, float))
    alpha, _ = node_optical_properties(sc)
    env = sc.environment
    lit = np.maximum(vf.earth_normals @ sun.T, 0.0)             # (K, M)
    factor = (vf.earth_weights @ lit).T                         # (M, N) sunlit-Earth view factor
    return env.solar_constant * env.albedo * (alpha * vf.A_rad)[None, :] * factor


def earth_ir_loads(sc: Spacecraft, vf) -> np.ndarray:
    """(N,) absorbed Earth IR power, W (constant around the orbit)."""
    _, eps = node_optical_properties(sc)
    return sc.environment.earth_ir * eps * vf.A_rad * vf.F_earth


@dataclass(frozen=True, eq=False)
class LoadComponents:
    """
    Load components at M orbit positions, N dense nodes (W).

    solar_sunlit (M, N): direct solar as if the sun were visible (eclipse not applied).
    albedo (M, N); earth_ir (N,); eclipse (M,) bool; sun (M, 3) body-frame sun vectors.
    """

    solar_sunlit: np.ndarray
    albedo: np.ndarray
    earth_ir: np.ndarray
    eclipse: np.ndarray
    sun: np.ndarray

    @property
    def solar(self) -> np.ndarray:
        return np.where(self.eclipse[:, None], 0.0, self.solar_sunlit)

    @property
    def total(self) -> np.ndarray:
        return self.solar + self.albedo + self.earth_ir[None, :]


def load_components(sc: Spacecraft, vf, beta_deg: float, orbit_angle_deg,
                    samples: SunSamples | None = None) -> LoadComponents:
    """All load components at the orbit angles (M,) in degrees for one beta."""
    sun = orbit.sun_body(beta_deg, orbit_angle_deg)
    return LoadComponents(solar_sunlit=solar_loads(sc, sun, samples),
                          albedo=albedo_loads(sc, vf, sun), earth_ir=earth_ir_loads(sc, vf),
                          eclipse=orbit.in_eclipse(sc.environment, beta_deg, orbit_angle_deg),
                          sun=sun)
