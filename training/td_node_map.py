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
The TD node map and the conversion of a parsed export onto the dense mesh.

The node map (``node_map.yaml``) takes a TD node ``SUBMODEL.id`` to a surface and dense
index; the export is parsed by :mod:`.td_csv`.

Node map (YAML)::

    temperature_unit: C          # optional; the unit of the export's T columns
    nodes:                       # SUBMODEL.<id> -> (surface, dense index within it)
      MAIN_1.101: {surface: main_1, index: 0}
      MAIN_1.102: [main_1, 1]    # short form

A node map must cover every dense node of the spacecraft exactly once (the
uncovered nodes are listed otherwise), except for calibration (``partial=True``): there
a map of a few thermistor nodes is imported as it is, and the unmapped nodes are NaN in
:func:`export_dense`. Submodel names compare case-insensitively.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import pathlib
import re

import numpy as np
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.safe_read import load_yaml, read_text
from thermal_piml_ros.training.td_csv import (check_unit, node_key, TDExport, TDFormatError,
                                              to_kelvin)
import yaml

# ----------------------------------------------------------------------------- node map


@dataclass
class NodeMap:
    """``keys[k]`` (``SUB.<id>``) is dense node ``dense_index[k]``; covers every dense node."""

    keys: list
    dense_index: np.ndarray
    temperature_unit: str | None = None
    path: str = ''
    meta: dict = field(default_factory=dict)
    n_dense: int | None = None      # dense nodes of the spacecraft (None: len(keys))

    def column_names(self, kind: str) -> list:
        return [f'{k.split(".")[0]}.{kind}{k.split(".")[1]}' for k in self.keys]


def load_node_map(path, sc, partial: bool = False) -> NodeMap:
    """
    Read and check a node-map YAML against spacecraft ``sc``.

    ``partial``: it may cover only some dense nodes; ``NodeMap.dense_index`` says which.
    """
    path = pathlib.Path(path)
    name = str(path)
    data = load_yaml(read_text(path, 'node map', error=TDFormatError), f'node map {name}',
                     error=TDFormatError)
    if not isinstance(data, dict) or not isinstance(data.get('nodes'), dict) or \
            not data['nodes']:
        raise TDFormatError(f'node map {name}: needs a non-empty "nodes" mapping '
                            f'(SUBMODEL.<id>: {{surface: NAME, index: K}})')
    unit = data.get('temperature_unit')
    unit = check_unit(unit) if unit is not None else None
    offsets = sc.dense_offsets
    names = sc.surface_names
    keys, dense = [], []
    owner = {}
    for raw_key, target in data['nodes'].items():
        m = re.match(r'^\s*([A-Za-z][A-Za-z0-9_]*)\.(\d+)\s*$', str(raw_key))
        if not m:
            raise TDFormatError(f'node map {name}: key {raw_key!r} is not SUBMODEL.<id>')
        key = node_key(m.group(1), m.group(2))
        if isinstance(target, dict):
            surface, index = target.get('surface'), target.get('index')
        elif isinstance(target, (list, tuple)) and len(target) == 2:
            surface, index = target
        else:
            raise TDFormatError(f'node map {name}: {raw_key}: expected {{surface, index}} or '
                                f'[surface, index], got {target!r}')
        if surface not in names:
            raise TDFormatError(f'node map {name}: {raw_key}: unknown surface {surface!r}')
        s = names.index(surface)
        count = int(offsets[s + 1] - offsets[s])
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < count:
            raise TDFormatError(f'node map {name}: {raw_key}: index {index!r} is not a dense '
                                f'node of {surface} (0..{count - 1})')
        g = int(offsets[s]) + index
        if key in keys:
            raise TDFormatError(f'node map {name}: {raw_key} listed twice')
        if g in owner:
            raise TDFormatError(f'node map {name}: {raw_key} and {owner[g]} both map to '
                                f'{surface}[{index}]')
        owner[g] = key
        keys.append(key)
        dense.append(g)
    missing = sorted(set(range(sc.n_dense)) - set(owner))
    if missing and not partial:
        shown = ', '.join(_dense_name(sc, g) for g in missing[:5])
        more = f' and {len(missing) - 5} more' if len(missing) > 5 else ''
        raise TDFormatError(f'node map {name}: does not cover {len(missing)} of {sc.n_dense} '
                            f'dense nodes of spacecraft {sc.name!r}: {shown}{more}')
    meta = {k: v for k, v in data.items() if k != 'nodes'}
    return NodeMap(keys=keys, dense_index=np.array(dense), temperature_unit=unit, path=name,
                   meta=meta, n_dense=sc.n_dense)


def _dense_name(sc, g: int) -> str:
    off = sc.dense_offsets
    s = int(np.searchsorted(off, g, side='right')) - 1
    return f'{sc.surfaces[s].name}[{g - off[s]}]'


