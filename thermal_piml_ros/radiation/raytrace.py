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
Vectorized ray casting against the spacecraft's own surfaces.

The spacecraft is a set of primitives, one per surface (SPEC section 3):

* a **rectangle** ``origin + a u + b v`` (a, b in [0, 1]). With ``sides = 1`` only
  the side that ``u x v`` points to radiates and absorbs; its back is opaque,
  absorbing and insulated: a ray hitting it is *blocked* and belongs to nobody.
  With ``sides = 2`` both sides radiate (one node, both faces).
* a **finite cylinder** (lateral surface only, open ends) ``base + s axis +
  r (cos phi e1 + sin phi e2)``, s in [0, 1]. The outer lateral surface radiates;
  the inner one (reachable only through an open end) is opaque and blocks.

:func:`first_hits` returns the nearest hit of every ray (one numpy pass per
batch over all primitives of the scene);
:func:`any_hit` is the cheaper shadow-ray test. A ray never hits the surface
it starts from when that surface is given in ``exclude`` (exact: a plane cannot
see itself and the outside of a cylinder is convex).

Arrays: ``origins`` and ``dirs`` are (R, 3) in the body frame (m, unit vectors).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from thermal_piml_ros.geometry.spacecraft import Spacecraft

NO_HIT = -1


@dataclass(frozen=True, eq=False)
class Scene:
    """
    Primitives of a spacecraft, in arrays ready for batched intersection.

    ``rect_surface`` (P,) / ``cyl_surface`` (Q,) map primitive rows to surface
    indices (file order). ``eps`` (m) is the minimum hit distance.
    """

    n_surfaces: int
    rect_surface: np.ndarray   # (P,)
    r_origin: np.ndarray       # (P, 3)
    r_u: np.ndarray            # (P, 3)
    r_v: np.ndarray            # (P, 3)
    r_n: np.ndarray            # (P, 3) unit normal u x v
    r_two_sided: np.ndarray    # (P,) bool
    cyl_surface: np.ndarray    # (Q,)
    c_base: np.ndarray         # (Q, 3)
    c_axis: np.ndarray         # (Q, 3) unit axis
    c_length: np.ndarray       # (Q,)
    c_radius: np.ndarray       # (Q,)
    scale: float
    eps: float
    hull: np.ndarray = None    # (S, 4, 3) rectangle corners / cylinder end centres (repeated)
    inflate: np.ndarray = None  # (S,) cylinder radius (0 for rectangles), for hull extents
    _subsets: dict = field(default_factory=dict, repr=False)

    @property
    def n_rect(self) -> int:
        return len(self.rect_surface)

    @property
    def n_cyl(self) -> int:
        return len(self.cyl_surface)


def build_scene(sc: Spacecraft) -> Scene:
    """Build the ray-tracing scene of a spacecraft (one primitive per surface)."""
    rects = [(i, s) for i, s in enumerate(sc.surfaces) if s.is_2d]
    cyls = [(i, s) for i, s in enumerate(sc.surfaces) if not s.is_2d]

    def arr(rows, width=3):
        return np.asarray(rows, float).reshape(-1, width)

    r_u = arr([s.u for _, s in rects])
    r_v = arr([s.v for _, s in rects])
    r_n = np.cross(r_u, r_v)
    if len(rects):
        r_n /= np.linalg.norm(r_n, axis=1, keepdims=True)
    c_axis = arr([s.axis for _, s in cyls])
    c_len = np.linalg.norm(c_axis, axis=1)
    if len(cyls):
        c_axis = c_axis / c_len[:, None]
    hull = np.zeros((len(sc.surfaces), 4, 3))
    inflate = np.zeros(len(sc.surfaces))
    for i, s in enumerate(sc.surfaces):
        o = np.asarray(s.origin, float)
        if s.is_2d:
            u, v = np.asarray(s.u, float), np.asarray(s.v, float)
            hull[i] = [o, o + u, o + u + v, o + v]
        else:
            a = np.asarray(s.axis, float)
            hull[i] = [o, o + a, o, o + a]
            inflate[i] = s.radius
    scale = float(max(np.ptp(hull.reshape(-1, 3), axis=0).max() + 2.0 * inflate.max(), 1e-3))
    return Scene(
        n_surfaces=len(sc.surfaces),
        rect_surface=np.asarray([i for i, _ in rects], int),
        r_origin=arr([s.origin for _, s in rects]), r_u=r_u, r_v=r_v, r_n=r_n,
        r_two_sided=np.asarray([s.sides == 2 for _, s in rects], bool),
        cyl_surface=np.asarray([i for i, _ in cyls], int),
        c_base=arr([s.origin for _, s in cyls]), c_axis=c_axis, c_length=c_len,
        c_radius=np.asarray([s.radius for _, s in cyls], float),
        scale=scale, eps=1e-9 * scale, hull=hull, inflate=inflate)


