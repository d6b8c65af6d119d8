"""Spacecraft files: the SPEC section 3 schema, loaded and validated.

A spacecraft file is YAML in SI units. :func:`load_spacecraft` returns a frozen
:class:`Spacecraft`; every validation error is a :class:`SpacecraftError` whose
message names the bad key (``surfaces[3].radius: must be > 0``).

Dense node ordering (SPEC section 4) is defined here once: surfaces in file
order; a 2D surface at ``n`` nodes per dimension has ``n * n`` nodes with node
``(i, j)`` (``i`` along ``u``, ``j`` along ``v``) at flat index ``i * n + j``; a
1D surface has ``n`` nodes along its axis.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from .paths import shipped

DEFAULT_SPACECRAFT = shipped('config', 'spacecraft.yaml')

MATERIAL_KEYS = ('emissivity', 'absorptivity', 'specific_heat', 'conductivity', 'density',
                 'thickness')


class SpacecraftError(ValueError):
    """A spacecraft file (or spacecraft-dependent input) is invalid; the message names the key."""


@dataclass(frozen=True)
class Material:
    emissivity: float       # IR emissivity, 0..1
    absorptivity: float     # solar absorptivity, 0..1
    specific_heat: float    # J/kg/K
    conductivity: float     # W/m/K
    density: float          # kg/m^3
    thickness: float        # m (shell / wall thickness)


@dataclass(frozen=True)
class Surface:
    """One surface. ``kind`` is 'rectangle' (2D) or 'cylinder' (1D)."""

    name: str
    kind: str
    material: str
    origin: tuple = (0.0, 0.0, 0.0)     # rectangle corner / cylinder base centre
    u: tuple = (0.0, 0.0, 0.0)          # rectangle edge vectors
    v: tuple = (0.0, 0.0, 0.0)
    sides: int = 1                      # rectangle: 1 radiates along u x v, 2 both sides
    axis: tuple = (0.0, 0.0, 0.0)       # cylinder axis vector (length = cylinder length)
    radius: float = 0.0                 # cylinder radius

    @property
    def is_2d(self) -> bool:
        return self.kind == 'rectangle'

    def node_count(self, n: int) -> int:
        """Number of nodes at ``n`` nodes per dimension (n*n for 2D, n for 1D)."""
        return n * n if self.is_2d else n

    @property
    def length_u(self) -> float:
        return float(np.linalg.norm(self.u))

    @property
    def length_v(self) -> float:
        return float(np.linalg.norm(self.v))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.axis))

    @property
    def area(self) -> float:
        """Area of one radiating side (rectangle) or of the lateral surface (cylinder), m^2."""
        if self.is_2d:
            return self.length_u * self.length_v
        return 2.0 * math.pi * self.radius * self.length

    @property
    def normal(self) -> np.ndarray:
        """Unit normal u x v of a rectangle (the radiating side for sides = 1)."""
        c = np.cross(self.u, self.v)
        return c / np.linalg.norm(c)


@dataclass(frozen=True)
class NodeLimits:
    dense: int = 10
    min: int = 2
    max: int = 10
    kappa_lower: float = 38.0
    kappa_upper: float = 306.0


@dataclass(frozen=True)
class SolverSettings:
    dt: float = 0.1
    horizon: float = 50.0
    sink_temperature: float = 2.7

    @property
    def n_steps(self) -> int:
        return int(round(self.horizon / self.dt))


@dataclass(frozen=True)
class Environment:
    altitude_km: float = 500.0
    solar_constant: float = 1361.0
    albedo: float = 0.30
    earth_ir: float = 237.0
    earth_radius_km: float = 6371.0


@dataclass(frozen=True)
class Spacecraft:
    name: str
    materials: Mapping[str, Material]
    surfaces: tuple
    node_limits: NodeLimits = field(default_factory=NodeLimits)
    solver: SolverSettings = field(default_factory=SolverSettings)
    environment: Environment = field(default_factory=Environment)
    sha256: str = ''
    source: str = ''

    def __hash__(self) -> int:        # materials is a dict: hash by content hash
        return hash((self.sha256, self.name))

    @property
    def surface_names(self) -> list:
        return [s.name for s in self.surfaces]

    def surface_index(self, name: str) -> int:
        for i, s in enumerate(self.surfaces):
            if s.name == name:
                return i
        names = ', '.join(self.surface_names)
        raise SpacecraftError(f'unknown surface {name!r} (surfaces: {names})')

    def material_of(self, surface: Surface) -> Material:
        return self.materials[surface.material]

    @property
    def dense_nodalization(self) -> tuple:
        return tuple(self.node_limits.dense for _ in self.surfaces)

    def uniform_nodalization(self, n: int) -> tuple:
        return tuple(n for _ in self.surfaces)

    def node_total(self, nodalization: Sequence[int]) -> int:
        return sum(s.node_count(int(n)) for s, n in zip(self.surfaces, nodalization))

    @property
    def n_dense(self) -> int:
        return self.node_total(self.dense_nodalization)

    def offsets(self, nodalization: Sequence[int]) -> np.ndarray:
        """Start index of every surface (plus the total at the end) in a node vector."""
        counts = [s.node_count(int(n)) for s, n in zip(self.surfaces, nodalization)]
        return np.concatenate([[0], np.cumsum(counts)]).astype(int)

    def dense_slices(self) -> list:
        off = self.offsets(self.dense_nodalization)
        return [slice(int(off[i]), int(off[i + 1])) for i in range(len(self.surfaces))]

    def check_nodalization(self, nodalization: Sequence[int]) -> tuple:
        """Validate a per-surface nodalization against the node limits; return it as a tuple."""
        nod = tuple(int(n) for n in nodalization)
        if len(nod) != len(self.surfaces):
            raise SpacecraftError(f'nodalization has {len(nod)} entries, the spacecraft has '
                                  f'{len(self.surfaces)} surfaces')
        lo, hi = self.node_limits.min, self.node_limits.max
        for s, n in zip(self.surfaces, nod):
            if not lo <= n <= hi:
                raise SpacecraftError(f'nodes for surface {s.name!r} = {n} is outside '
                                      f'node_limits [{lo}, {hi}]')
        return nod

    def with_materials(self, **updates: Material) -> 'Spacecraft':
        mats = dict(self.materials)
        mats.update(updates)
        return dataclasses.replace(self, materials=mats)


# ----------------------------------------------------------------------------- parsing

def _num(value: Any, key: str, *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpacecraftError(f'{key}: must be a number, got {value!r}')
    x = float(value)
    if not math.isfinite(x):
        raise SpacecraftError(f'{key}: must be finite, got {value!r}')
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise SpacecraftError(f'{key}: must be {">" if lo_open else ">="} {lo:g}, got {x:g}')
    if hi is not None and x > hi:
        raise SpacecraftError(f'{key}: must be <= {hi:g}, got {x:g}')
    return x


def _vec3(value: Any, key: str) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise SpacecraftError(f'{key}: must be a list of 3 numbers, got {value!r}')
    return tuple(_num(x, f'{key}[{i}]') for i, x in enumerate(value))


def _mapping(value: Any, key: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise SpacecraftError(f'{key}: must be a mapping, got {type(value).__name__}')
    return value


def _check_keys(data: Mapping, allowed: Sequence[str], key: str) -> None:
    for k in data:
        if k not in allowed:
            raise SpacecraftError(f'{key}.{k}: unknown key (allowed: {", ".join(allowed)})')


def _material(name: str, data: Any) -> Material:
    key = f'materials.{name}'
    data = _mapping(data, key)
    _check_keys(data, MATERIAL_KEYS, key)
    for k in MATERIAL_KEYS:
        if k not in data:
            raise SpacecraftError(f'{key}.{k}: missing')
    return Material(
        emissivity=_num(data['emissivity'], f'{key}.emissivity', lo=0.0, hi=1.0),
        absorptivity=_num(data['absorptivity'], f'{key}.absorptivity', lo=0.0, hi=1.0),
        specific_heat=_num(data['specific_heat'], f'{key}.specific_heat', lo=0.0, lo_open=True),
        conductivity=_num(data['conductivity'], f'{key}.conductivity', lo=0.0),
        density=_num(data['density'], f'{key}.density', lo=0.0, lo_open=True),
        thickness=_num(data['thickness'], f'{key}.thickness', lo=0.0, lo_open=True),
    )


_RECT_KEYS = ('name', 'type', 'material', 'origin', 'u', 'v', 'sides')
_CYL_KEYS = ('name', 'type', 'material', 'base', 'axis', 'radius')


def _surface(i: int, data: Any, materials: Mapping[str, Material]) -> Surface:
    key = f'surfaces[{i}]'
    data = _mapping(data, key)
    name = data.get('name')
    if not isinstance(name, str) or not name.strip():
        raise SpacecraftError(f'{key}.name: must be a non-empty string')
    if '/' in name or any(c.isspace() for c in name):
        raise SpacecraftError(f'{key}.name: {name!r} may not contain "/" or white space')
    key = f'surfaces[{i}] ({name})'
    kind = data.get('type')
    if kind not in ('rectangle', 'cylinder'):
        raise SpacecraftError(f'{key}.type: must be "rectangle" or "cylinder", got {kind!r}')
    _check_keys(data, _RECT_KEYS if kind == 'rectangle' else _CYL_KEYS, key)
    mat = data.get('material')
    if mat not in materials:
        raise SpacecraftError(f'{key}.material: unknown material {mat!r} '
                              f'(defined: {", ".join(materials)})')
    if kind == 'rectangle':
        for k in ('origin', 'u', 'v'):
            if k not in data:
                raise SpacecraftError(f'{key}.{k}: missing')
        origin, u, v = (_vec3(data[k], f'{key}.{k}') for k in ('origin', 'u', 'v'))
        sides = data.get('sides', 1)
        if sides not in (1, 2) or isinstance(sides, bool):
            raise SpacecraftError(f'{key}.sides: must be 1 or 2, got {sides!r}')
        lu, lv = np.linalg.norm(u), np.linalg.norm(v)
        if lu < 1e-9 or lv < 1e-9:
            raise SpacecraftError(f'{key}.{"u" if lu < 1e-9 else "v"}: zero-length edge vector '
                                  f'(degenerate surface, zero area)')
        cos = abs(float(np.dot(u, v))) / (lu * lv)
        if cos > 1.0 - 1e-9:
            raise SpacecraftError(f'{key}: edge vectors u and v are parallel (degenerate surface, '
                                  f'zero area)')
        if cos > 1e-6:
            raise SpacecraftError(f'{key}: edge vectors u and v must be perpendicular '
                                  f'(cos angle = {cos:.3g})')
        return Surface(name=name, kind=kind, material=mat, origin=origin, u=u, v=v, sides=sides)
    for k in ('base', 'axis', 'radius'):
        if k not in data:
            raise SpacecraftError(f'{key}.{k}: missing')
    base, axis = _vec3(data['base'], f'{key}.base'), _vec3(data['axis'], f'{key}.axis')
    if np.linalg.norm(axis) < 1e-9:
        raise SpacecraftError(f'{key}.axis: zero length (degenerate surface)')
    radius = _num(data['radius'], f'{key}.radius')
    if radius <= 0.0:
        raise SpacecraftError(f'{key}.radius: must be > 0 (degenerate surface), got {radius:g}')
    return Surface(name=name, kind=kind, material=mat, origin=base, axis=axis, radius=radius)


def _section(cls, data: Any, key: str, ints: Sequence[str] = ()):
    if data is None:
        return cls()
    data = _mapping(data, key)
    names = [f.name for f in dataclasses.fields(cls)]
    _check_keys(data, names, key)
    values = {}
    for k, v in data.items():
        if k in ints:
            if isinstance(v, bool) or not isinstance(v, int):
                raise SpacecraftError(f'{key}.{k}: must be an integer, got {v!r}')
            values[k] = v
        else:
            values[k] = _num(v, f'{key}.{k}')
    return cls(**values)


def parse_spacecraft(data: Any, *, source: str = '<dict>', text: str | None = None) -> Spacecraft:
    """Validate a parsed YAML document and build a :class:`Spacecraft`."""
    data = _mapping(data, 'spacecraft file')
    _check_keys(data, ('name', 'materials', 'surfaces', 'node_limits', 'solver', 'environment'),
                'spacecraft')
    name = data.get('name', 'spacecraft')
    if not isinstance(name, str):
        raise SpacecraftError(f'name: must be a string, got {name!r}')
    if 'materials' not in data:
        raise SpacecraftError('materials: missing')
    mats_data = _mapping(data['materials'], 'materials')
    if not mats_data:
        raise SpacecraftError('materials: must define at least one material')
    materials = {str(k): _material(str(k), v) for k, v in mats_data.items()}
    surf_data = data.get('surfaces')
    if not isinstance(surf_data, list) or not surf_data:
        raise SpacecraftError('surfaces: must be a non-empty list')
    surfaces = tuple(_surface(i, s, materials) for i, s in enumerate(surf_data))
    seen = set()
    for i, s in enumerate(surfaces):
        if s.name in seen:
            raise SpacecraftError(f'surfaces[{i}].name: duplicate surface name {s.name!r}')
        seen.add(s.name)
    limits = _section(NodeLimits, data.get('node_limits'), 'node_limits',
                      ints=('dense', 'min', 'max'))
    if not 1 <= limits.min <= limits.max <= limits.dense:
        raise SpacecraftError(f'node_limits: need 1 <= min <= max <= dense, got min={limits.min}, '
                              f'max={limits.max}, dense={limits.dense}')
    if not limits.kappa_upper > limits.kappa_lower:
        raise SpacecraftError('node_limits.kappa_upper: must be > kappa_lower')
    solver = _section(SolverSettings, data.get('solver'), 'solver')
    if solver.dt <= 0:
        raise SpacecraftError(f'solver.dt: must be > 0, got {solver.dt:g}')
    if solver.horizon <= 0:
        raise SpacecraftError(f'solver.horizon: must be > 0, got {solver.horizon:g}')
    if abs(solver.horizon / solver.dt - round(solver.horizon / solver.dt)) > 1e-6:
        raise SpacecraftError(f'solver.horizon: {solver.horizon:g} s is not a whole number of '
                              f'dt = {solver.dt:g} s steps')
    if solver.sink_temperature < 0:
        raise SpacecraftError('solver.sink_temperature: must be >= 0 K')
    env = _section(Environment, data.get('environment'), 'environment')
    for k in ('altitude_km', 'earth_radius_km'):
        if getattr(env, k) <= 0:
            raise SpacecraftError(f'environment.{k}: must be > 0')
    for k in ('solar_constant', 'earth_ir'):
        if getattr(env, k) < 0:
            raise SpacecraftError(f'environment.{k}: must be >= 0')
    if not 0.0 <= env.albedo <= 1.0:
        raise SpacecraftError('environment.albedo: must be within [0, 1]')
    if text is None:
        text = yaml.safe_dump(data, sort_keys=True)
    sha = hashlib.sha256(text.encode()).hexdigest()
    check_intersections(surfaces)
    return Spacecraft(name=name, materials=materials, surfaces=surfaces, node_limits=limits,
                      solver=solver, environment=env, sha256=sha, source=source)


# ----------------------------------------------------------------------------- intersections
# Surfaces may touch (share an edge, stand on each other, meet end to end) but not pass
# through each other. Tolerances are relative to the size of the spacecraft.

_CROSS_SAMPLES = 720     # generator lines per cylinder tested against other surfaces


def _rect_frame(s: Surface):
    o, u, v = (np.asarray(x, float) for x in (s.origin, s.u, s.v))
    return o, u, v, s.normal, np.array([o, o + u, o + u + v, o + v])


def _clip_to_rect(p0, p1, rect: Surface, tol: float) -> float:
    """Length of the part of segment p0-p1 (points in rect's plane) strictly inside
    ``rect`` shrunk by ``tol`` (Liang-Barsky clipping in the rectangle's coordinates)."""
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
    """True if rectangle b passes through the interior of rectangle a."""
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
    """True if the lateral surface of cylinder c passes through the interior of r."""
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


def _cylinders_cross(c: Surface, d: Surface, tol: float) -> bool:
    """True if a generator line of c crosses the lateral surface of d (transversally,
    away from both cylinders' ends)."""
    ax, e1, e2 = _cylinder_frame(c)
    bx, _, _ = _cylinder_frame(d)
    phi = (np.arange(_CROSS_SAMPLES) + 0.5) / _CROSS_SAMPLES * 2.0 * math.pi
    start = (np.asarray(c.origin, float)
             + c.radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))
    w = start - np.asarray(d.origin, float)
    da = float(ax @ bx)
    qa = 1.0 - da * da
    if qa < 1e-12:                                        # parallel axes: no transversal crossing
        return False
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
    """Refuse surfaces that pass through each other (touching is allowed).

    Raises SpacecraftError naming both surfaces. Tested: rectangle/rectangle (crossing,
    or coplanar with overlapping areas), cylinder/rectangle, cylinder/cylinder.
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


_CACHE: dict = {}


def load_spacecraft(path: str | pathlib.Path | None = None) -> Spacecraft:
    """Load and validate a spacecraft YAML file (default: ``config/spacecraft.yaml``)."""
    path = pathlib.Path(path) if path else DEFAULT_SPACECRAFT
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpacecraftError(f'spacecraft file {path}: {exc.strerror or exc}') from None
    key = (str(path.resolve()), hashlib.sha256(text.encode()).hexdigest())
    if key in _CACHE:
        return _CACHE[key]
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        raise SpacecraftError(f'spacecraft file {path}: not valid YAML{where}') from None
    try:
        sc = parse_spacecraft(data, source=str(path), text=text)
    except SpacecraftError as exc:
        raise SpacecraftError(f'{path}: {exc}') from None
    _CACHE[key] = sc
    return sc
