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

"""Physics core against closed forms, flux conservation, gradients and compile counts."""
import itertools

from helpers import modified_default, plate_spacecraft, rod_spacecraft, synthetic_view_factors
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from thermal_piml_ros.common.constants import SIGMA
from thermal_piml_ros.geometry.mesh import radiating_areas
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.network import (build_network, conduction_matrix, material_table,
                                              MaterialTable)
from thermal_piml_ros.physics.resampling import (coarse_view_factors, load_downsampler,
                                                 temperature_downsampler, upsampler)
from thermal_piml_ros.radiation.gebhart import gebhart_conductances, net_radiation


def isolated(sc):
    return np.zeros((sc.n_dense, sc.n_dense)), np.ones(sc.n_dense)


def test_isolated_plate_radiative_equilibrium_matches_closed_form():
    sc = plate_spacecraft(emissivity=0.8, horizon=400.0)
    ps = PhysicsSolver(sc, view_factors=isolated(sc), rad_dtype=np.float64)
    q = 300.0                                   # absorbed W/m^2 of radiating area
    A = radiating_areas(sc, sc.dense_nodalization)
    T = ps.solve(np.full(sc.n_dense, 200.0), q * A, sc.dense_nodalization, layout='fixed')
    expected = (q / (0.8 * SIGMA) + 2.7 ** 4) ** 0.25
    assert np.max(np.abs(T - expected)) < 0.1


def test_zero_emissivity_plate_warms_by_absorbed_energy_over_capacity():
    sc = plate_spacecraft(emissivity=0.0, dense=6, horizon=50.0)
    ps = PhysicsSolver(sc, view_factors=isolated(sc), rad_dtype=np.float64)
    rng = np.random.default_rng(3)
    Q = rng.random(sc.n_dense) * 2.0
    T0 = 280.0 + 10.0 * rng.random(sc.n_dense)
    T = ps.solve(T0, Q, sc.dense_nodalization, layout='fixed')
    mat = sc.materials['m']
    C = mat.density * mat.specific_heat * mat.thickness * sc.surfaces[0].area
    rise = T.mean() - T0.mean()                 # equal node capacities
    expected = Q.sum() * sc.solver.horizon / C
    assert abs(rise - expected) <= 1e-9 * abs(expected)


@pytest.mark.parametrize('make', [lambda: plate_spacecraft(emissivity=0.0, dense=8,
                                                           conductivity=200.0, density=2000.0,
                                                           specific_heat=900.0, thickness=0.005),
                                  lambda: rod_spacecraft(dense=10, conductivity=50.0)])
def test_conduction_transient_matches_matrix_exponential(make):
    sc = make()
    nod = sc.dense_nodalization
    ps = PhysicsSolver(sc, view_factors=isolated(sc), rad_dtype=np.float64)
    x = np.linspace(0.0, 1.0, sc.n_dense)
    T0 = 300.0 + 40.0 * np.sin(3.0 * x) + 20.0 * (x > 0.5)
    T = ps.solve(T0, np.zeros(sc.n_dense), nod, layout='fixed')
    K = conduction_matrix(sc, nod)
    mat = next(iter(sc.materials.values()))
    s = sc.surfaces[0]
    C = mat.density * mat.specific_heat * mat.thickness * s.area / sc.n_dense
    exact = scipy.linalg.expm(-K / C * sc.solver.horizon) @ T0
    assert np.max(np.abs(T0 - exact)) > 1.0             # the transient is not trivial
    assert np.max(np.abs(T - exact)) < 0.05


def test_radiative_exchange_equal_and_opposite(sc):
    F, Fs = synthetic_view_factors(sc)
    A = radiating_areas(sc, sc.dense_nodalization)
    eps = np.random.default_rng(0).uniform(0.0, 1.0, sc.n_dense)
    R, Rs = gebhart_conductances(F, Fs, A, eps)
    assert np.allclose(R, R.T, rtol=0, atol=1e-15)
    T = np.random.default_rng(1).uniform(150, 400, sc.n_dense)
    i, j = 10, 700
    q_ij = SIGMA * R[i, j] * (T[j] ** 4 - T[i] ** 4)    # power from j into i
    q_ji = SIGMA * R[j, i] * (T[i] ** 4 - T[j] ** 4)
    assert R[i, j] > 0 and q_ij == -q_ji
    # With no path to space, the total exchanged power is zero.
    net = net_radiation(T, R, np.zeros_like(Rs), 2.7)
    assert abs(net.sum()) < 1e-9 * np.abs(net).sum()