def subset(scene: Scene, keep: np.ndarray) -> Scene:
    """Return the scene restricted to the surfaces where ``keep`` (S,) is True (cached)."""
    keep = np.asarray(keep, bool)
    key = keep.tobytes()
    if key not in scene._subsets:
        r = keep[scene.rect_surface]
        c = keep[scene.cyl_surface]
        scene._subsets[key] = Scene(
            n_surfaces=scene.n_surfaces, rect_surface=scene.rect_surface[r],
            r_origin=scene.r_origin[r], r_u=scene.r_u[r], r_v=scene.r_v[r], r_n=scene.r_n[r],
            r_two_sided=scene.r_two_sided[r], cyl_surface=scene.cyl_surface[c],
            c_base=scene.c_base[c], c_axis=scene.c_axis[c], c_length=scene.c_length[c],
            c_radius=scene.c_radius[c], scale=scene.scale, eps=scene.eps, hull=scene.hull,
            inflate=scene.inflate)
    return scene._subsets[key]


def extents(scene: Scene, direction: np.ndarray):
    """
    (lo, hi) of every surface along unit ``direction`` (..., 3): arrays (..., S).

    Conservative for cylinders (the end circles are inflated by the radius).
    """
    proj = np.einsum('skc,...c->...sk', scene.hull, np.asarray(direction, float))
    return proj.min(axis=-1) - scene.inflate, proj.max(axis=-1) + scene.inflate


def candidates_in_front(scene: Scene, surface: int, normal: np.ndarray) -> np.ndarray:
    """
    Return the (S,) surfaces that reach strictly in front of the plane of ``surface``.

    ``surface`` is a rectangle; in front is the side ``normal`` points to. These are the
    only surfaces its rays can hit.
    """
    normal = np.asarray(normal, float)
    lo, hi = extents(scene, normal)
    keep = hi > float(scene.hull[surface, 0] @ normal) + scene.eps
    keep[surface] = False
    return keep


def side_candidates(scene: Scene) -> np.ndarray:
    """
    Return the (2 S, S) surfaces that rays leaving surface s can hit.

    Row 2 s for the front side (u x v) of a rectangle or the outside of a cylinder, row
    2 s + 1 for the back of a rectangle. A rectangle's rays only reach surfaces in front of
    its plane.
    """
    n_s = scene.n_surfaces
    masks = np.ones((2 * n_s, n_s), bool)
    for r, s in enumerate(scene.rect_surface):
        masks[2 * s] = candidates_in_front(scene, s, scene.r_n[r])
        masks[2 * s + 1] = candidates_in_front(scene, s, -scene.r_n[r])
    idx = np.arange(n_s)
    masks[2 * idx, idx] = masks[2 * idx + 1, idx] = False
    return masks


