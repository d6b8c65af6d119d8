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
Spacecraft files: the SPEC section 3 schema, loaded and validated.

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
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.common.safe_read import load_yaml, read_text
from thermal_piml_ros.geometry.intersections import check_intersections
from thermal_piml_ros.geometry.mesh import check_contacts
from thermal_piml_ros.geometry.spacecraft import (Conductor, CONDUCTOR_KINDS, CONTACT_MAX_GAP_M,
                                                  Environment, Material, MATERIAL_KEYS, NodeLimits,
                                                  SolverSettings, Spacecraft, SpacecraftError,
                                                  Surface)
import yaml

DEFAULT_SPACECRAFT = shipped('config', 'spacecraft.yaml')

# Documented maxima and physical ranges (docs/physics.md "Spacecraft file limits"): a file
# outside them is refused before anything is allocated or computed.
MAX_SURFACES = 100             # surfaces in one file
MAX_DENSE = 16                 # node_limits.dense: nodes per dimension of the dense mesh
MAX_DENSE_NODES = 2500         # dense nodes in all (n*n per rectangle, n per cylinder)
MAX_NAME_CHARS = 64            # surface and material names
MIN_DT_S = 0.01                # solver.dt: at most 2.16e6 steps for the 6 h horizon
MAX_SOLVER_HORIZON_S = 6 * 3600.0
LENGTH_RANGE_M = (1e-3, 1e3)   # rectangle edges, cylinder length and radius
MAX_COORDINATE_M = 1e4         # |origin / base component|
MATERIAL_RANGES = {            # (low, high, low excluded)
    'emissivity': (0.0, 1.0, False),
    'absorptivity': (0.0, 1.0, False),
    'specific_heat': (0.0, 1e5, True),       # J/kg/K
    'conductivity': (0.0, 1e4, False),       # W/m/K (diamond: 2,200)
    'density': (0.0, 1e5, True),             # kg/m^3 (osmium: 22,590)
    'thickness': (1e-6, 1.0, False),         # m
}
SINK_RANGE_K = (0.0, 300.0)    # deep space 2.7 K; a test chamber shroud at most room temperature
ENVIRONMENT_RANGES = {         # (low, high, low excluded)
    'altitude_km': (0.0, 4e5, True),
    'earth_radius_km': (0.0, 1e5, True),
    'solar_constant': (0.0, 1e5, False),     # W/m^2 (Mercury: 9,100)
    'albedo': (0.0, 1.0, False),
    'earth_ir': (0.0, 1e4, False),           # W/m^2
}


