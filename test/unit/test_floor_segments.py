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

"""The physics floor's segments: heat-balance correction and the one-call XLA path."""
from helpers import floor_segment_reference, plate_spacecraft
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.coarse_correction import (coarse_state, dense_cell_rates,
                                                        heat_balance_correction)
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.fine_structure import (dense_decay_operator, fine_part,
                                                     quasi_steady)
from thermal_piml_ros.physics.floor_segments import solve_floor_segments
from thermal_piml_ros.physics.resampling import load_downsampler, upsampler

DENSE = 6
COARSE = (3,)


@pytest.fixture(scope='module')
def plate():
    """Return a radiating plate that sees only space: conduction and emission."""
    sc = plate_spacecraft(dense=DENSE, size=(0.5, 0.5), conductivity=20.0)
    n = sc.n_dense
    return PhysicsSolver(sc, view_factors=(np.zeros((n, n)), np.ones(n)))


def uneven_load(sc, peak=3.0):
    """Return a load peaked near one corner: a fine structure the 3 x 3 cells cannot hold."""
    ij = np.stack(np.meshgrid(np.arange(DENSE), np.arange(DENSE), indexing='ij'), -1)
    return 0.5 + peak * np.exp(-np.sum((ij.reshape(-1, 2) - [0.5, 4.5]) ** 2, axis=1) / 2.0)


def start(physics, T):
    """(network, x, F, U x) of the floor at COARSE from dense T."""
    sc = physics.sc
    net = physics.network(COARSE, 'fixed')
    F = fine_part(sc, COARSE, T)
    return net, net.to_internal(coarse_state(sc, COARSE, T), 1.0), F, T - F


def test_the_corrected_coarse_network_starts_at_the_dense_models_cell_rates(plate):
    """One explicit step of LF's network plus tau moves x by dt x the dense cell rates."""
    sc = plate.sc
    T = 280.0 + 20.0 * np.random.default_rng(0).random(sc.n_dense)
    Q = uneven_load(sc)
    net, x, F, Uc = start(plate, T)
    p = dense_decay_operator(plate).power(T, Q)
    tau = heat_balance_correction(plate, net, x, p, Q)
    q = net.to_internal(load_downsampler(sc, COARSE) @ Q) + tau
    x1 = np.asarray(solver.rollout_jit(net.op, x, q, 1))
    want = sc.solver.dt * net.to_internal(dense_cell_rates(plate, COARSE, p))
    np.testing.assert_allclose(x1 - x, want, rtol=1e-9, atol=1e-12)
    # and without it LF's own rates differ: the correction does something
    x_lf = np.asarray(solver.rollout_jit(net.op, x, q - tau, 1))
    assert np.max(np.abs((x_lf - x) - want)) > 1e-3 * np.max(np.abs(want))


def test_a_dense_steady_state_stays_put_on_the_floor_and_not_on_lf(plate):
    """At a steady state of the dense model the floor stays there; LF's cells drift off."""
    sc = plate.sc
    Q = uneven_load(sc)
    T = np.full(sc.n_dense, 300.0)
    for _ in range(6):          # to the steady state (the plate's time constants: minutes)
        T = plate.solve(T, Q, sc.dense_nodalization, horizon_s=5000.0, layout='fixed')
    T_next = plate.solve(T, Q, sc.dense_nodalization, horizon_s=50.0, layout='fixed')
    assert np.max(np.abs(T_next - T)) < 1e-9                 # steady
    net, x, F, Uc = start(plate, T)
    floor = solve_floor_segments(plate, net, x, F, Uc, Q[None], [[500] * 4])[0][0][-1]
    lf = plate.solve(T, Q, COARSE, horizon_s=200.0, layout='fixed')
    drift_floor, drift_lf = np.max(np.abs(floor - T)), np.max(np.abs(lf - T))
    assert drift_lf > 0.1                                    # LF's cells are not at rest
    assert drift_floor < 0.02 * drift_lf
    # what remains is the quasi-steady fine part's chord steps stopping after
    # QS_ITERATIONS: their fixed point is the dense model's fine part of T exactly
    errors = [np.max(np.abs(quasi_steady(plate, COARSE, Uc, Q, n) - F)) for n in (1, 3, 60)]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-6


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), peak=st.floats(0.0, 10.0),
       pieces=st.lists(st.integers(0, 300), min_size=1, max_size=3))
def test_the_xla_floor_segments_equal_the_numpy_functions_chained(plate, seed, peak, pieces):
    """solve_floor_segments = continued + heat_balance_correction + rollout, per segment."""
    sc = plate.sc
    rng = np.random.default_rng(seed)
    T = rng.uniform(200.0, 350.0, sc.n_dense)
    Q_seg = np.stack([uneven_load(sc, peak) * rng.uniform(0.5, 1.5) for _ in range(3)])
    pieces = list(pieces) if sum(pieces) else [1]
    net, x, F, Uc = start(plate, T)
    dense, xs, Fs, Ucs = solve_floor_segments(plate, net, x, F, Uc, Q_seg, [pieces] * 3)
    state = (x, F, Uc)
    for r in range(3):
        want, *state = floor_segment_reference(plate, net, *state, Q_seg[r], pieces)
        # float32 radiation and XLA's order of the sums: 1e-9 relative of the state
        np.testing.assert_allclose(dense[r], want, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(Fs[r], state[1], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(Ucs[r], state[2], rtol=1e-9, atol=1e-9)


def test_the_floor_segment_output_is_the_coarse_field_plus_the_fine_part(plate):
    """U x + F: no jump at the start (0 steps gives the start back), L F = 0 at the end."""
    sc = plate.sc
    T = 250.0 + 40.0 * np.random.default_rng(3).random(sc.n_dense)
    net, x, F, Uc = start(plate, T)
    dense, xs, Fs, Ucs = solve_floor_segments(plate, net, x, F, Uc, uneven_load(sc)[None],
                                              [[0, 200]])
    np.testing.assert_allclose(dense[0][0], T, rtol=0, atol=1e-9)
    U = upsampler(sc, COARSE)
    np.testing.assert_allclose(Ucs[0], U @ net.to_external(xs[0]), rtol=0, atol=1e-9)
    np.testing.assert_allclose(fine_part(sc, COARSE, dense[0][-1]), Fs[0], rtol=0, atol=1e-9)
