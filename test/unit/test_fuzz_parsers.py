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
Property-based fuzzing (Hypothesis) of the validators and the TD CSV and spacecraft parsers.

The parsers are the Thermal Desktop CSV parser and the spacecraft parser. Any input gives
either a valid result or a one-line ValueError (the parser's own error type), never
another exception, a hang or a multi-line message.
"""
import copy
import math
import tempfile

from helpers import default_data, plate_spacecraft, TD_FIXTURES
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
import pytest

from thermal_piml_ros.common import safe_read
from thermal_piml_ros.common.validation import check_beta, check_dense, check_orbit_angle
from thermal_piml_ros.geometry.spacecraft import SpacecraftError
from thermal_piml_ros.geometry.spacecraft_parser import DEFAULT_SPACECRAFT, parse_spacecraft
from thermal_piml_ros.physics.physical_bounds import (check_loads, check_temperatures,
                                                      physical_bounds)
from thermal_piml_ros.training.td_csv import read_td_csv, TDExport, TDFormatError, write_td_csv

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SC = plate_spacecraft(dense=2)            # 4 dense nodes
BOUNDS = physical_bounds(SC)
DEFAULT = default_data()
DEFAULT_TEXT = DEFAULT_SPACECRAFT.read_bytes()

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
magnitudes = st.one_of(any_float, st.floats(-1e3, 1e3), st.sampled_from([0.0, -0.0, 1e308]))


def assert_one_line(exc: BaseException) -> None:
    text = str(exc)
    assert text.strip() and '\n' not in text.strip(), repr(text)


# ----------------------------------------------------------------------------- validators

@FUZZ
@given(arrays(float, st.integers(0, 6), elements=magnitudes), st.booleans())
def test_physical_bound_checks_accept_only_physical_values(x, loads):
    check = check_loads if loads else check_temperatures
    try:
        out = check('x', x, SC)
    except ValueError as exc:
        assert_one_line(exc)
        assert str(exc).startswith('x: ')
        return
    assert out.shape == (SC.n_dense,) and np.all(np.isfinite(out))
    if loads:
        assert np.all((out >= 0) & (out <= BOUNDS.max_loads_w))
    else:
        assert np.all((out >= BOUNDS.min_k) & (out <= BOUNDS.max_k))


@FUZZ
@given(st.one_of(arrays(float, st.tuples(st.integers(1, 3), st.integers(0, 5)),
                        elements=magnitudes),
                 st.lists(st.one_of(st.none(), st.text(max_size=3), any_float), max_size=5)),
       st.booleans())
def test_check_dense_gives_an_array_or_one_line(x, kelvin):
    try:
        out = check_dense('v', x, 4, kelvin=kelvin)
    except ValueError as exc:
        assert_one_line(exc)
        return
    assert out.shape[-1] == 4 and np.all(np.isfinite(out)) and (not kelvin or np.all(out >= 0))


@FUZZ
@given(st.one_of(any_float, st.integers(-10 ** 400, 10 ** 400), st.text(max_size=5),
                 st.none()))
def test_angle_checks_give_an_angle_or_one_line(value):
    for check, ok in ((check_beta, lambda b: -90 <= b <= 90),
                      (check_orbit_angle, lambda a: 0 <= a < 360)):
        try:
            out = check(value)
        except ValueError as exc:
            assert_one_line(exc)
            continue
        assert math.isfinite(out) and ok(out)


# ----------------------------------------------------------------------------- TD CSV

def _write_read(export: TDExport) -> TDExport:
    with tempfile.TemporaryDirectory() as d:
        path = f'{d}/x.csv'
        write_td_csv(path, export)
        return read_td_csv(path)


@FUZZ
@given(st.data())
def test_td_csv_round_trip_is_lossless(data):
    rows = data.draw(st.integers(1, 6))
    steps = data.draw(arrays(float, rows, elements=st.floats(1e-3, 1e4)))
    times = np.cumsum(steps) - steps[0]
    ids = data.draw(st.lists(st.integers(0, 10 ** 6), min_size=1, max_size=4, unique=True))
    finite = st.floats(-1e300, 1e300, allow_nan=False)
    values = {'Times': times}
    columns = ['Times']
    for i in ids:
        for kind in ('T', 'Q'):
            name = f'SUB.{kind}{i}'
            columns.append(name)
            values[name] = data.draw(arrays(float, rows, elements=finite))
    columns.append('case')
    values['case'] = data.draw(st.lists(st.text('abc xyz', max_size=6), min_size=rows,
                                        max_size=rows))
    back = _write_read(TDExport(columns=columns, values=values))
    assert back.columns == columns
    for c in columns:
        if c == 'case':
            assert back.values[c] == [v.strip() for v in values[c]]
        else:
            assert np.array_equal(back.values[c], values[c])


BASIC = (TD_FIXTURES / 'basic.csv').read_bytes()


@st.composite
def mutated_csv(draw):
    raw = bytearray(BASIC)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(['flip', 'delete', 'insert', 'cell', 'truncate', 'dupline']))
        at = draw(st.integers(0, max(0, len(raw) - 1)))
        if op == 'flip' and raw:
            raw[at] ^= draw(st.integers(1, 255))
        elif op == 'delete':
            del raw[at:at + draw(st.integers(1, 40))]
        elif op == 'insert':
            raw[at:at] = draw(st.one_of(
                st.binary(min_size=1, max_size=8),
                st.sampled_from([b',', b'\n', b'"', b'nan', b'1e999', b'\xff\xfe', b'-1e6',
                                 b'\r\n', b'D+9'])))
        elif op == 'cell':
            lines = bytes(raw).split(b'\n')
            k = draw(st.integers(0, len(lines) - 1))
            cells = lines[k].split(b',')
            j = draw(st.integers(0, len(cells) - 1))
            cells[j] = draw(st.sampled_from([b'', b'inf', b'-300', b'1e6', b'x', b'"1"',
                                             b'Times', b'PANEL.T1', b'9' * 400]))
            lines[k] = b','.join(cells)
            raw = bytearray(b'\n'.join(lines))
        elif op == 'truncate':
            del raw[at:]
        elif op == 'dupline':
            lines = bytes(raw).split(b'\n')
            k = draw(st.integers(0, len(lines) - 1))
            lines.insert(k, lines[k])
            raw = bytearray(b'\n'.join(lines))
    return bytes(raw)


@FUZZ
@given(mutated_csv())
def test_mutated_td_csv_is_parsed_or_refused_in_one_line(raw):
    with tempfile.TemporaryDirectory() as d:
        path = f'{d}/orbit_001_beta_1.00.csv'
        with open(path, 'wb') as fh:
            fh.write(raw)
        try:
            export = read_td_csv(path)
        except TDFormatError as exc:
            assert_one_line(exc)
            assert path in str(exc) or 'temperature unit' in str(exc)
            return
    t = export.times_s
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)
    for c in export.columns:
        if c != export.time_column and isinstance(export.values[c], np.ndarray):
            assert np.all(np.isfinite(export.values[c]))


# ----------------------------------------------------------------------------- spacecraft

def _paths(node, prefix=()):
    """Every (path) to a value in the nested dict/list document."""
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, prefix + (i,))
    return out


PATHS = [p for p in _paths(DEFAULT) if p]
junk = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 30, 10 ** 30),
                 st.sampled_from([10 ** 400, 2 ** 31, 0, -1, 1000, 30]),
                 any_float, st.sampled_from([1e-12, 1e6, 1e300, -1e-9]),
                 st.text(max_size=8), st.lists(st.floats(-2, 2), max_size=4),
                 st.dictionaries(st.text(max_size=4), st.integers(0, 3), max_size=2))


@st.composite
def mutated_spacecraft(draw):
    data = copy.deepcopy(DEFAULT)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = data
        try:
            for k in path[:-1]:
                parent = parent[k]
            op = draw(st.sampled_from(['replace', 'replace', 'delete', 'add']))
            if op == 'replace':
                parent[path[-1]] = draw(junk)
            elif op == 'delete':
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=6))] = draw(junk)
            else:
                parent.append(copy.deepcopy(parent[path[-1]]))
        except (KeyError, IndexError, TypeError, AttributeError):
            continue                                         # an earlier mutation moved it
    return data


@FUZZ
@given(mutated_spacecraft())
def test_mutated_spacecraft_is_valid_or_refused_in_one_line(data):
    try:
        sc = parse_spacecraft(data)
    except SpacecraftError as exc:
        assert_one_line(exc)
        assert len(str(exc)) < 400
        return
    assert sc.n_dense >= 1 and all(s.area > 0 for s in sc.surfaces)


@FUZZ
@given(st.data())
def test_mutated_spacecraft_text_is_valid_or_refused_in_one_line(data):
    raw = bytearray(DEFAULT_TEXT)
    for _ in range(data.draw(st.integers(1, 3))):
        at = data.draw(st.integers(0, len(raw) - 1))
        piece = data.draw(st.sampled_from([b'&a ', b'*a', b'[', b'{', b'}', b': ', b'\n  ',
                                           b'- ', b'!!python/object ', b'\xff', b'1e999',
                                           b'#', b'"', b'\t']))
        raw[at:at + data.draw(st.integers(0, 3))] = piece
    try:
        doc = safe_read.load_yaml(safe_read.decode_utf8(bytes(raw), 'spacecraft file', 'f',
                                                        error=SpacecraftError),
                                  'spacecraft file f', error=SpacecraftError)
        parse_spacecraft(doc)
    except SpacecraftError as exc:
        assert_one_line(exc)


@pytest.mark.parametrize('bad', [b'\x00' * 10, b'a: *b\n', b'{' * 100])
def test_broken_yaml_is_a_one_line_error(bad):
    with pytest.raises(SpacecraftError) as info:
        text = safe_read.decode_utf8(bad, 'spacecraft file', 'f', error=SpacecraftError)
        parse_spacecraft(safe_read.load_yaml(text, 'spacecraft file f', error=SpacecraftError))
    assert_one_line(info.value)
