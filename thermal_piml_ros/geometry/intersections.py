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
Surfaces must not cross each other: the intersection test of the spacecraft parser.

Rectangles are clipped against each other; cylinders are sampled along generator lines
(:data:`_CROSS_SAMPLES` per cylinder) and tested against rectangles and other cylinders.
Touching (a shared edge, a gimbal standing on a face) is allowed within a tolerance.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from thermal_piml_ros.geometry.spacecraft import SpacecraftError, Surface

# Surfaces may touch (share an edge, stand on each other, meet end to end) but not pass
# through each other. Tolerances are relative to the size of the spacecraft.

_CROSS_SAMPLES = 720     # generator lines per cylinder tested against other surfaces


def _rect_frame(s: Surface):
    o, u, v = (np.asarray(x, float) for x in (s.origin, s.u, s.v))
    return o, u, v, s.normal, np.array([o, o + u, o + u + v, o + v])


def _clip_to_rect(p0, p1, rect: Surface, tol: float) -> float:
    """
    Return the length of the part of segment p0-p1 strictly inside ``rect`` shrunk by ``tol``.

    The points are in rect's plane; Liang-Barsky clipping in the rectangle's coordinates.
    """
    o, u, v, _, _ = _rect_frame(rect)
    lo, hi = 0.0, 1.0
    d = p1 - p0
    for e in (u, v):
        ln = float(np.linalg.norm(e))
        a0 = float((p0 - o) @ e) / ln
        da = float(d @ e) / ln
        amin, amax = tol, ln - tol
        if amax <= amin:
            return 0.0
        if abs(da) < 1e-300:
            if not amin < a0 < amax:
                return 0.0
            continue
        t0, t1 = sorted(((amin - a0) / da, (amax - a0) / da))
        lo, hi = max(lo, t0), min(hi, t1)
    return max(0.0, hi - lo) * float(np.linalg.norm(d))


def _rects_cross(a: Surface, b: Surface, tol: float) -> bool:
    """Return True if rectangle b passes through the interior of rectangle a."""
    oa, ua, va, na, _ = _rect_frame(a)
    _, ub, vb, nb, cb = _rect_frame(b)
    d = (cb - oa) @ na                                    # b's corners above a's plane
    if np.all(np.abs(d) <= tol):                          # coplanar: do the areas overlap?
        if abs(abs(float(na @ nb)) - 1.0) > 1e-9:
            return False
        _, _, _, _, ca = _rect_frame(a)
        for axis in (ua, va, ub, vb):
            axis = axis / np.linalg.norm(axis)
            pa, pb = ca @ axis, cb @ axis
            if min(pa.max(), pb.max()) - max(pa.min(), pb.min()) <= tol:
                return False                              # separated (or only touching)
        return True
    if not (d.max() > tol and d.min() < -tol):            # b stays on one side: touching at most
        return False
    pts = []                                              # b intersected with a's plane
    for k in range(4):
        p, q = cb[k], cb[(k + 1) % 4]
        dp, dq = d[k], d[(k + 1) % 4]
        if abs(dp) <= tol:
            pts.append(p)
        elif (dp > tol and dq < -tol) or (dp < -tol and dq > tol):
            pts.append(p + dp / (dp - dq) * (q - p))
    if len(pts) < 2:
        return False
    pts = np.array(pts)
    far = np.argmax(np.linalg.norm(pts - pts[0], axis=1))
    return _clip_to_rect(pts[0], pts[far], a, tol) > tol