def test_gebhart_rows_conserve_emitted_energy(sc):
    F, Fs = synthetic_view_factors(sc, seed=4)
    A = radiating_areas(sc, sc.dense_nodalization)
    eps = np.full(sc.n_dense, 0.6)
    n = len(A)
    B = np.linalg.solve(np.eye(n) - F * (1 - eps)[None], F * eps[None])
    Bs = np.linalg.solve(np.eye(n) - F * (1 - eps)[None], Fs)
    assert np.allclose(B.sum(axis=1) + Bs, 1.0, atol=1e-12)


def test_load_downsampling_preserves_surface_totals_at_every_nodalization(sc):
    rng = np.random.default_rng(7)
    Q = rng.random(sc.n_dense) * 5.0
    dense_totals = np.array([Q[sl].sum() for sl in sc.dense_slices()])
    lo, hi = sc.node_limits.min, sc.node_limits.max
    for n in range(lo, hi + 1):
        for nod in (sc.uniform_nodalization(n),
                    tuple(int(x) for x in rng.integers(lo, hi + 1, len(sc.surfaces)))):
            Qc = load_downsampler(sc, nod) @ Q
            off = sc.offsets(nod)
            totals = np.array([Qc[off[s]:off[s + 1]].sum() for s in range(len(sc.surfaces))])
            np.testing.assert_allclose(totals, dense_totals, rtol=1e-13, atol=0)


def test_coarse_view_factors_keep_the_blocked_fraction(sc):
    """Blocked rays (neither a node nor space) stay blocked on every nodalization."""
    F_d, Fs_full = synthetic_view_factors(sc, seed=2)
    rng = np.random.default_rng(5)
    blocked_d = rng.uniform(0.0, 0.3, sc.n_dense) * Fs_full     # a share of the free rows
    bench = sc.dense_slices()[sc.surface_index('optical_bench')]
    blocked_d[bench] = 0.0
    blocked_d[bench.start:bench.start + 4] = 0.8 * Fs_full[bench.start:bench.start + 4]
    Fs_d = Fs_full - blocked_d
    A_d = radiating_areas(sc, sc.dense_nodalization)
    lo, hi = sc.node_limits.min, sc.node_limits.max
    for nod in (sc.uniform_nodalization(lo), sc.uniform_nodalization(hi - 1),
                tuple(int(x) for x in rng.integers(lo, hi + 1, len(sc.surfaces)))):
        F, Fs = coarse_view_factors(sc, nod, F_d, Fs_d)
        A = radiating_areas(sc, nod)
        blocked = 1.0 - F.sum(axis=1) - Fs
        assert F.min() >= 0.0 and Fs.min() >= 0.0 and blocked.min() >= -1e-12
        np.testing.assert_allclose(A[:, None] * F, (A[:, None] * F).T, atol=1e-15)
        # the blocked exchange area A b is conserved (no row here leaves too little room)
        np.testing.assert_allclose((A * blocked).sum(), (A_d * blocked_d).sum(), rtol=1e-9)
    # a surface at its dense count keeps each dense node's own space view factor
    nod = list(sc.uniform_nodalization(lo))
    nod[sc.surface_index('optical_bench')] = sc.node_limits.dense
    off = sc.offsets(tuple(nod))
    s = sc.surface_index('optical_bench')
    _, Fs = coarse_view_factors(sc, tuple(nod), F_d, Fs_d)
    bench_fs = Fs[off[s]:off[s + 1]]
    assert bench_fs[:4].max() < 0.5 * Fs_full[bench.start:bench.start + 4].min()
    np.testing.assert_allclose(bench_fs[4:], Fs_d[bench][4:], atol=0.05)


def test_resampling_is_identity_at_dense(sc):
    nod = sc.dense_nodalization
    for M in (load_downsampler(sc, nod), temperature_downsampler(sc, nod), upsampler(sc, nod)):
        np.testing.assert_allclose(M, np.eye(sc.n_dense), atol=1e-12)


def test_spline_upsampling_reproduces_smooth_fields(sc):
    nod = sc.uniform_nodalization(6)
    from thermal_piml_ros.geometry.mesh import node_mesh
    for nodes in (node_mesh(sc, nod), node_mesh(sc)):
        assert nodes.n_nodes > 0
    dense_pos = node_mesh(sc).positions
    coarse_pos = node_mesh(sc, nod).positions
    field = lambda p: 250 + 10 * p[:, 0] + 5 * p[:, 1] ** 2 - 3 * p[:, 2] ** 3  # noqa: E731
    up = upsampler(sc, nod) @ field(coarse_pos)
    np.testing.assert_allclose(up, field(dense_pos), atol=1e-9)   # cubic: exact


