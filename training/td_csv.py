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
Thermal Desktop CSV exports (SPEC section 7): the parser and the writer.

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
the problem: not a regular file, larger than :data:`MAX_CSV_BYTES` (from its size,
before reading), an empty file or one without data rows, duplicate column names, a
non-numeric or non-finite cell in a ``Times``/``T``/``Q`` column (row, line and
column named), a row with too few cells (a truncated last row says so) or too
many, times that do not increase, missing ``Times``.

Import followed by export is lossless: :func:`write_td_csv` writes every column
of a :class:`TDExport` back in its order, numbers in Python's shortest
round-trip form (or a requested format), text cells verbatim.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
import io
import math
import pathlib
import re

import numpy as np

from thermal_piml_ros.common.constants import KELVIN_OFFSET
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.safe_read import read_bytes

MAX_CSV_BYTES = 32 * 1024 * 1024      # one export; refused from its size before it is read

SYNTHETIC = 'synthetic TD-format dataset'   # the name of every file the reference solver writes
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
        return x + KELVIN_OFFSET
    return (x - 32.0) * (5.0 / 9.0) + KELVIN_OFFSET


def from_kelvin(values, unit: str) -> np.ndarray:
    unit = check_unit(unit)
    x = np.asarray(values, float)
    if unit == 'K':
        return x.copy()
    if unit == 'C':
        return x - KELVIN_OFFSET
    return (x - KELVIN_OFFSET) * (9.0 / 5.0) + 32.0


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
        """Map node key (``SUB.<id>``) -> column name, for kind 'T' or 'Q'."""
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
    raw = read_bytes(path, 'TD export', MAX_CSV_BYTES, error=TDFormatError)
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
                            f'{", ".join(repr(header[i][:40]) for i in used[:6])}...)')
    if len(times) > 1:
        raise TDFormatError(f'{name}: more than one time column '
                            f'({", ".join(repr(t[:40]) for t in times[:6])})')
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


def write_td_csv(path, export: TDExport, float_format: dict | str | None = None,
                 line_end: str = '\n') -> None:
    """
    Write ``export`` atomically, every column in order.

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