def submodel_names(sc) -> list:
    """Return a TD-style submodel name per surface: upper case, [A-Z0-9_], unique."""
    out, seen = [], set()
    for s in sc.surfaces:
        base = re.sub(r'[^A-Za-z0-9_]', '_', s.name).upper()
        if not base or not base[0].isalpha():
            base = 'S' + base
        name, k = base, 2
        while name in seen:
            name, k = f'{base}_{k}', k + 1
        seen.add(name)
        out.append(name)
    return out


def default_node_ids(surface, n: int) -> list:
    """
    Return TD-style ids: rectangle node (i, j) -> (i + 1) * 10^d + j + 1, cylinder k -> k + 1.

    The rectangle ids are not contiguous (101..110, 201.., ...).
    """
    if surface.is_2d:
        m = 10 ** len(str(n))
        return [(i + 1) * m + j + 1 for i in range(n) for j in range(n)]
    return [k + 1 for k in range(n)]


def default_node_map(sc) -> list:
    """[(key, surface name, local index)] for every dense node, in dense order."""
    out = []
    nd = sc.node_limits.dense
    for sub, surface in zip(submodel_names(sc), sc.surfaces):
        for k, nid in enumerate(default_node_ids(surface, nd)):
            out.append((node_key(sub, nid), surface.name, k))
    return out


def write_node_map(path, sc, entries, temperature_unit: str | None = None,
                   header: str = '', extra: dict | None = None) -> None:
    """Write a node-map YAML (atomically) for entries [(key, surface, index)]."""
    lines = [f'# {ln}' for ln in header.splitlines()] if header else []
    doc = dict(extra or {})
    if temperature_unit:
        doc['temperature_unit'] = check_unit(temperature_unit)
    body = yaml.safe_dump(doc, sort_keys=False) if doc else ''
    nodes = '\n'.join(f'  {k}: [{s}, {i}]' for k, s, i in entries)
    with atomic_path(path, suffix='.yaml') as tmp:
        tmp.write_text('\n'.join(lines + [body.rstrip('\n'), 'nodes:', nodes]).lstrip('\n')
                       + '\n')


# ----------------------------------------------------------------------------- dense view

@dataclass
class DenseExport:
    times_s: np.ndarray            # (R,)
    temperatures_k: np.ndarray     # (R, N) in dense order
    loads_w: np.ndarray | None     # (R, N) from the Q columns, or None


def export_dense(export: TDExport, node_map: NodeMap, unit: str | None = None) -> DenseExport:
    """
    Return the export's mapped nodes in dense order, kelvin.

    ``unit`` defaults to the node map's ``temperature_unit`` (then C, Thermal Desktop's usual
    output unit).
    """
    unit = check_unit(unit or node_map.temperature_unit or 'C')
    name = export.path or 'export'
    tcols = export.node_columns('T')
    missing = [k for k in node_map.keys if k not in tcols]
    if missing:
        shown = ', '.join(f'{k.split(".")[0]}.T{k.split(".")[1]}' for k in missing[:6])
        more = f' and {len(missing) - 6} more' if len(missing) > 6 else ''
        raise TDFormatError(f'{name}: {len(missing)} mapped node(s) missing: {shown}{more}')
    n = len(node_map.keys) if node_map.n_dense is None else node_map.n_dense
    R = export.n_rows
    T = np.full((R, n), np.nan)          # a partial map (calibration) leaves the rest NaN
    for k, key in enumerate(node_map.keys):
        T[:, node_map.dense_index[k]] = export.values[tcols[key]]
    T = to_kelvin(T, unit)
    if np.any(np.nan_to_num(T, nan=0.0) < 0):
        r, g = np.argwhere(T < 0)[0]
        key = node_map.keys[int(np.flatnonzero(node_map.dense_index == g)[0])]
        raise TDFormatError(f'{name}: {key} is below 0 K at row {r + 1} with the stated unit '
                            f'{unit} (wrong temperature unit?)')
    qcols = export.node_columns('Q')
    have = [k for k in node_map.keys if k in qcols]
    Q = None
    if have:
        lacking = [k for k in node_map.keys if k not in qcols]
        if lacking:
            shown = ', '.join(f'{k.split(".")[0]}.Q{k.split(".")[1]}' for k in lacking[:6])
            raise TDFormatError(f'{name}: Q columns for {len(lacking)} mapped node(s) missing '
                                f'(either all or none): {shown}')
        Q = np.full((R, n), np.nan)
        for k, key in enumerate(node_map.keys):
            Q[:, node_map.dense_index[k]] = export.values[qcols[key]]
    return DenseExport(times_s=np.asarray(export.times_s, float), temperatures_k=T, loads_w=Q)
