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

"""The sensor table: sensor frames to dense nodes, from parameters or a YAML file."""
from __future__ import annotations

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from thermal_piml_ros.estimation.estimator import ThermalEstimator
from thermal_piml_ros.estimation.sensor_table import (load_sensor_table, parse_sensor_table,
                                                      SensorTableError, surface_tolerance_m)
from thermal_piml_ros.geometry.mesh import cylinder_frame, dense_mesh
from thermal_piml_ros.node import parameters


def on_surface(sc, node: int, offset=(0.0, 0.0), out_m: float = 0.0) -> list:
    """
    Return a point of the surface of dense ``node``.

    Its cell centre moved by ``offset`` (fractions of a cell along u, v / the axis) and
    ``out_m`` off the surface.
    """
    mesh = dense_mesh(sc)
    s = int(mesh.surface_of[node])
    surf, n = sc.surfaces[s], sc.dense_nodalization[s]
    p = np.array(mesh.positions[node], float)
    if surf.is_2d:
        u, v = np.asarray(surf.u, float), np.asarray(surf.v, float)
        normal = np.cross(u, v) / np.linalg.norm(np.cross(u, v))
        p = p + offset[0] * u / n + offset[1] * v / n + out_m * normal
    else:
        axis, e1, _ = cylinder_frame(surf)
        p = p + offset[0] * np.asarray(surf.axis, float) / n + (surf.radius + out_m) * e1
    return [float(x) for x in p]


def table(**rows) -> dict:
    """Return the flat parameters of a table of ``rows`` (name: its fields)."""
    out = {'sensors.names': list(rows)}
    for name, fields in rows.items():
        out.update({f'sensors.{name}.{k}': v for k, v in fields.items()})
    return out


def test_every_dense_node_is_reached_by_index_and_by_position(sc):
    names = sc.surface_names
    for node in range(0, sc.n_dense, 7):
        s = int(dense_mesh(sc).surface_of[node])
        index = node - sc.dense_slices()[s].start
        t = parse_sensor_table(sc, table(
            by_index={'surface': names[s], 'index': index},
            by_position={'surface': names[s], 'position_m': on_surface(sc, node)},
            nearby={'surface': names[s], 'position_m': on_surface(sc, node, (0.3, -0.3),
                                                                  0.4 * surface_tolerance_m(
                                                                      sc.surfaces[s], 10))}))
        assert t.node_of('by_index') == t.node_of('by_position') == t.node_of('nearby') == node
    assert t.node_of('main_2/5') == sc.dense_slices()[1].start + 5      # the fallback
    with pytest.raises(ValueError, match='not in the sensor table'):
        t.node_of('tc_unknown')


def test_the_estimator_maps_table_frames_and_counts_unknown_ones(sc):
    t = parse_sensor_table(sc, table(tc_bench_01={'surface': 'optical_bench', 'index': 12}))
    est = ThermalEstimator(sc, model=None, sensors=t,
                           orbit_loads=lambda b, a: (np.zeros(sc.n_dense), False))
    bench = sc.dense_slices()[sc.surface_names.index('optical_bench')].start
    assert est.parse_frame_id('tc_bench_01') == bench + 12
    assert est.parse_frame_id('main_1/3') == 3
    with pytest.raises(ValueError, match='frame_id'):
        est.parse_frame_id('tc_bench_02')
    assert est.counters.rejected_frames == est.counters.rejected_measurements == 1


NAME = st.from_regex(r'[a-z][a-z0-9_]{0,10}', fullmatch=True)
BAD_NAMES = st.sampled_from(['', '1tc', 'tc.1', 'tc/1', 'tc 1', 'tc-1', '_tc', 'x' * 65])
FAULTS = ('surface', 'index_range', 'index_type', 'off_surface', 'duplicate', 'bad_name',
          'both', 'neither', 'unlisted')


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(NAME, st.integers(0, 10), st.integers(0, 9), st.booleans()),
                min_size=1, max_size=6, unique_by=lambda r: r[0]),
       st.sampled_from(FAULTS), st.data())