def shadow_candidates(scene: Scene, sun: np.ndarray, sources=None) -> np.ndarray:
    """
    (M, A, S) bool: surface b may shadow part of source a for sun vector m.

    Sources are the surfaces themselves (A = S) or, with ``sources = (hull (A, 4, 3),
    inflate (A,), surface (A,))``, smaller pieces of them (e.g. the nodes). b must be
    in front of the source's sunlit side (rectangles), reach further towards the sun
    than the source's lowest point, and overlap it seen from the sun (bounding boxes
    in the plane perpendicular to the sun).
    """
    sun = np.atleast_2d(np.asarray(sun, float))
    if sources is None:
        sources = (scene.hull, scene.inflate, np.arange(scene.n_surfaces))
    src_hull, src_inflate, src_surface = sources
    trial = np.where(np.abs(sun[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    p = np.cross(sun, trial)
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    q = np.cross(sun, p)
    tol = scene.eps

    def src_extents(w):
        proj = np.einsum('akc,mc->mak', src_hull, w)
        return proj.min(axis=-1) - src_inflate, proj.max(axis=-1) + src_inflate

    lo_a, _ = src_extents(sun)
    _, hi_b = extents(scene, sun)
    ok = hi_b[:, None, :] > lo_a[:, :, None] + tol
    for w in (p, q):
        lo_a, hi_a = src_extents(w)
        lo_b, hi_b = extents(scene, w)
        ok &= hi_b[:, None, :] > lo_a[:, :, None] - tol
        ok &= lo_b[:, None, :] < hi_a[:, :, None] + tol
    sides = side_candidates(scene)
    back = np.zeros((len(sun), scene.n_surfaces), int)
    back[:, scene.rect_surface] = (np.einsum('mc,rc->mr', sun, scene.r_n) < 0.0)
    ok &= sides[2 * src_surface[None, :] + back[:, src_surface]]
    return ok


@dataclass(frozen=True, eq=False)
class Hits:
    """
    Nearest hit per ray (R,).

    Distance ``t`` (inf when none), ``surface`` (NO_HIT when none), ``radiating`` (False
    for the back of a one-sided rectangle and the inside of a cylinder: blocked), and the
    local coordinates of the hit point: rectangles ``a`` along u, ``b`` along v; cylinders
    ``a`` along the axis (``b`` = 0), all in [0, 1].
    """

    t: np.ndarray
    surface: np.ndarray
    radiating: np.ndarray
    a: np.ndarray
    b: np.ndarray


def _dot3(x: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(R, 3) @ (3, K); einsum is ~10x faster than OpenBLAS for an inner size of 3."""
    return np.einsum('ij,jk->ik', x, m)


def _rect_terms(scene: Scene, origins, dirs, exclude):
    """(R, P) hit distance (inf if none), local a, b and front flag for every rectangle."""
    p = scene.n_rect
    m = np.concatenate([scene.r_n, scene.r_u, scene.r_v]).T           # (3, 3P)
    od = _dot3(origins, m)
    dd = _dot3(dirs, m)
    on, ou, ov = od[:, :p], od[:, p:2 * p], od[:, 2 * p:]
    dn, du, dv = dd[:, :p], dd[:, p:2 * p], dd[:, 2 * p:]
    pn = np.einsum('ij,ij->i', scene.r_origin, scene.r_n)
    pu = np.einsum('ij,ij->i', scene.r_origin, scene.r_u)
    pv = np.einsum('ij,ij->i', scene.r_origin, scene.r_v)
    uu = np.einsum('ij,ij->i', scene.r_u, scene.r_u)
    vv = np.einsum('ij,ij->i', scene.r_v, scene.r_v)
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (pn - on) / dn
        a = (ou + t * du - pu) / uu
        b = (ov + t * dv - pv) / vv
    ok = (t > scene.eps) & (a >= 0.0) & (a <= 1.0) & (b >= 0.0) & (b <= 1.0)
    if exclude is not None:
        ok &= scene.rect_surface[None, :] != exclude[:, None]
    t = np.where(ok, t, np.inf)
    front = (dn < 0.0) | scene.r_two_sided[None, :]
    return t, a, b, front


def _cyl_terms(scene: Scene, origins, dirs, exclude):
    """(R, Q) hit distance (inf if none), axial fraction and outer-side flag per cylinder."""
    q = scene.n_cyl
    m = np.concatenate([scene.c_axis, scene.c_base]).T                 # (3, 2Q)
    od = _dot3(origins, m)
    dd = _dot3(dirs, m)
    oa, ob = od[:, :q], od[:, q:]
    da, db = dd[:, :q], dd[:, q:]
    ba = np.einsum('ij,ij->i', scene.c_base, scene.c_axis)
    bb = np.einsum('ij,ij->i', scene.c_base, scene.c_base)
    oo = np.einsum('ij,ij->i', origins, origins)[:, None]
    do = np.einsum('ij,ij->i', dirs, origins)[:, None]
    wa = oa - ba                                  # (O - B) . axis
    dw = do - db                                  # D . (O - B)
    ww = oo - 2.0 * ob + bb                       # |O - B|^2
    qa = 1.0 - da * da                            # |D_perp|^2
    qb = dw - da * wa                             # D_perp . W_perp
    qc = ww - wa * wa - scene.c_radius[None, :] ** 2
    disc = qb * qb - qa * qc
    good = (disc > 0.0) & (qa > 1e-14)
    with np.errstate(divide='ignore', invalid='ignore'):
        sq = np.sqrt(np.where(good, disc, 0.0))
        t1 = (-qb - sq) / qa
        t2 = (-qb + sq) / qa
        s1 = (wa + t1 * da) / scene.c_length
        s2 = (wa + t2 * da) / scene.c_length
    ok1 = good & (t1 > scene.eps) & (s1 >= 0.0) & (s1 <= 1.0)
    ok2 = good & ~ok1 & (t2 > scene.eps) & (s2 >= 0.0) & (s2 <= 1.0)
    if exclude is not None:
        own = scene.cyl_surface[None, :] == exclude[:, None]
        ok1 &= ~own
        ok2 &= ~own
    t = np.where(ok1, t1, np.where(ok2, t2, np.inf))
    s = np.where(ok1, s1, s2)
    return t, s, ok1


def first_hits(scene: Scene, origins: np.ndarray, dirs: np.ndarray,
               exclude: np.ndarray | None = None) -> Hits:
    """Nearest hit of every ray. ``exclude`` (R,) surface index each ray may not hit."""
    origins = np.asarray(origins, float)
    dirs = np.asarray(dirs, float)
    n = len(origins)
    if scene.n_rect + scene.n_cyl == 0:
        return _no_hits(n)
    ts, aa, bb, fr, sid = [], [], [], [], []
    if scene.n_rect:
        t, a, b, front = _rect_terms(scene, origins, dirs, exclude)
        ts.append(t)
        aa.append(a)
        bb.append(b)
        fr.append(front)
        sid.append(scene.rect_surface)
    if scene.n_cyl:
        t, s, outer = _cyl_terms(scene, origins, dirs, exclude)
        ts.append(t)
        aa.append(s)
        bb.append(np.zeros_like(s))
        fr.append(outer)
        sid.append(scene.cyl_surface)
    t = np.concatenate(ts, axis=1)
    k = np.argmin(t, axis=1)
    rows = np.arange(n)
    tk = t[rows, k]
    hit = np.isfinite(tk)
    surface = np.where(hit, np.concatenate(sid)[k], NO_HIT)
    radiating = hit & np.concatenate(fr, axis=1)[rows, k]
    a = np.concatenate(aa, axis=1)[rows, k]
    b = np.concatenate(bb, axis=1)[rows, k]
    return Hits(t=tk, surface=surface, radiating=radiating, a=np.clip(np.nan_to_num(a), 0, 1),
                b=np.clip(np.nan_to_num(b), 0, 1))


def _no_hits(n: int) -> Hits:
    return Hits(t=np.full(n, np.inf), surface=np.full(n, NO_HIT), radiating=np.zeros(n, bool),
                a=np.zeros(n), b=np.zeros(n))


def first_hits_grouped(scene: Scene, origins: np.ndarray, dirs: np.ndarray, group: np.ndarray,
                       masks: np.ndarray, exclude: np.ndarray | None = None) -> Hits:
    """
    Run :func:`first_hits` where ray r can only hit the surfaces in ``masks[group[r]]``.

    ``masks`` is (G, S) bool; rays are traced group by group against the reduced scenes.
    """
    n = len(origins)
    out = _no_hits(n)
    for g in np.unique(group):
        if not masks[g].any():
            continue
        r = np.flatnonzero(group == g)
        h = first_hits(subset(scene, masks[g]), origins[r], dirs[r],
                       None if exclude is None else exclude[r])
        for name in ('t', 'surface', 'radiating', 'a', 'b'):
            getattr(out, name)[r] = getattr(h, name)
    return out


def any_hit(scene: Scene, origins: np.ndarray, dirs: np.ndarray,
            exclude: np.ndarray | None = None) -> np.ndarray:
    """(R,) True where the ray hits any part of the spacecraft (a shadow ray is blocked)."""
    origins = np.asarray(origins, float)
    dirs = np.asarray(dirs, float)
    if len(origins) == 0:
        return np.zeros(0, bool)
    out = np.zeros(len(origins), bool)
    if scene.n_rect:
        out |= np.isfinite(_rect_terms(scene, origins, dirs, exclude)[0]).any(axis=1)
    if scene.n_cyl:
        out |= np.isfinite(_cyl_terms(scene, origins, dirs, exclude)[0]).any(axis=1)
    return out


def any_hit_grouped(scene: Scene, origins: np.ndarray, dirs: np.ndarray, group: np.ndarray,
                    masks: np.ndarray, exclude: np.ndarray | None = None) -> np.ndarray:
    """:func:`any_hit` where ray r can only hit the surfaces in ``masks[group[r]]``."""
    out = np.zeros(len(origins), bool)
    for g in np.unique(group):
        if not masks[g].any():
            continue
        r = np.flatnonzero(group == g)
        out[r] = any_hit(subset(scene, masks[g]), origins[r], dirs[r],
                         None if exclude is None else exclude[r])
    return out


def node_index(hits: Hits, offsets: np.ndarray, n_per_dim: np.ndarray,
               is_2d: np.ndarray) -> np.ndarray:
    """
    Dense node index (SPEC section 4 order) of every hit; NO_HIT where there is none.

    ``offsets`` (S + 1,) node offsets, ``n_per_dim`` (S,) nodes per dimension and
    ``is_2d`` (S,) per surface.
    """
    s = np.where(hits.surface >= 0, hits.surface, 0)
    n = n_per_dim[s]
    i = np.minimum((hits.a * n).astype(int), n - 1)
    j = np.minimum((hits.b * n).astype(int), n - 1)
    local = np.where(is_2d[s], i * n + j, i)
    return np.where(hits.surface >= 0, offsets[s] + local, NO_HIT)
