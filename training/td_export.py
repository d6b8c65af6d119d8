"""Thermal Desktop CSV exports (SPEC section 7): parser, writer and the node map.

CSV layout (as written from a Thermal Desktop save file, OpenTD / pyopentd style):

* one header row, then one row per output time; any column order;
* ``Times``: time in seconds (strictly increasing; the cadence may be non-uniform,
  e.g. 120 s steps and a shorter last step);
* ``SUBMODEL.T<id>``: node temperatures in the unit the user states (``C``, ``K``
  or ``F``); ``SUBMODEL.Q<id>``: optional node heat rates, W (the absorbed
  environmental loads when exported from TD);
* anything else (a ``case`` text column, sun / planet vectors, ...) is kept but
  ignored; columns with an empty name (a trailing comma) are ignored as well;
* node ids need not be contiguous (T1...T9, T100...T105); submodels that the
  node map does not name (a test chamber, the ``SPACE`` boundary node at
  -270.42 C) are ignored;
* tolerated: a UTF-8 byte-order mark, white space around cells, quoted cells
  and headers, CRLF line ends, blank lines, Fortran ``D`` exponents (``1.5D+02``).

Refused with a one-line :class:`TDFormatError` (a ValueError) naming the file and
the problem: an empty file or one without data rows, duplicate column names, a
non-numeric or non-finite cell in a ``Times``/``T``/``Q`` column (row, line and
column named), a row with too few cells (a truncated last row says so) or too
many, times that do not increase, missing ``Times``.

Node map (YAML)::

    temperature_unit: C          # optional; the unit of the export's T columns
    nodes:                       # SUBMODEL.<id> -> (surface, dense index within it)
      MAIN_1.101: {surface: main_1, index: 0}
      MAIN_1.102: [main_1, 1]    # short form

A node map must cover every dense node of the spacecraft exactly once (the
uncovered nodes are listed otherwise). Submodel names compare case-insensitively.

Import followed by export is lossless: :func:`write_td_csv` writes every column
of a :class:`TDExport` back in its order, numbers in Python's shortest
round-trip form (or a requested format), text cells verbatim.
"""
from __future__ import annotations

import csv
import io
import math
import pathlib
import re
from dataclasses import dataclass, field

import numpy as np
import yaml

from thermal_piml_ros.io_utils import atomic_path

UNITS = ('C', 'K', 'F')
NODE_COLUMN = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)\.([TQ])(\d+)$')
TIME_NAMES = ('times', 'time')


class TDFormatError(ValueError):
    """A Thermal Desktop export or node map cannot be used (one-line message)."""


# ----------------------------------------------------------------------------- units

def to_kelvin(values, unit: str) -> np.ndarray:
    unit = check_unit(unit)
    x = np.asarray(values, float)
    if unit == 'K':
        return x.copy()
    if unit == 'C':
        return x + 273.15
    return (x - 32.0) * (5.0 / 9.0) + 273.15


def from_kelvin(values, unit: str) -> np.ndarray:
    unit = check_unit(unit)
    x = np.asarray(values, float)
    if unit == 'K':
        return x.copy()
    if unit == 'C':
        return x - 273.15
    return (x - 273.15) * (9.0 / 5.0) + 32.0


def check_unit(unit) -> str:
    u = str(unit).strip().upper().replace('°', '').replace('DEG', '')
    u = {'CELSIUS': 'C', 'KELVIN': 'K', 'FAHRENHEIT': 'F'}.get(u, u)
    if u not in UNITS:
        raise TDFormatError(f'temperature unit must be C, K or F, got {unit!r}')
    return u


# ----------------------------------------------------------------------------- export

def node_key(submodel: str, node_id) -> str:
    """Canonical node name ``SUBMODEL.<id>`` (submodel upper-cased, id without zeros)."""
    return f'{submodel.upper()}.{int(node_id)}'


@dataclass
class TDExport:
    """A parsed export. Numeric columns (Times, T, Q) as float arrays, others as text."""

    columns: list                      # header names in file order
    values: dict                       # column name -> (R,) float array or list of str
    path: str = ''

    @property
    def n_rows(self) -> int:
        return len(self.times_s)

    @property
    def time_column(self) -> str:
        for c in self.columns:
            if c.strip().lower() in TIME_NAMES:
                return c
        raise TDFormatError(f'{self.path or "export"}: no Times column')

    @property
    def times_s(self) -> np.ndarray:
        return self.values[self.time_column]

    def node_columns(self, kind: str) -> dict:
        """node key (``SUB.<id>``) -> column name, for kind 'T' or 'Q'."""
        out = {}
        for c in self.columns:
            m = NODE_COLUMN.match(c)
            if m and m.group(2) == kind:
                out[node_key(m.group(1), m.group(3))] = c
        return out

    def submodels(self) -> list:
        return sorted({k.split('.')[0] for k in self.node_columns('T')})


def column_kind(name: str) -> str:
    if name.strip().lower() in TIME_NAMES:
        return 'time'
    m = NODE_COLUMN.match(name)
    if m:
        return m.group(2)
    return 'other'