def _cylinder_frame(c: Surface):
    ax = np.asarray(c.axis, float) / c.length
    trial = np.array([1.0, 0.0, 0.0]) if abs(ax[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(ax, trial)
    e1 /= np.linalg.norm(e1)
    return ax, e1, np.cross(ax, e1)


def _cylinder_crosses_rect(c: Surface, r: Surface, tol: float) -> bool:
    """Return True if the lateral surface of cylinder c passes through the interior of r."""
    o, u, v, n, _ = _rect_frame(r)
    ax, e1, e2 = _cylinder_frame(c)
    base, length = np.asarray(c.origin, float), c.length
    k = float(ax @ n) * length                            # d(s, phi) = d0 + k s + r m cos(..)
    if abs(k) > tol:
        phi = (np.arange(_CROSS_SAMPLES) + 0.5) / _CROSS_SAMPLES * 2.0 * math.pi
        radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
        start = base + c.radius * radial                  # generator lines start (s = 0)
        s = -((start - o) @ n) / k
        ds = tol / length
        ok = (s > ds) & (s < 1.0 - ds)
        p = start[ok] + s[ok, None] * length * ax
        a = (p - o) @ u / (u @ u)
        b = (p - o) @ v / (v @ v)
        du, dv = tol / np.linalg.norm(u), tol / np.linalg.norm(v)
        return bool(np.any((a > du) & (a < 1 - du) & (b > dv) & (b < 1 - dv)))
    # axis parallel to the plane: the plane cuts the tube along (up to) two generator lines
    d0 = float((base - o) @ n)
    m1, m2 = float(e1 @ n), float(e2 @ n)
    rm = c.radius * math.hypot(m1, m2)
    if rm - abs(d0) <= tol:                               # misses or only touches the tube
        return False
    phi0, half = math.atan2(m2, m1), math.acos(-d0 / rm)
    for phi in (phi0 + half, phi0 - half):
        start = base + c.radius * (math.cos(phi) * e1 + math.sin(phi) * e2)
        start = start - ((start - o) @ n) * n             # exactly in the plane
        ds = tol / length
        if _clip_to_rect(start + ds * length * ax, start + (1 - ds) * length * ax, r, tol) > tol:
            return True
    return False


def _parallel_cylinders_overlap(c: Surface, d: Surface, ax: np.ndarray, tol: float) -> bool:
    """
    Return True if parallel cylinders c and d share a stretch where their sides cut or coincide.

    Along a shared stretch of their length, their lateral surfaces cut each other (the
    circles cross) or coincide (same axis, same radius); nested (one inside the other) or
    side by side is allowed.
    """
    oc, od = np.asarray(c.origin, float), np.asarray(d.origin, float)
    ends = sorted(((od - oc) @ ax, (od + np.asarray(d.axis, float) - oc) @ ax))
    if min(ends[1], c.length) - max(ends[0], 0.0) <= tol:   # no common stretch of length
        return False
    w = od - oc
    dist = float(np.linalg.norm(w - (w @ ax) * ax))        # distance between the axes
    if dist <= tol and abs(c.radius - d.radius) <= tol:    # the same tube: coincident surfaces
        return True
    return abs(c.radius - d.radius) + tol < dist < c.radius + d.radius - tol


def _cylinders_cross(c: Surface, d: Surface, tol: float) -> bool:
    """
    Return True if a generator line of c crosses the lateral surface of d.

    Transversally, away from both cylinders' ends.
    """
    ax, e1, e2 = _cylinder_frame(c)
    bx, _, _ = _cylinder_frame(d)
    phi = (np.arange(_CROSS_SAMPLES) + 0.5) / _CROSS_SAMPLES * 2.0 * math.pi
    start = (np.asarray(c.origin, float)
             + c.radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))
    w = start - np.asarray(d.origin, float)
    da = float(ax @ bx)
    qa = 1.0 - da * da
    if qa < 1e-12:                                        # parallel axes
        return _parallel_cylinders_overlap(c, d, ax, tol)
    wa = w @ bx
    qb = w @ ax - da * wa
    qc = np.einsum('ij,ij->i', w, w) - wa * wa - d.radius ** 2
    disc = qb * qb - qa * qc
    ok = disc > 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    for t, other in (((-qb - sq) / qa, (-qb + sq) / qa), ((-qb + sq) / qa, (-qb - sq) / qa)):
        axial = wa + t * da
        hit = (ok & (np.abs(other - t) > tol) & (t > tol) & (t < c.length - tol)
               & (axial > tol) & (axial < d.length - tol))
        if hit.any():
            return True
    return False


def check_intersections(surfaces: Sequence[Surface]) -> None:
    """
    Refuse surfaces that pass through each other (touching is allowed).

    Raises SpacecraftError naming both surfaces. Tested: rectangle/rectangle (crossing,
    or coplanar with overlapping areas), cylinder/rectangle, cylinder/cylinder (crossing,
    or parallel with cutting or coincident lateral surfaces).
    """
    size = max(max(s.length_u, s.length_v) if s.is_2d else max(s.length, s.radius)
               for s in surfaces)
    tol = 1e-7 * size
    for i, a in enumerate(surfaces):
        for j in range(i + 1, len(surfaces)):
            b = surfaces[j]
            if a.is_2d and b.is_2d:
                bad = _rects_cross(a, b, tol) or _rects_cross(b, a, tol)
            elif a.is_2d or b.is_2d:
                cyl, rect = (b, a) if a.is_2d else (a, b)
                bad = _cylinder_crosses_rect(cyl, rect, tol)
            else:
                bad = _cylinders_cross(a, b, tol) or _cylinders_cross(b, a, tol)
            if bad:
                raise SpacecraftError(
                    f'surfaces[{i}] ({a.name}) and surfaces[{j}] ({b.name}): the surfaces pass '
                    f'through each other (intersecting geometry; parts may touch but not cross)')
