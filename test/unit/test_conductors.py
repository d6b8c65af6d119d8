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

"""Conductors between surfaces and internal dissipation: schema, links, closed forms."""
import copy

from helpers import default_data, synthetic_view_factors
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from thermal_piml_ros.common.constants import SIGMA
from thermal_piml_ros.geometry.mesh import conductor_links, node_mesh
from thermal_piml_ros.geometry.mesh import radiating_areas
from thermal_piml_ros.geometry.spacecraft import SpacecraftError
from thermal_piml_ros.geometry.spacecraft_parser import parse_spacecraft
from thermal_piml_ros.physics import explicit_solver
from thermal_piml_ros.physics.conduction import LinkedStencil
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.network import build_network, conduction_matrix
from thermal_piml_ros.physics.physical_bounds import physical_bounds
from thermal_piml_ros.training.reference_solver import build_model


def two_plates(conductors, dissipation=None, *, dense=4, conductivity=2000.0, dt=0.05,
               horizon=50.0, gap=0.0, emissivity=0.0):
    """
    Build two 0.4 x 0.4 m plates, side by side along x (sharing an edge when gap = 0).

    eps = 0 unless given.
    """
    data = {
        'name': 'two_plates',
        'materials': {'m': {'emissivity': emissivity, 'absorptivity': 0.5, 'specific_heat': 900.0,
                            'conductivity': conductivity, 'density': 2700.0,
                            'thickness': 0.002}},
        'surfaces': [{'name': 'a', 'type': 'rectangle', 'material': 'm', 'origin': [0, 0, 0],
                      'u': [0.4, 0, 0], 'v': [0, 0.4, 0]},
                     {'name': 'b', 'type': 'rectangle', 'material': 'm',
                      'origin': [0.4 + gap, 0, 0], 'u': [0.4, 0, 0], 'v': [0, 0.4, 0]}],
        'node_limits': {'dense': dense, 'min': 2, 'max': dense, 'kappa_lower': 1,
                        'kappa_upper': 100},
        'solver': {'dt': dt, 'horizon': horizon, 'sink_temperature': 2.7},
        'conductors': conductors,
    }
    if dissipation is not None:
        data['dissipation'] = dissipation
    return parse_spacecraft(data)


def no_radiation(sc):
    return np.zeros((sc.n_dense, sc.n_dense)), np.ones(sc.n_dense)


def capacities(sc, nod):
    mesh = node_mesh(sc, nod)
    m = list(sc.materials.values())[0]
    return m.density * m.specific_heat * m.thickness * mesh.areas


def split_start(sc, T_a=300.0, T_b=260.0):
    n_a = sc.surfaces[0].node_count(sc.node_limits.dense)
    return np.concatenate([np.full(n_a, T_a), np.full(sc.n_dense - n_a, T_b)])


# ----------------------------------------------------------------------------- default unchanged

def test_default_spacecraft_declares_no_conductors_and_keeps_its_operator(sc):
    assert sc.conductors == () and sc.dissipation == {}
    data = default_data()
    with_empty = parse_spacecraft({**data, 'conductors': [], 'dissipation': {}})
    vf = synthetic_view_factors(sc)
    a = build_network(sc, sc.dense_nodalization, vf).op
    b = build_network(with_empty, sc.dense_nodalization, vf).op
    assert not isinstance(a.cond, LinkedStencil)
    assert type(a.cond) is type(b.cond)
    for x, y in zip((a.inv_c, a.rad_diag, a.rad, a.source, a.cond.g),
                    (b.inv_c, b.rad_diag, b.rad, b.source, b.cond.g)):
        assert np.array_equal(np.asarray(x), np.asarray(y))


def test_zero_valued_conductor_and_dissipation_change_no_prediction_bit(sc):
    """The link and dissipation paths add exact zeros: predictions are bit-identical."""
    data = default_data()
    zero = parse_spacecraft({**data, 'dissipation': {'optical_bench': 0.0}, 'conductors': [
        {'name': 'j', 'type': 'contact', 'surfaces': ['main_1', 'optical_bench'],
         'conductance': 0.0}]})
    vf = synthetic_view_factors(sc)
    rng = np.random.default_rng(0)
    T0 = 280.0 + 20.0 * rng.random(sc.n_dense)
    Q = rng.random(sc.n_dense)
    for nod, layout in ((sc.dense_nodalization, 'fixed'), (sc.uniform_nodalization(3), 'fixed'),
                        ((4, 5, 3, 3, 2, 6, 2, 2, 3, 2, 2), 'padded')):
        base = PhysicsSolver(sc, view_factors=vf).solve(T0, Q, nod, 5.0, layout=layout)
        with_zero = PhysicsSolver(zero, view_factors=vf).solve(T0, Q, nod, 5.0, layout=layout)
        assert np.array_equal(base, with_zero)


