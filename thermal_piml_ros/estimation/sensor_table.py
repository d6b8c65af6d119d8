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
The sensor table: which dense node a temperature sensor's frame measures (no ROS).

A ``sensor_msgs/Temperature`` message names its sensor in ``header.frame_id`` (e.g.
``tc_bench_01``). The table maps each sensor frame to a surface and either a dense index
within that surface or a position on it (the dense cell of that surface holding it). It is
written as ROS 2 parameters (which cannot hold lists of dicts), the same in the node's
parameter file and in the ``--sensor-table FILE`` of ``dataset`` and ``calibrate``::

    sensors:
      names: [tc_bench_01, tc_panel_03]
      tc_bench_01: {surface: optical_bench, index: 12}
      tc_panel_03: {surface: solar_panel_1, position_m: [0.10, 0.25, 0.0]}

that is, the flat parameters ``sensors.names``, ``sensors.<name>.surface`` and
``sensors.<name>.index`` (-1 or absent: not given) or ``sensors.<name>.position_m``
(``[x, y, z]`` in the spacecraft frame, m). Rules (:func:`parse_sensor_table`): names are
unique parameter-name tokens (letters, digits, ``_``; starting with a letter), the
surface exists, exactly one of index and position is given, the index is within the
surface's dense nodes, and a position lies within half a dense cell of the surface
(:func:`surface_tolerance_m`; it maps to the dense cell holding the nearest point of the
surface), otherwise it is *off the surface* and refused.

A frame not in the table may name the node directly as ``<surface>/<dense index within
the surface>`` (the documented fallback, :func:`frame_node`); anything else is refused.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import re
from typing import Mapping

import numpy as np

from thermal_piml_ros.geometry.mesh import cell_of, surface_params

FRAME_INDEX = re.compile(r'0|[1-9][0-9]{0,8}')   # ASCII digits, no sign, '_' or leading zero
SENSOR_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]{0,63}')
PREFIX = 'sensors'
KEYS = ('surface', 'index', 'position_m')


class SensorTableError(ValueError):
    """A bad sensor table; ``key`` is the parameter it is about (e.g. sensors.tc1.index)."""

    def __init__(self, key: str, problem: str):
        super().__init__(f"parameter '{key}': {problem}")
        self.key = key
        self.problem = problem


@dataclass(frozen=True)
class Sensor:
    """One row: the sensor frame, its surface, dense index within it and dense node."""

    name: str
    surface: str
    index: int
    node: int
    position_m: tuple | None = None     # the position given (None: mapped by index)
    distance_m: float = 0.0             # from that position to the surface


def _shown(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit]}...'


def frame_node(surface_names, slices, frame_id: str) -> int:
    """
    Return the dense node of a frame ``'<surface>/<index within the surface>'``.

    Strictly: the surface as in the spacecraft file, one '/', the index in ASCII digits
    without sign, '_', spaces or leading zeros. ValueError (one line, naming the frame)
    otherwise.
    """
    text = str(frame_id)
    shown = repr(text[:80] + ('...' if len(text) > 80 else ''))
    surface, sep, idx = text.rpartition('/')
    if not sep or not surface:
        raise ValueError(f'frame_id {shown}: not in the sensor table and not '
                         f'"<surface>/<dense index>"')
    names = list(surface_names)
    if surface not in names:
        raise ValueError(f'frame_id {shown}: unknown surface {surface[:40]!r}')
    sl = slices[names.index(surface)]
    if not FRAME_INDEX.fullmatch(idx):
        raise ValueError(f'frame_id {shown}: index {idx[:20]!r} is not a plain decimal '
                         f'integer')
    k = int(idx)
    count = sl.stop - sl.start
    if not 0 <= k < count:
        raise ValueError(f'frame_id {shown}: index {k} outside 0..{count - 1} '
                         f'(dense nodes of {surface})')
    return sl.start + k


class SensorTable:
    """Sensor frame -> dense node, with the ``<surface>/<index>`` fallback."""

    def __init__(self, surface_names, slices, sensors=()):
        self.surface_names = list(surface_names)
        self.slices = list(slices)
        self.sensors = {s.name: s for s in sensors}

    def __len__(self) -> int:
        return len(self.sensors)

    @property
    def names(self) -> list:
        return list(self.sensors)

    def node_of(self, frame_id: str) -> int:
        """Dense node measured by the sensor of ``frame_id`` (ValueError: unknown frame)."""
        row = self.sensors.get(str(frame_id))
        if row is not None:
            return row.node
        return frame_node(self.surface_names, self.slices, frame_id)

    def describe(self) -> str:
        """One line: how many sensors, on which surfaces."""
        if not self.sensors:
            return 'no sensor table (frames "<surface>/<dense index>")'
        surfaces = sorted({s.surface for s in self.sensors.values()})
        return f'{len(self.sensors)} sensors on {", ".join(surfaces)}'


def flatten(doc, prefix: str = '') -> dict:
    """Nested mappings as dotted keys: ``{'a': {'b': 1}}`` -> ``{'a.b': 1}``."""
    out = {}
    for k, v in doc.items():
        key = f'{prefix}.{k}' if prefix else str(k)
        if isinstance(v, Mapping):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def surface_tolerance_m(surface, n: int) -> float:
    """
    Return how far a sensor position may lie from its surface, m.

    Half the smaller side of a dense cell (``n`` cells per dimension; along the axis for
    a cylinder).
    """
    side = min(surface.length_u, surface.length_v) if surface.is_2d else surface.length
    return 0.5 * float(side) / n