def _clean(cell: str) -> str:
    c = cell.strip()
    if len(c) >= 2 and c[0] == c[-1] and c[0] in '"\'':
        c = c[1:-1].strip()
    return c


def _to_float(cell: str) -> float:
    c = cell.strip()
    if not c:
        raise ValueError('empty cell')
    return float(c.replace('D', 'E').replace('d', 'e'))


def read_td_csv(path) -> TDExport:
    """Parse one export; see the module docstring for what is accepted and refused."""
    path = pathlib.Path(path)
    name = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise TDFormatError(f'{name}: cannot read ({exc.strerror or exc})') from None
    try:
        text = raw.decode('utf-8-sig')
    except UnicodeDecodeError:
        text = raw.decode('latin-1')
    if text.startswith('\ufeff'):
        text = text[1:]
    if not text.strip():
        raise TDFormatError(f'{name}: empty CSV (no header row)')
    reader = csv.reader(io.StringIO(text, newline=''), skipinitialspace=True)
    rows = []          # (line number, cells)
    header = None
    try:
        for cells in reader:
            if not cells or all(not c.strip() for c in cells):
                continue
            if header is None:
                header = [_clean(c) for c in cells]
                continue
            rows.append((reader.line_num, cells))
    except csv.Error as exc:
        raise TDFormatError(f'{name}: line {reader.line_num}: malformed CSV ({exc})') from None
    if header is None:
        raise TDFormatError(f'{name}: empty CSV (no header row)')
    used = [i for i, c in enumerate(header) if c]          # drop empty names (trailing commas)
    seen = {}
    for i in used:
        key = header[i]
        if key in seen:
            raise TDFormatError(f'{name}: duplicate column {key!r} (columns {seen[key] + 1} '
                                f'and {i + 1})')
        seen[key] = i
    times = [header[i] for i in used if column_kind(header[i]) == 'time']
    if not times:
        raise TDFormatError(f'{name}: no Times column (columns: '
                            f'{", ".join(header[i] for i in used[:6])}...)')
    if len(times) > 1:
        raise TDFormatError(f'{name}: more than one time column ({", ".join(times)})')
    if not rows:
        raise TDFormatError(f'{name}: no data rows (only a header)')
    width = len(header)
    for r, (line, cells) in enumerate(rows):
        if len(cells) != width:
            extra = [c for c in cells[width:] if c.strip()]
            if len(cells) > width and not extra:
                rows[r] = (line, cells[:width])          # trailing empty cells
                continue
            if len(cells) < width and r == len(rows) - 1:
                raise TDFormatError(f'{name}: truncated last row {r + 1} (line {line}): '
                                    f'{len(cells)} of {width} cells')
            raise TDFormatError(f'{name}: row {r + 1} (line {line}) has {len(cells)} cells, '
                                f'the header has {width}')
    values = {}
    numeric = [i for i in used if column_kind(header[i]) != 'other']
    for i in used:
        if column_kind(header[i]) == 'other':
            values[header[i]] = [_clean(cells[i]) for _, cells in rows]
    try:                                                    # fast path: plain numbers
        block = np.array([[cells[i] for i in numeric] for _, cells in rows], dtype=float)
        if not np.all(np.isfinite(block)):
            raise ValueError
    except ValueError:
        block = np.empty((len(rows), len(numeric)))
        for k, i in enumerate(numeric):
            for r, (line, cells) in enumerate(rows):
                c = _clean(cells[i])
                try:
                    x = _to_float(c)
                except ValueError:
                    x = math.nan
                if not math.isfinite(x):
                    raise TDFormatError(f'{name}: row {r + 1} (line {line}), column '
                                        f'{header[i]!r}: {c if c else "(empty)"!r} is not a '
                                        f'finite number')
                block[r, k] = x
    for k, i in enumerate(numeric):
        values[header[i]] = block[:, k].copy()
    node_owner = {}
    for i in numeric:
        m = NODE_COLUMN.match(header[i])
        if m:
            key = (node_key(m.group(1), m.group(3)), m.group(2))
            if key in node_owner:
                raise TDFormatError(f'{name}: columns {node_owner[key]!r} and {header[i]!r} '
                                    f'name the same node')
            node_owner[key] = header[i]
    columns = [header[i] for i in used]
    t = values[times[0]]
    d = np.diff(t)
    if np.any(d <= 0):
        r = int(np.flatnonzero(d <= 0)[0]) + 1
        raise TDFormatError(f'{name}: {times[0]} not increasing at row {r + 1} (line '
                            f'{rows[r][0]}): {t[r]:g} s after {t[r - 1]:g} s')
    return TDExport(columns=columns, values=values, path=name)


def _fmt(x: float, float_format) -> str:
    if float_format is None:
        return repr(float(x))
    return float_format % x