# ----------------------------------------------------------------------------- schema

def _with(change):
    data = default_data()
    data.update(copy.deepcopy(change))
    return data


@pytest.mark.parametrize('change, key', [
    ({'conductors': {'a': 1}}, 'conductors: must be a list'),
    ({'conductors': [{'name': 'x', 'type': 'glue', 'surfaces': ['main_1', 'main_2'],
                      'conductance': 1}]}, 'conductors[0] (x).type'),
    ({'conductors': [{'name': 'x', 'type': 'contact', 'surfaces': ['main_1', 'nope'],
                      'conductance': 1}]}, 'conductors[0] (x).surfaces[1]'),
    ({'conductors': [{'name': 'x', 'type': 'contact', 'surfaces': ['main_1', 'main_2'],
                      'conductance': 1}]}, 'conductors[0] (x): surfaces main_1 and main_2 share'),
    ({'conductors': [{'name': 'x', 'type': 'surface', 'surfaces': ['main_1', 'main_2'],
                      'conductance': -1}]}, 'conductors[0] (x).conductance: must be >= 0'),
    ({'conductors': [{'name': 'x', 'type': 'surface', 'surfaces': ['main_1', 'main_2'],
                      'conductance': 'big'}]}, 'conductors[0] (x).conductance: must be a number'),
    ({'conductors': [{'name': 'x', 'type': 'node', 'nodes': [['main_1', 100], ['main_2', 0]],
                      'conductance': 1}]}, 'conductors[0] (x).nodes[0]: index 100'),
    ({'conductors': [{'name': 'x', 'type': 'surface', 'surfaces': ['main_1', 'main_2'],
                      'conductance': 1, 'colour': 3}]}, 'conductors[0] (x).colour: unknown key'),
    ({'conductors': [{'name': 'x', 'type': 'surface', 'surfaces': ['main_1', 'main_2'],
                      'conductance': 1}] * 2}, 'conductors[1].name: duplicate'),
    ({'dissipation': {'main_9': 3.0}}, 'dissipation.main_9: unknown surface'),
    ({'dissipation': {'main_1': -3.0}}, 'dissipation.main_1: must be >= 0'),
])
def test_bad_conductor_or_dissipation_is_one_line_naming_the_key(change, key):
    with pytest.raises(SpacecraftError) as err:
        parse_spacecraft(_with(change))
    assert key in str(err.value) and '\n' not in str(err.value)


# ----------------------------------------------------------------------------- links

