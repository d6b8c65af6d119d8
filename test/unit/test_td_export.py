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
Thermal Desktop CSV exports: the awkward cases real exports have, refusals, lossless round trip.

Fixtures (test/fixtures/td/) belong to a small two-surface spacecraft (a 3 x 3 panel, a
3-node boom) whose node map uses non-contiguous ids (PANEL.T1..T9, BOOM.T100..T102).
Fixture values are T = 20 + 1.5 k + 0.01 t (deg C) and Q = 0.25 + 0.05 k + 0.001 t (W) for
dense node k at time t.
"""
from helpers import TD_FIXTURES as FIX
import numpy as np
import pytest

from thermal_piml_ros.training import td_csv as td
from thermal_piml_ros.training import td_node_map as nm


@pytest.fixture(scope='module')
def node_map(td_sc):
    return nm.load_node_map(FIX / 'node_map.yaml', td_sc)


def expected_T_C(times):
    k = np.arange(12)
    return 20.0 + 1.5 * k[None, :] + 0.01 * np.asarray(times, float)[:, None]


def expected_Q(times):
    k = np.arange(12)
    return 0.25 + 0.05 * k[None, :] + 0.001 * np.asarray(times, float)[:, None]


def test_node_map_covers_every_dense_node_once(td_sc, node_map):
    assert len(node_map.keys) == td_sc.n_dense
    assert sorted(node_map.dense_index.tolist()) == list(range(td_sc.n_dense))
    assert node_map.keys[9:] == ['BOOM.100', 'BOOM.101', 'BOOM.102']     # lower-case accepted
    assert node_map.temperature_unit == 'C'


@pytest.mark.parametrize('name', ['basic.csv', 'awkward.csv'])
def test_exports_parse_to_the_expected_dense_values(name, node_map):
    export = td.read_td_csv(FIX / name)
    dense = nm.export_dense(export, node_map)
    np.testing.assert_allclose(dense.temperatures_k, expected_T_C(dense.times_s) + 273.15,
                               atol=1e-9)
    np.testing.assert_allclose(dense.loads_w, expected_Q(dense.times_s), atol=1e-9)


def test_awkward_export_details_are_read_correctly(node_map):
    """
    An export with every awkward detail below is read correctly.

    BOM, CRLF, quoted headers, white space, any column order, a text column with a comma,
    sun vector, unmapped SPACE (-270.42 C) and CHAMBER submodels, a Fortran exponent,
    trailing commas, blank line, 120 s steps with a shorter last step.
    """
    export = td.read_td_csv(FIX / 'awkward.csv')
    assert export.columns[0] == 'case'                       # BOM and quotes removed
    assert export.values['case'][0] == 'hot case, orbit 1'
    assert export.time_column == 'Times'
    np.testing.assert_array_equal(export.times_s, [0, 120, 240, 360, 420])
    assert '' not in export.columns                          # trailing comma ignored
    assert export.submodels() == ['BOOM', 'CHAMBER', 'PANEL', 'SPACE']
    np.testing.assert_allclose(export.values['SPACE.T1'], -270.42)
    dense = nm.export_dense(export, node_map)                # unmapped submodels ignored
    assert dense.temperatures_k.shape == (5, 12)


def test_fahrenheit_export_without_q_converts_units_and_has_no_loads(node_map):
    export = td.read_td_csv(FIX / 'fahrenheit_no_q.csv')
    dense = nm.export_dense(export, node_map, unit='F')
    np.testing.assert_allclose(dense.temperatures_k, expected_T_C(dense.times_s) + 273.15,
                               atol=1e-3)
    assert dense.loads_w is None
    np.testing.assert_array_equal(dense.times_s, [0, 30, 90, 100])   # non-uniform cadence
    for unit in td.UNITS:
        x = np.array([-40.0, 0.0, 300.0])
        np.testing.assert_allclose(td.to_kelvin(td.from_kelvin(x + 273.15, unit), unit),
                                   x + 273.15)
    np.testing.assert_allclose(td.to_kelvin([-40.0], 'F'), [233.15])
    np.testing.assert_allclose(td.to_kelvin([0.0], 'C'), [273.15])
    with pytest.raises(td.TDFormatError, match='unit'):
        td.to_kelvin([1.0], 'R')


def test_wrong_unit_refused(node_map):
    export = td.read_td_csv(FIX / 'basic.csv')
    export.values = {k: (v - 300.0 if k.startswith('PANEL.T') else v)
                     for k, v in export.values.items()}
    with pytest.raises(td.TDFormatError, match='below 0 K'):
        nm.export_dense(export, node_map, unit='C')


REFUSALS = [
    ('bad_empty.csv', 'empty CSV'),
    ('bad_header_only.csv', 'no data rows'),
    ('bad_duplicate_column.csv', "duplicate column 'PANEL.T3'"),
    ('bad_non_numeric.csv', "row 2 (line 3), column 'PANEL.T4': 'n/a' is not a finite number"),
    ('bad_truncated_last_row.csv', 'truncated last row'),
    ('bad_times_not_increasing.csv', 'Times not increasing at row 3'),
    ('bad_no_times.csv', 'no Times column'),
]


@pytest.mark.parametrize('name,words', REFUSALS)
def test_malformed_csv_is_refused_naming_the_file_and_problem(name, words):
    with pytest.raises(td.TDFormatError) as info:
        td.read_td_csv(FIX / name)
    msg = str(info.value)
    assert words in msg and name in msg
    assert '\n' not in msg


def test_export_not_matching_the_node_map_is_refused(td_sc, node_map):
    with pytest.raises(td.TDFormatError) as info:
        nm.export_dense(td.read_td_csv(FIX / 'bad_missing_node.csv'), node_map)
    assert 'mapped node(s) missing: BOOM.T102' in str(info.value)
    with pytest.raises(td.TDFormatError, match='Q columns for 8 mapped node'):
        nm.export_dense(td.read_td_csv(FIX / 'bad_partial_q.csv'), node_map)
    with pytest.raises(td.TDFormatError) as info:
        nm.load_node_map(FIX / 'node_map_incomplete.yaml', td_sc)
    assert 'does not cover 1 of 12 dense nodes' in str(info.value)
    assert 'boom[2]' in str(info.value)


def test_invalid_node_map_is_refused_naming_the_problem(td_sc, tmp_path):
    cases = {
        'nodes: {PANEL.1: [hull, 0]}': "unknown surface 'hull'",
        'nodes: {PANEL.1: [panel, 9]}': 'is not a dense node of panel (0..8)',
        'nodes: {PANEL-1: [panel, 0]}': 'is not SUBMODEL.<id>',
        'nodes: {PANEL.1: [panel, 0], PANEL.2: [panel, 0]}': 'both map to panel[0]',
        'nodes: {PANEL.1: [panel, 0], panel.1: [panel, 1]}': 'listed twice',
        'temperature_unit: R\nnodes: {PANEL.1: [panel, 0]}': 'unit',
        'nodes: [1, 2]': 'needs a non-empty "nodes" mapping',
        'nodes: {a: [': 'not valid YAML',
    }
    for i, (text, words) in enumerate(cases.items()):
        p = tmp_path / f'map{i}.yaml'
        p.write_text(text)
        with pytest.raises(td.TDFormatError) as info:
            nm.load_node_map(p, td_sc)
        assert words in str(info.value), (text, str(info.value))


@pytest.mark.parametrize('name', ['basic.csv', 'awkward.csv', 'fahrenheit_no_q.csv'])
def test_import_export_lossless(name, tmp_path):
    first = td.read_td_csv(FIX / name)
    out = tmp_path / 'again.csv'
    td.write_td_csv(out, first)
    second = td.read_td_csv(out)
    assert second.columns == first.columns
    for c in first.columns:
        a, b = first.values[c], second.values[c]
        if isinstance(a, list):
            assert a == b, c
        else:
            np.testing.assert_array_equal(a, b, err_msg=c)
    td.write_td_csv(tmp_path / 'third.csv', second)
    assert (tmp_path / 'third.csv').read_bytes() == out.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['again.csv', 'third.csv']  # atomic


def test_export_with_formats_round_trips(node_map, tmp_path):
    first = td.read_td_csv(FIX / 'basic.csv')
    td.write_td_csv(tmp_path / 'f.csv', first, float_format={'T': '%.6f', 'Q': '%.9g',
                                                             'time': None}, line_end='\r\n')
    again = td.read_td_csv(tmp_path / 'f.csv')
    np.testing.assert_array_equal(nm.export_dense(again, node_map).temperatures_k,
                                  nm.export_dense(first, node_map).temperatures_k)


def test_default_node_map_numbers_nodes_per_submodel(td_sc):
    entries = nm.default_node_map(td_sc)
    assert [e[0] for e in entries[:4]] == ['PANEL.11', 'PANEL.12', 'PANEL.13', 'PANEL.21']
    assert [e[0] for e in entries[-3:]] == ['BOOM.1', 'BOOM.2', 'BOOM.3']
    assert [(e[1], e[2]) for e in entries[:2]] == [('panel', 0), ('panel', 1)]


def test_header_names_with_line_breaks_are_refused_in_one_line(tmp_path):
    # Found by test_fuzz_parsers: a quote opened in the header swallows the rows into one
    # column name, which the "no Times column" message printed with its line breaks.
    path = tmp_path / 'quoted_header.csv'
    path.write_text('"Times,PANEL.T1\n0,20.0\n60,20.6\n')
    with pytest.raises(td.TDFormatError) as info:
        td.read_td_csv(path)
    msg = str(info.value)
    assert 'no Times column' in msg and '\n' not in msg
