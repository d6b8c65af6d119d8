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
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.geometry.intersections import check_intersections
from thermal_piml_ros.geometry.mesh import check_contacts
from thermal_piml_ros.geometry.spacecraft import (CONDUCTOR_KINDS, CONTACT_MAX_GAP_M,
                                                  MATERIAL_KEYS, Conductor, Environment, Material,
                                                  NodeLimits, SolverSettings, Spacecraft,
                                                  SpacecraftError, Surface)

DEFAULT_SPACECRAFT = shipped('config', 'spacecraft.yaml')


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


_CONDUCTOR_KEYS = ('name', 'type', 'surfaces', 'nodes', 'conductance', 'max_gap')


def _conductor(i: int, data: Any, surfaces: tuple, nd: int) -> Conductor:
    key = f'conductors[{i}]'
    data = _mapping(data, key)
    name = data.get('name')
    if not isinstance(name, str) or not name.strip() or '.' in name or \
            any(c.isspace() for c in name):
        raise SpacecraftError(f'{key}.name: must be a non-empty string without "." or white '
                              f'space, got {name!r}')
    key = f'conductors[{i}] ({name})'
    _check_keys(data, _CONDUCTOR_KEYS, key)
    kind = data.get('type')
    if kind not in CONDUCTOR_KINDS:
        raise SpacecraftError(f'{key}.type: must be one of {", ".join(CONDUCTOR_KINDS)}, '
                              f'got {kind!r}')
    if 'conductance' not in data:
        raise SpacecraftError(f'{key}.conductance: missing')
    g = _num(data['conductance'], f'{key}.conductance', lo=0.0)
    by_name = {s.name: s for s in surfaces}
    gap = CONTACT_MAX_GAP_M
    if 'max_gap' in data:
        if kind != 'contact':
            raise SpacecraftError(f'{key}.max_gap: only for type contact')
        gap = _num(data['max_gap'], f'{key}.max_gap', lo=0.0)
    if kind == 'node':
        if 'surfaces' in data:
            raise SpacecraftError(f'{key}.surfaces: type node names nodes: '
                                  f'[[surface, index], [surface, index]]')
        nodes = data.get('nodes')
        if not isinstance(nodes, list) or len(nodes) != 2:
            raise SpacecraftError(f'{key}.nodes: must be [[surface, index], [surface, index]]')
        ends = []
        for k, end in enumerate(nodes):
            if not isinstance(end, list) or len(end) != 2:
                raise SpacecraftError(f'{key}.nodes[{k}]: must be [surface, index]')
            sname, idx = end
            if sname not in by_name:
                raise SpacecraftError(f'{key}.nodes[{k}]: unknown surface {sname!r}')
            count = by_name[sname].node_count(nd)
            if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < count:
                raise SpacecraftError(f'{key}.nodes[{k}]: index {idx!r} is not a dense node of '
                                      f'{sname} (0..{count - 1})')
            ends.append((sname, idx))
        if ends[0] == ends[1]:
            raise SpacecraftError(f'{key}.nodes: joins a node to itself')
        return Conductor(name=name, kind=kind, a=ends[0][0], b=ends[1][0], conductance=g,
                         index_a=ends[0][1], index_b=ends[1][1])
    if 'nodes' in data:
        raise SpacecraftError(f'{key}.nodes: only for type node')
    pair = data.get('surfaces')
    if not isinstance(pair, list) or len(pair) != 2:
        raise SpacecraftError(f'{key}.surfaces: must be a list of two surface names')
    for k, sname in enumerate(pair):
        if sname not in by_name:
            raise SpacecraftError(f'{key}.surfaces[{k}]: unknown surface {sname!r} '
                                  f'(surfaces: {", ".join(by_name)})')
    if pair[0] == pair[1]:
        raise SpacecraftError(f'{key}.surfaces: joins {pair[0]!r} to itself')
    return Conductor(name=name, kind=kind, a=pair[0], b=pair[1], conductance=g, max_gap=gap)


def _conductors(data: Any, surfaces: tuple, nd: int) -> tuple:
    """The ``conductors`` list (optional): validated, unique names, contacts that touch."""
    if data is None:
        return ()
    if not isinstance(data, list):
        raise SpacecraftError('conductors: must be a list')
    out = tuple(_conductor(i, c, surfaces, nd) for i, c in enumerate(data))
    seen = set()
    for i, c in enumerate(out):
        if c.name in seen:
            raise SpacecraftError(f'conductors[{i}].name: duplicate conductor name {c.name!r}')
        seen.add(c.name)
    return out


def _dissipation(data: Any, surfaces: tuple) -> dict:
    """The ``dissipation`` mapping (optional): surface name -> constant internal power, W."""
    if data is None:
        return {}
    data = _mapping(data, 'dissipation')
    names = [s.name for s in surfaces]
    out = {}
    for k, v in data.items():
        if k not in names:
            raise SpacecraftError(f'dissipation.{k}: unknown surface (surfaces: '
                                  f'{", ".join(names)})')
        out[str(k)] = _num(v, f'dissipation.{k}', lo=0.0)
    return out


def parse_spacecraft(data: Any, *, source: str = '<dict>', text: str | None = None) -> Spacecraft:
    """Validate a parsed YAML document and build a :class:`Spacecraft`."""
    data = _mapping(data, 'spacecraft file')
    _check_keys(data, ('name', 'materials', 'surfaces', 'node_limits', 'solver', 'environment',
                       'conductors', 'dissipation'), 'spacecraft')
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
    conductors = _conductors(data.get('conductors'), surfaces, limits.dense)
    dissipation = _dissipation(data.get('dissipation'), surfaces)
    sc = Spacecraft(name=name, materials=materials, surfaces=surfaces, node_limits=limits,
                    solver=solver, environment=env, conductors=conductors,
                    dissipation=dissipation, sha256=sha, source=source)
    if conductors:
        check_contacts(sc)
    return sc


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