def test_coarse_path_at_dense_equals_hf(sc):
    ps = PhysicsSolver(sc, view_factors=synthetic_view_factors(sc))
    rng = np.random.default_rng(5)
    T0 = 250.0 + 60.0 * rng.random(sc.n_dense)
    Q = 3.0 * rng.random(sc.n_dense)
    hf = ps.solve(T0, Q, sc.dense_nodalization, layout='fixed')
    coarse = ps.solve(T0, Q, sc.dense_nodalization, layout='padded')
    assert np.max(np.abs(hf - T0)) > 0.5
    assert np.max(np.abs(coarse - hf)) < 1e-6


def test_batch_solve_equals_single_solves(sc):
    ps = PhysicsSolver(sc, view_factors=synthetic_view_factors(sc))
    rng = np.random.default_rng(6)
    T0 = 250.0 + 60.0 * rng.random((3, sc.n_dense))
    Q = 3.0 * rng.random((3, sc.n_dense))
    nod = sc.uniform_nodalization(4)
    batch = ps.solve(T0, Q, nod)
    for k in range(3):
        np.testing.assert_allclose(batch[k], ps.solve(T0[k], Q[k], nod), atol=1e-9)


def _grad_setup(sc):
    nod = sc.uniform_nodalization(3)
    vf = synthetic_view_factors(sc)
    rng = np.random.default_rng(11)
    net0 = build_network(sc, nod, vf, rad_dtype=np.float64)
    N = net0.n_nodes
    T0 = jnp.asarray(net0.to_internal(260.0 + 50.0 * rng.random(N), 1.0))
    Q = jnp.asarray(net0.to_internal(5.0 * rng.random(N)))
    target = T0 + 1.0
    mats = material_table(sc)

    def loss(Q, conductivity):
        table = MaterialTable(*[jnp.asarray(x) for x in mats])._replace(conductivity=conductivity)
        net = build_network(sc, nod, vf, materials=table, rad_dtype=jnp.float64, xp=jnp)
        T = solver.rollout(net.op, T0, Q, 100)
        return jnp.mean((T - target) ** 2)
    return loss, Q, jnp.asarray(mats.conductivity)


def test_gradients_match_central_differences(sc):
    loss, Q, k = _grad_setup(sc)
    gQ, gk = jax.jit(jax.grad(loss, argnums=(0, 1)))(Q, k)
    rng = np.random.default_rng(2)
    for idx in rng.choice(Q.shape[0], 4, replace=False):
        h = 1e-3
        e = jnp.zeros_like(Q).at[idx].set(h)
        fd = (loss(Q + e, k) - loss(Q - e, k)) / (2 * h)
        assert abs(fd - gQ[idx]) <= 1e-4 * abs(fd) + 1e-12, (idx, fd, gQ[idx])
    m = 0                                           # the 'main' material
    h = 1e-3 * k[m]
    e = jnp.zeros_like(k).at[m].set(h)
    fd = (loss(Q, k + e) - loss(Q, k - e)) / (2 * h)
    assert abs(gk[m]) > 0
    assert abs(fd - gk[m]) <= 1e-4 * abs(fd), (fd, gk[m])


def test_variable_nodalizations_do_not_recompile_per_call(sc):
    ps = PhysicsSolver(sc, view_factors=synthetic_view_factors(sc))
    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda name, *a, **k: compiles.append(name)
        if name == '/jax/core/compile/backend_compile_duration' else None)
    rng = np.random.default_rng(9)
    lo, hi = sc.node_limits.min, sc.node_limits.max
    T0 = np.full(sc.n_dense, 290.0)
    Q = np.ones(sc.n_dense)
    ps.warm_up(padded=[sc.uniform_nodalization(2)])     # documented warm-up
    compiles.clear()
    for _ in range(50):
        nod = tuple(int(x) for x in rng.integers(lo, hi + 1, len(sc.surfaces)))
        T = ps.solve(T0, Q, nod)
        assert np.all(np.isfinite(T))
    assert len(compiles) <= 12, len(compiles)


def test_unstable_time_step_is_refused():
    from thermal_piml_ros.geometry.spacecraft import SpacecraftError
    sc = modified_default(solver={'dt': 50.0, 'horizon': 500.0})
    ps = PhysicsSolver(sc, view_factors=synthetic_view_factors(sc))
    with pytest.raises(SpacecraftError, match='solver.dt'):
        ps.solve(np.full(sc.n_dense, 290.0), np.zeros(sc.n_dense), sc.dense_nodalization)


def test_every_uniform_nodalization_gives_positive_temperatures(sc):
    ps = PhysicsSolver(sc, view_factors=synthetic_view_factors(sc))
    T0 = np.full(sc.n_dense, 290.0)
    Q = np.ones(sc.n_dense)
    for n, layout in itertools.product(range(2, 11), ('padded',)):
        T = ps.solve(T0, Q, sc.uniform_nodalization(n), layout=layout)
        assert np.all(T > 0)