def write_td_csv(path, export: TDExport, float_format: dict | str | None = None,
                 line_end: str = '\n') -> None:
    """Write ``export`` atomically, every column in order.

    ``float_format``: None (shortest round-trip repr: lossless), one %-format for all
    numeric columns, or a dict by column kind ('time', 'T', 'Q') with None meaning repr.
    """
    buf = io.StringIO(newline='')
    w = csv.writer(buf, lineterminator=line_end)
    w.writerow(export.columns)
    n = export.n_rows
    cols = []
    for c in export.columns:
        v = export.values[c]
        kind = column_kind(c)
        if kind == 'other':
            cols.append(list(v))
            continue
        ff = float_format.get(kind) if isinstance(float_format, dict) else float_format
        if ff is None:
            cols.append([repr(x) for x in np.asarray(v, float).tolist()])
        else:
            cols.append([ff % x for x in np.asarray(v, float).tolist()])
    for r in range(n):
        w.writerow([col[r] for col in cols])
    with atomic_path(path, suffix='.csv') as tmp:
        tmp.write_text(buf.getvalue(), newline='')


# ----------------------------------------------------------------------------- node map

@dataclass
class NodeMap:
    """``keys[k]`` (``SUB.<id>``) is dense node ``dense_index[k]``; covers every dense node."""

    keys: list
    dense_index: np.ndarray
    temperature_unit: str | None = None
    path: str = ''
    meta: dict = field(default_factory=dict)

    def column_names(self, kind: str) -> list:
        return [f'{k.split(".")[0]}.{kind}{k.split(".")[1]}' for k in self.keys]


def load_node_map(path, sc) -> NodeMap:
    """Read and check a node-map YAML against spacecraft ``sc``."""
    path = pathlib.Path(path)
    name = str(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise TDFormatError(f'node map {name}: cannot read ({exc.strerror or exc})') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' (line {mark.line + 1})' if mark else ''
        raise TDFormatError(f'node map {name}: not valid YAML{where}') from None
    if not isinstance(data, dict) or not isinstance(data.get('nodes'), dict) or \
            not data['nodes']:
        raise TDFormatError(f'node map {name}: needs a non-empty "nodes" mapping '
                            f'(SUBMODEL.<id>: {{surface: NAME, index: K}})')
    unit = data.get('temperature_unit')
    unit = check_unit(unit) if unit is not None else None
    offsets = sc.offsets(sc.dense_nodalization)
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
    if missing:
        shown = ', '.join(_dense_name(sc, g) for g in missing[:5])
        more = f' and {len(missing) - 5} more' if len(missing) > 5 else ''
        raise TDFormatError(f'node map {name}: does not cover {len(missing)} of {sc.n_dense} '
                            f'dense nodes of spacecraft {sc.name!r}: {shown}{more}')
    meta = {k: v for k, v in data.items() if k != 'nodes'}
    return NodeMap(keys=keys, dense_index=np.array(dense), temperature_unit=unit, path=name,
                   meta=meta)


def _dense_name(sc, g: int) -> str:
    off = sc.offsets(sc.dense_nodalization)
    s = int(np.searchsorted(off, g, side='right')) - 1
    return f'{sc.surfaces[s].name}[{g - off[s]}]'


def submodel_names(sc) -> list:
    """A TD-style submodel name per surface: upper case, [A-Z0-9_], unique."""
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
    """TD-style ids: rectangle node (i, j) -> (i + 1) * 10^d + j + 1 (101..110, 201.., ...:
    not contiguous), cylinder node k -> k + 1."""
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
    """The export's mapped nodes in dense order, kelvin. ``unit`` defaults to the node
    map's ``temperature_unit`` (then C, Thermal Desktop's usual output unit)."""
    unit = check_unit(unit or node_map.temperature_unit or 'C')
    name = export.path or 'export'
    tcols = export.node_columns('T')
    missing = [k for k in node_map.keys if k not in tcols]
    if missing:
        shown = ', '.join(f'{k.split(".")[0]}.T{k.split(".")[1]}' for k in missing[:6])
        more = f' and {len(missing) - 6} more' if len(missing) > 6 else ''
        raise TDFormatError(f'{name}: {len(missing)} mapped node(s) missing: {shown}{more}')
    n = len(node_map.keys)
    R = export.n_rows
    T = np.empty((R, n))
    for k, key in enumerate(node_map.keys):
        T[:, node_map.dense_index[k]] = export.values[tcols[key]]
    T = to_kelvin(T, unit)
    if np.any(T < 0):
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
        Q = np.empty((R, n))
        for k, key in enumerate(node_map.keys):
            Q[:, node_map.dense_index[k]] = export.values[qcols[key]]
    return DenseExport(times_s=np.asarray(export.times_s, float), temperatures_k=T, loads_w=Q)


__all__ = ['UNITS', 'TDFormatError', 'TDExport', 'read_td_csv', 'write_td_csv', 'NodeMap',
           'load_node_map', 'write_node_map', 'default_node_map', 'submodel_names',
           'default_node_ids', 'DenseExport', 'export_dense', 'to_kelvin', 'from_kelvin',
           'check_unit', 'node_key', 'column_kind']