def test_contact_lies_on_the_shared_edge_nodes_in_series_with_both_half_cells():
    h, kt = 30.0, 2000.0 * 0.002
    sc = two_plates([{'name': 'j', 'type': 'contact', 'surfaces': ['a', 'b'],
                      'conductance': h}], dense=8)
    totals = []
    for n in range(2, 9):
        links = conductor_links(sc, (n, n))
        assert links.geom.sum() == pytest.approx(0.4)           # contact length, m
        i_local, j_local = links.i, links.j - n * n
        assert set(i_local // n) == {n - 1}                      # a's edge at u = 1
        assert set(j_local // n) == {0}                          # b's edge at u = 0
        assert sorted(i_local % n) == list(range(n))             # every cell along the edge
        half = 0.4 / n / 2                                       # cell centre to the edge
        assert np.allclose(links.half_i, half) and np.allclose(links.half_j, half)
        K = conduction_matrix(sc, (n, n))
        totals.append(-K[:n * n, n * n:].sum())
        assert totals[-1] == pytest.approx(0.4 / (1 / h + 2 * half / kt))
    assert np.all(np.diff(totals) > 0) and totals[-1] < h * 0.4    # refining tends to h L


def test_contact_between_cylinder_end_and_face_finds_the_footprint(sc):
    data = default_data()
    data['conductors'] = [{'name': 'foot', 'type': 'contact',
                           'surfaces': ['optical_bench', 'protrusion'], 'conductance': 10.0}]
    s2 = parse_spacecraft(data)
    links = conductor_links(s2)
    off = s2.offsets(s2.dense_nodalization)
    p = s2.surface_index('protrusion')
    b = s2.surface_index('optical_bench')
    assert set(links.i) == {off[p]}                 # the base node of the protrusion
    assert set(links.j) <= set(range(off[b], off[b + 1]))
    assert links.geom.sum() == pytest.approx(2 * np.pi * 0.1)
    assert np.allclose(links.half_i, 0.4 / 10 / 2)      # half a protrusion cell along its axis
    assert np.allclose(links.half_j, 0.0)               # the foot stands inside the bench


def test_nearby_edge_within_max_gap_counts_and_a_wider_gap_is_refused():
    c = [{'name': 'j', 'type': 'contact', 'surfaces': ['a', 'b'], 'conductance': 5.0,
          'max_gap': 0.02}]
    assert conductor_links(two_plates(c, gap=0.01)).geom.sum() == pytest.approx(0.4)
    with pytest.raises(SpacecraftError, match='share no edge'):
        two_plates(c, gap=0.05)


# ----------------------------------------------------------------------------- closed forms

def test_two_plates_joined_by_a_conductor_relax_with_the_analytic_time_constant():
    G = 2.0                                            # W/K
    sc = two_plates([{'name': 's', 'type': 'surface', 'surfaces': ['a', 'b'],
                      'conductance': G}], horizon=200.0)
    ps = PhysicsSolver(sc, view_factors=no_radiation(sc), rad_dtype=np.float64)
    C = capacities(sc, sc.dense_nodalization)
    n_a = 16
    Ca, Cb = C[:n_a].sum(), C[n_a:].sum()
    tau = Ca * Cb / (G * (Ca + Cb))
    T0 = split_start(sc)
    for t in (50.0, 200.0):
        T = ps.solve(T0, np.zeros(sc.n_dense), sc.dense_nodalization, t, layout='fixed')
        dT = T[:n_a].mean() - T[n_a:].mean()
        steps = round(t / sc.solver.dt)
        assert dT == pytest.approx(40.0 * (1 - sc.solver.dt / tau) ** steps, rel=1e-9)
        assert dT == pytest.approx(40.0 * np.exp(-t / tau), rel=2e-3)
        assert np.ptp(T[:n_a]) < 1e-9 and np.ptp(T[n_a:]) < 1e-9   # plates stay uniform
        assert (C * T).sum() == pytest.approx((C * T0).sum(), rel=1e-13)


def test_contact_conducts_through_the_edge_and_relaxes_between_the_lumped_bounds():
    h, kt = 20.0, 1e4 * 0.002
    sc = two_plates([{'name': 'j', 'type': 'contact', 'surfaces': ['a', 'b'],
                      'conductance': h}], dense=6, conductivity=1e4, dt=0.01, horizon=60.0)
    ps = PhysicsSolver(sc, view_factors=no_radiation(sc), rad_dtype=np.float64)
    C = capacities(sc, sc.dense_nodalization)
    n_a = 36
    Ca, Cb = C[:n_a].sum(), C[n_a:].sum()
    T0, Q = split_start(sc), np.zeros(sc.n_dense)
    # first step from uniform plates: the contact in series with both edge half cells
    T = ps.solve(T0, Q, sc.dense_nodalization, sc.solver.dt, layout='fixed')
    g = 0.4 / (1 / h + 2 * (0.4 / 6 / 2) / kt)
    assert (C[:n_a] * (T[:n_a] - 300.0)).sum() == pytest.approx(
        -g * 40.0 * sc.solver.dt, rel=1e-10)
    # later: slower than the lumped h L alone, faster than h L in series with both
    # plates' in-plane resistance from centre to edge (1 / (2 k t) each)
    T = ps.solve(T0, Q, sc.dense_nodalization, 60.0, layout='fixed')
    dT = T[:n_a].mean() - T[n_a:].mean()
    red = Ca * Cb / (Ca + Cb)
    fast = 40.0 * np.exp(-60.0 * h * 0.4 / red)
    slow = 40.0 * np.exp(-60.0 / ((1.0 / (h * 0.4) + 1.0 / kt) * red))
    assert fast < dT < slow


def test_dissipation_heats_its_surface_at_power_over_capacity_on_every_nodalization():
    P = 12.0
    sc = two_plates([{'name': 'n', 'type': 'node', 'nodes': [['a', 0], ['b', 15]],
                      'conductance': 0.0}], {'b': P}, horizon=100.0)
    ps = PhysicsSolver(sc, view_factors=no_radiation(sc), rad_dtype=np.float64)
    Cb = capacities(sc, sc.dense_nodalization)[16:].sum()
    T0 = np.full(sc.n_dense, 250.0)
    for nod, layout in (((4, 4), 'fixed'), ((2, 3), 'fixed'), ((3, 2), 'padded')):
        T = ps.solve(T0, np.zeros(sc.n_dense), nod, 100.0, layout=layout)
        assert T[16:] == pytest.approx(250.0 + P * 100.0 / Cb, abs=1e-9)
        assert T[:16] == pytest.approx(250.0, abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.0, 50.0), min_size=3, max_size=3), st.floats(0.0, 20.0),
       st.integers(2, 4), st.integers(2, 4), st.integers(0, 2**31 - 1))