def check_sensor_names(values: Mapping) -> list:
    """Return the names of ``sensors.names`` (SensorTableError: not unique name tokens)."""
    key = f'{PREFIX}.names'
    names = values.get(key)
    if names is None:
        names = []
    if isinstance(names, (str, bytes)) or not isinstance(names, (list, tuple)):
        raise SensorTableError(key, f'must be a list of sensor frame names, got '
                                    f'{_shown(names)}')
    seen = set()
    for n in names:
        if not isinstance(n, str) or not SENSOR_NAME.fullmatch(n):
            raise SensorTableError(key, f'{_shown(n)} is not a sensor name (letters, digits '
                                        f'and _, starting with a letter, at most 64)')
        if n in seen:
            raise SensorTableError(key, f'{n} is listed twice')
        seen.add(n)
    return list(names)


def _is_number(x) -> bool:
    return (not isinstance(x, bool) and isinstance(x, (int, float))
            and math.isfinite(float(x)))


def parse_sensor_table(sc, values: Mapping) -> SensorTable:
    """
    Return the sensor table of the flat parameters ``values`` for spacecraft ``sc``.

    ``values`` holds ``sensors.*`` keys (other keys are ignored); a
    :class:`SensorTableError` names the first bad one. ``sensors.<name>.index`` -1 and
    ``position_m`` [] (or absent / None) are "not given".
    """
    names = check_sensor_names(values)
    listed = set(names)
    for key in values:
        parts = str(key).split('.')
        if parts[0] != PREFIX or key == f'{PREFIX}.names':
            continue
        if len(parts) != 3 or parts[1] not in listed or parts[2] not in KEYS:
            what = (f'{parts[1]} is not in {PREFIX}.names' if len(parts) == 3
                    and parts[2] in KEYS else f'unknown sensor-table key (expected '
                    f'{PREFIX}.<name>.{"|".join(KEYS)})')
            raise SensorTableError(key, what)
    if not names:
        return SensorTable(sc.surface_names, sc.dense_slices())
    slices = sc.dense_slices()
    surfaces = list(sc.surface_names)
    rows = []
    for name in names:
        base = f'{PREFIX}.{name}'
        surface = values.get(f'{base}.surface')
        if not isinstance(surface, str) or surface not in surfaces:
            raise SensorTableError(f'{base}.surface', f'must name a surface of {sc.name} '
                                   f'({", ".join(surfaces[:4])}...), got {_shown(surface)}')
        sl = slices[surfaces.index(surface)]
        count = sl.stop - sl.start
        index = values.get(f'{base}.index')
        index = None if index is None or (_is_number(index) and index == -1) else index
        pos = values.get(f'{base}.position_m')
        pos = None if pos is None or (isinstance(pos, (list, tuple)) and not len(pos)) \
            else pos
        if (index is None) == (pos is None):
            raise SensorTableError(base, 'give exactly one of index (a dense index within '
                                         'the surface) and position_m ([x, y, z], m)')
        if index is not None:
            if isinstance(index, bool) or not isinstance(index, int) or \
                    not 0 <= index < count:
                raise SensorTableError(f'{base}.index', f'must be an integer in 0..{count - 1} '
                                       f'(dense nodes of {surface}), got {_shown(index)}')
            rows.append(Sensor(name, surface, int(index), sl.start + int(index)))
            continue
        if (isinstance(pos, (str, bytes)) or not hasattr(pos, '__len__') or len(pos) != 3
                or not all(_is_number(x) for x in pos)):
            raise SensorTableError(f'{base}.position_m', f'must be [x, y, z], three finite '
                                   f'numbers in m, got {_shown(pos)}')
        p = np.array([float(x) for x in pos])
        s = surfaces.index(surface)
        surf, n = sc.surfaces[s], int(sc.dense_nodalization[s])
        params, dist = surface_params(surf, p[None, :])
        tol = surface_tolerance_m(surf, n)
        if not dist[0] <= tol:
            shown = _shown([round(float(x), 6) for x in pos])
            raise SensorTableError(f'{base}.position_m', f'{shown} is off {surface}: '
                                   f'{dist[0]:.3g} m from it, more than half a dense cell '
                                   f'({tol:.3g} m)')
        k = int(cell_of(surf, n, params)[0])
        rows.append(Sensor(name, surface, k, sl.start + k, tuple(float(x) for x in p),
                           float(dist[0])))
    return SensorTable(surfaces, slices, rows)


def sensor_values(doc) -> dict:
    """
    Return the flat ``sensors.*`` parameters of a YAML document.

    The document is a mapping with a ``sensors`` key, or a ROS 2 parameter file
    (``<node or /**>: {ros__parameters: {sensors: ...}}``).
    """
    if not isinstance(doc, Mapping):
        raise ValueError('sensor table: expected a mapping with a "sensors" key')
    if PREFIX in doc:
        return flatten({PREFIX: doc[PREFIX]})
    for v in doc.values():
        if isinstance(v, Mapping) and isinstance(v.get('ros__parameters'), Mapping):
            params = v['ros__parameters']
            if PREFIX in params:
                return flatten({PREFIX: params[PREFIX]})
    raise ValueError('sensor table: no "sensors" key (neither at the top nor under '
                     '<node>: ros__parameters:)')


def load_sensor_table(path, sc) -> SensorTable:
    """Load the sensor table of a YAML file in the node's parameter form (see above)."""
    from thermal_piml_ros.common.safe_read import load_yaml, read_text
    try:
        doc = load_yaml(read_text(path, 'sensor table'), str(path))
        return parse_sensor_table(sc, sensor_values(doc))
    except ValueError as exc:
        raise ValueError(f'--sensor-table {path}: {exc}') from None