def test_valid_tables_parse_and_each_fault_is_refused_by_name(sc, rows, fault, data):
    names = sc.surface_names
    values = {'sensors.names': [r[0] for r in rows]}
    expect = {}
    for name, s, index, by_position in rows:
        sl = sc.dense_slices()[s]
        index = index % (sl.stop - sl.start)
        values[f'sensors.{name}.surface'] = names[s]
        if by_position:
            values[f'sensors.{name}.position_m'] = on_surface(sc, sl.start + index)
        else:
            values[f'sensors.{name}.index'] = index
        expect[name] = sl.start + index
    good = parse_sensor_table(sc, values)
    assert {n: good.node_of(n) for n in expect} == expect

    victim, s = rows[0][0], rows[0][1]
    base = f'sensors.{victim}'
    bad = dict(values)
    if fault == 'surface':
        bad[f'{base}.surface'] = data.draw(st.text(max_size=12).filter(lambda x: x not in names))
        key = f'{base}.surface'
    elif fault in ('index_range', 'index_type'):
        bad.pop(f'{base}.position_m', None)
        count = sc.dense_slices()[s].stop - sc.dense_slices()[s].start
        bad[f'{base}.index'] = data.draw(
            st.one_of(st.integers(count, 10 ** 6), st.integers(-10 ** 6, -2))
            if fault == 'index_range' else st.sampled_from([True, 2.0, '3', [1]]))
        key = f'{base}.index'
    elif fault == 'off_surface':
        bad.pop(f'{base}.index', None)
        tol = surface_tolerance_m(sc.surfaces[s], sc.dense_nodalization[s])
        out = data.draw(st.floats(1.05, 100.0)) * tol
        bad[f'{base}.position_m'] = on_surface(sc, sc.dense_slices()[s].start, out_m=out)
        key = f'{base}.position_m'
    elif fault == 'duplicate':
        bad['sensors.names'] = values['sensors.names'] + [victim]
        key = 'sensors.names'
    elif fault == 'bad_name':
        bad['sensors.names'] = values['sensors.names'] + [data.draw(BAD_NAMES)]
        key = 'sensors.names'
    elif fault == 'both':
        bad[f'{base}.index'] = 0
        bad[f'{base}.position_m'] = on_surface(sc, sc.dense_slices()[s].start)
        key = base
    elif fault == 'neither':
        bad.pop(f'{base}.index', None)
        bad.pop(f'{base}.position_m', None)
        key = base
    else:
        bad['sensors.zz_not_listed.surface'] = names[0]
        key = 'sensors.zz_not_listed.surface'
    with pytest.raises(SensorTableError) as info:
        parse_sensor_table(sc, bad)
    assert info.value.key == key
    assert f"parameter '{key}'" in str(info.value) and '\n' not in str(info.value)


def test_node_parameter_rows_expand_per_sensor_and_check_the_table(sc):
    values = {p.name: p.default for p in parameters.phase1_rows()}
    values['sensors.names'] = ['tc_a', 'tc_b']
    rows = {p.name: p for p in parameters.expanded_rows(sc, values)}
    for n in ('tc_a', 'tc_b'):
        assert {f'sensors.{n}.{k}' for k in ('surface', 'index', 'position_m')} <= set(rows)
    assert rows['sensors.tc_a.index'].default == -1
    arr = rows['sensors.tc_a.position_m']
    assert parameters.value_problem(arr, None) is None
    assert parameters.value_problem(arr, [0.1, 0.2, 0.3]) is None
    assert 'finite numbers' in parameters.value_problem(arr, [0.1, float('nan'), 0.3])
    names_row = next(p for p in parameters.phase1_rows() if p.name == 'sensors.names')
    assert 'strings' in parameters.value_problem(names_row, ['a', 3])
    values.update({'sensors.tc_a.surface': 'main_1', 'sensors.tc_a.index': 44,
                   'sensors.tc_a.position_m': None, 'sensors.tc_b.surface': 'main_9',
                   'sensors.tc_b.index': 0, 'sensors.tc_b.position_m': None})
    with pytest.raises(parameters.ParameterError, match="'sensors.tc_b.surface'"):
        parameters.sensor_table(values, sc)
    values['sensors.tc_b.surface'] = 'main_2'
    assert parameters.sensor_table(values, sc).node_of('tc_b') == 100


def test_a_sensor_table_file_in_either_parameter_form(sc, tmp_path):
    plain = tmp_path / 'plain.yaml'
    plain.write_text('sensors:\n  names: [tc1]\n  tc1: {surface: main_2, index: 3}\n')
    ros = tmp_path / 'ros.yaml'
    ros.write_text('/**:\n  ros__parameters:\n    publish_rate_hz: 10.0\n    sensors:\n'
                   '      names: [tc1]\n      tc1: {surface: main_2, index: 3}\n')
    assert load_sensor_table(plain, sc).node_of('tc1') == load_sensor_table(
        ros, sc).node_of('tc1') == 103
    broken = tmp_path / 'broken.yaml'
    broken.write_text('sensors:\n  names: [tc1, tc1]\n')
    with pytest.raises(ValueError, match=r'broken.yaml: .*tc1 is listed twice'):
        load_sensor_table(broken, sc)
    with pytest.raises(ValueError, match='no "sensors" key'):
        other = tmp_path / 'other.yaml'
        other.write_text('foo: 1\n')
        load_sensor_table(other, sc)