def _show(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters (a bad value is echoed, never 10 kB of it)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + f'... ({len(text)} characters)'


def _num(value: Any, key: str, *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpacecraftError(f'{key}: must be a number, got {_show(value)}')
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise SpacecraftError(f'{key}: must be finite, got {_show(value)}')
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise SpacecraftError(f'{key}: must be {">" if lo_open else ">="} {lo:g}, got {x:g}')
    if hi is not None and x > hi:
        raise SpacecraftError(f'{key}: must be <= {hi:g}, got {x:g}')
    return x


def _vec3(value: Any, key: str) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise SpacecraftError(f'{key}: must be a list of 3 numbers, got {_show(value)}')
    return tuple(_num(x, f'{key}[{i}]', lo=-MAX_COORDINATE_M, hi=MAX_COORDINATE_M)
                 for i, x in enumerate(value))


def _length(x: float, key: str) -> float:
    lo, hi = LENGTH_RANGE_M
    if not lo <= x <= hi:
        raise SpacecraftError(f'{key}: {x:g} m is outside the physical range [{lo:g}, {hi:g}] m')
    return x


def _mapping(value: Any, key: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise SpacecraftError(f'{key}: must be a mapping, got {type(value).__name__}')
    return value


def _check_keys(data: Mapping, allowed: Sequence[str], key: str) -> None:
    for k in data:
        if k not in allowed:
            shown = k if isinstance(k, str) and len(k) <= 40 and k.isprintable() else _show(k)
            raise SpacecraftError(f'{key}.{shown}: unknown key (allowed: {", ".join(allowed)})')


def _material(name: str, data: Any) -> Material:
    key = f'materials.{name}'
    data = _mapping(data, key)
    _check_keys(data, MATERIAL_KEYS, key)
    for k in MATERIAL_KEYS:
        if k not in data:
            raise SpacecraftError(f'{key}.{k}: missing')
    return Material(**{k: _num(data[k], f'{key}.{k}', lo=lo, hi=hi, lo_open=lo_open)
                       for k, (lo, hi, lo_open) in MATERIAL_RANGES.items()})


_RECT_KEYS = ('name', 'type', 'material', 'origin', 'u', 'v', 'sides')
_CYL_KEYS = ('name', 'type', 'material', 'base', 'axis', 'radius')


def _surface(i: int, data: Any, materials: Mapping[str, Material]) -> Surface:
    key = f'surfaces[{i}]'
    data = _mapping(data, key)
    name = data.get('name')
    if not isinstance(name, str) or not name.strip():
        raise SpacecraftError(f'{key}.name: must be a non-empty string')
    if len(name) > MAX_NAME_CHARS:
        raise SpacecraftError(f'{key}.name: longer than {MAX_NAME_CHARS} characters '
                              f'({len(name)})')
    if '/' in name or any(c.isspace() for c in name):
        raise SpacecraftError(f'{key}.name: {name!r} may not contain "/" or white space')
    key = f'surfaces[{i}] ({name})'
    kind = data.get('type')
    if kind not in ('rectangle', 'cylinder'):
        raise SpacecraftError(f'{key}.type: must be "rectangle" or "cylinder", '
                              f'got {_show(kind)}')
    _check_keys(data, _RECT_KEYS if kind == 'rectangle' else _CYL_KEYS, key)
    mat = data.get('material')
    if not isinstance(mat, str) or mat not in materials:
        raise SpacecraftError(f'{key}.material: unknown material {_show(mat)} '
                              f'(defined: {", ".join(materials)})')
    if kind == 'rectangle':
        for k in ('origin', 'u', 'v'):
            if k not in data:
                raise SpacecraftError(f'{key}.{k}: missing')
        origin, u, v = (_vec3(data[k], f'{key}.{k}') for k in ('origin', 'u', 'v'))
        sides = data.get('sides', 1)
        if sides not in (1, 2) or isinstance(sides, bool):
            raise SpacecraftError(f'{key}.sides: must be 1 or 2, got {_show(sides)}')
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
        _length(float(lu), f'{key}.u (edge length)')
        _length(float(lv), f'{key}.v (edge length)')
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
    _length(float(np.linalg.norm(axis)), f'{key}.axis (cylinder length)')
    _length(radius, f'{key}.radius')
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
                raise SpacecraftError(f'{key}.{k}: must be an integer, got {_show(v)}')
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
    """Parse the ``conductors`` list (optional): validated, unique names, contacts that touch."""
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
    """Parse the ``dissipation`` mapping (optional): surface name -> constant internal power, W."""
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
    if not isinstance(name, str) or len(name) > 2 * MAX_NAME_CHARS:
        raise SpacecraftError(f'name: must be a string of at most {2 * MAX_NAME_CHARS} '
                              f'characters, got {_show(name)}')
    if 'materials' not in data:
        raise SpacecraftError('materials: missing')
    mats_data = _mapping(data['materials'], 'materials')
    if not mats_data:
        raise SpacecraftError('materials: must define at least one material')
    for k in mats_data:
        if not isinstance(k, str) or not k or len(k) > MAX_NAME_CHARS or not k.isprintable():
            raise SpacecraftError(f'materials: names must be strings of 1 to {MAX_NAME_CHARS} '
                                  f'printable characters, got {_show(k)}')
    materials = {k: _material(k, v) for k, v in mats_data.items()}
    surf_data = data.get('surfaces')
    if not isinstance(surf_data, list) or not surf_data:
        raise SpacecraftError('surfaces: must be a non-empty list')
    if len(surf_data) > MAX_SURFACES:
        raise SpacecraftError(f'surfaces: {len(surf_data)} surfaces, more than the maximum '
                              f'{MAX_SURFACES}')
    surfaces = tuple(_surface(i, s, materials) for i, s in enumerate(surf_data))
    seen = set()
    for i, s in enumerate(surfaces):
        if s.name in seen:
            raise SpacecraftError(f'surfaces[{i}].name: duplicate surface name {s.name!r}')
        seen.add(s.name)
    limits = _section(NodeLimits, data.get('node_limits'), 'node_limits',
                      ints=('dense', 'min', 'max'))
    if not 1 <= limits.dense <= MAX_DENSE:
        raise SpacecraftError(f'node_limits.dense: must be within [1, {MAX_DENSE}] nodes per '
                              f'dimension, got {_show(limits.dense)}')
    if not 1 <= limits.min <= limits.max <= limits.dense:
        raise SpacecraftError(f'node_limits: need 1 <= min <= max <= dense, got '
                              f'min={_show(limits.min)}, max={_show(limits.max)}, '
                              f'dense={limits.dense}')
    n_dense = sum(s.node_count(limits.dense) for s in surfaces)
    if n_dense > MAX_DENSE_NODES:
        raise SpacecraftError(f'node_limits.dense: {limits.dense} gives {n_dense} dense nodes, '
                              f'more than the maximum {MAX_DENSE_NODES}')
    if not limits.kappa_upper > limits.kappa_lower:
        raise SpacecraftError('node_limits.kappa_upper: must be > kappa_lower')
    solver = _section(SolverSettings, data.get('solver'), 'solver')
    if solver.dt <= 0:
        raise SpacecraftError(f'solver.dt: must be > 0, got {solver.dt:g}')
    if solver.dt < MIN_DT_S:
        raise SpacecraftError(f'solver.dt: {solver.dt:g} s is below the minimum {MIN_DT_S:g} s '
                              f'(too many steps per prediction)')
    if not 0 < solver.horizon <= MAX_SOLVER_HORIZON_S:
        raise SpacecraftError(f'solver.horizon: must be within (0, {MAX_SOLVER_HORIZON_S:g}] s, '
                              f'got {solver.horizon:g}')
    if abs(solver.horizon / solver.dt - round(solver.horizon / solver.dt)) > 1e-6:
        raise SpacecraftError(f'solver.horizon: {solver.horizon:g} s is not a whole number of '
                              f'dt = {solver.dt:g} s steps')
    lo, hi = SINK_RANGE_K
    if not lo <= solver.sink_temperature <= hi:
        raise SpacecraftError(f'solver.sink_temperature: {solver.sink_temperature:g} K is outside '
                              f'the physical range [{lo:g}, {hi:g}] K')
    env = _section(Environment, data.get('environment'), 'environment')
    for k, (lo, hi, lo_open) in ENVIRONMENT_RANGES.items():
        _num(getattr(env, k), f'environment.{k}', lo=lo, hi=hi, lo_open=lo_open)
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
    """
    Load and validate a spacecraft YAML file (default: ``config/spacecraft.yaml``).

    The file is read with the limits of :mod:`thermal_piml_ros.common.safe_read` (a regular
    file of at most 4 MiB of UTF-8, nesting and aliases bounded).
    """
    path = pathlib.Path(path) if path else DEFAULT_SPACECRAFT
    what = 'spacecraft file'
    text = read_text(path, what, error=SpacecraftError)
    key = (str(path.resolve()), hashlib.sha256(text.encode()).hexdigest())
    if key in _CACHE:
        return _CACHE[key]
    data = load_yaml(text, f'{what} {path}', error=SpacecraftError)
    try:
        sc = parse_spacecraft(data, source=str(path), text=text)
    except SpacecraftError as exc:
        raise SpacecraftError(f'{path}: {exc}') from None
    _CACHE[key] = sc
    return sc