def test_conductors_conserve_energy_and_dissipation_adds_exactly_its_power(values, P, na, nb,
                                                                           seed):
    sc = two_plates([
        {'name': 'j', 'type': 'contact', 'surfaces': ['a', 'b'], 'conductance': values[0]},
        {'name': 's', 'type': 'surface', 'surfaces': ['b', 'a'], 'conductance': values[1]},
        {'name': 'n', 'type': 'node', 'nodes': [['a', 5], ['b', 10]], 'conductance': values[2]},
    ], {'a': P})
    nod = (na, nb)
    net = build_network(sc, nod, no_radiation(sc), rad_dtype=np.float64)
    T = 200.0 + 100.0 * np.random.default_rng(seed).random(net.n_nodes)
    power = np.asarray(net.op.cond.power(net.to_internal(T))) + np.asarray(net.op.source)
    # conduction moves energy between nodes; only the dissipation (and the 2.7 K sink,
    # zero here without radiation) adds any
    assert power.sum() == pytest.approx(P, abs=1e-9 * (1 + np.abs(power).sum()))
    K = conduction_matrix(sc, nod)
    assert np.allclose(net.to_external(np.asarray(net.op.cond.power(net.to_internal(T)))),
                       -K @ T, atol=1e-9)


def test_reference_solver_carries_the_conductors_and_the_dissipation():
    G, P = 3.0, 7.0
    sc = two_plates([{'name': 's', 'type': 'surface', 'surfaces': ['a', 'b'],
                      'conductance': G}], {'a': P})
    model = build_model(sc, no_radiation(sc), refine=2)
    T = model.to_fine(split_start(sc))
    dTdt = model.rhs(T, np.zeros(sc.n_dense))
    heat = model.capacity * dTdt
    fine_a = model.parent < 16
    Ca = model.capacity[fine_a].sum()
    assert heat.sum() == pytest.approx(P)                       # conductors conserve energy
    assert heat[fine_a].sum() == pytest.approx(P - G * 40.0)    # a: P in, G dT out
    assert dTdt[fine_a].mean() == pytest.approx((P - G * 40.0) / Ca)


def test_a_dissipating_surface_raises_the_hot_bound_above_its_own_equilibrium():
    """
    At the stated hot bound, a dissipating plate loses heat in the solver's own power balance.

    The plate is under the largest environment load the bound allows (one-sided full sun +
    albedo + Earth IR per radiating area); at the bound without dissipation it would still
    heat.
    """
    P, eps = 400.0, 0.5
    plain = two_plates([], None, emissivity=eps)
    hot = two_plates([], {'a': P}, emissivity=eps)
    zero = two_plates([], {'a': 0.0}, emissivity=eps)
    b_plain, b_hot = physical_bounds(plain), physical_bounds(hot)
    assert physical_bounds(zero).hot_equilibrium_k == b_plain.hot_equilibrium_k
    assert np.array_equal(physical_bounds(zero).max_loads_w, b_plain.max_loads_w)
    nod = hot.dense_nodalization
    net = build_network(hot, nod, no_radiation(hot), rad_dtype=np.float64)
    env, m = hot.environment, hot.materials['m']
    q_env = m.absorptivity * env.solar_constant * (1 + env.albedo) + eps * env.earth_ir
    Q = net.to_internal(q_env * radiating_areas(hot, nod))
    a = net.to_internal(np.arange(hot.n_dense) < 16) > 0

    def net_power(T_k):
        T = np.full(net.n_pad, T_k)
        return np.asarray(explicit_solver.power(net.op, T, Q))[a]
    assert (net_power(b_plain.hot_equilibrium_k) > 0).all()     # the old bound is exceeded
    assert (net_power(b_hot.hot_equilibrium_k) <= 1e-9 * P).all()
    assert b_hot.max_k == 2.0 * b_hot.hot_equilibrium_k
    # a node's load bound leaves room for its share of the dissipation
    share = np.where(np.arange(hot.n_dense) < 16, P / 16, 0.0)
    radiated = eps * SIGMA * radiating_areas(hot, nod) * b_hot.max_k ** 4
    assert b_hot.max_loads_w + share == pytest.approx(radiated, rel=1e-12)
    assert (b_hot.max_loads_w > 0).all()
