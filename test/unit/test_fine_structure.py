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

"""The fine structure a coarse mesh cannot hold and its decay rate (physics/fine_structure)."""
from helpers import no_radiation_physics, plate_spacecraft
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from thermal_piml_ros.physics import fine_structure as fs
from thermal_piml_ros.physics.embedded_model import PhysicsSolver

N_PLATE = 6
K_T = 50.0 * 0.001              # conductivity x thickness of plate_spacecraft's material, W/K
RHO_C_T = 100.0 * 100.0 * 0.001  # density x specific heat x thickness, J/m^2/K
SIDE = 0.5


@pytest.fixture(scope='module')
def plate():
    """Return a square plate without radiation: conduction only."""
    sc = plate_spacecraft(emissivity=0.0, dense=N_PLATE, size=(SIDE, SIDE))
    n = sc.n_dense
    return PhysicsSolver(sc, view_factors=(np.zeros((n, n)), np.ones(n)))


def cosine_mode(m: int, axis: int) -> np.ndarray:
    """cos(pi m (i + 1/2) / n) along one axis of the cell grid: an eigenvector of the stencil."""
    c = np.cos(np.pi * m * (np.arange(N_PLATE) + 0.5) / N_PLATE)
    grid = np.tile(c[:, None], (1, N_PLATE)) if axis == 0 else np.tile(c[None, :], (N_PLATE, 1))
    return grid.ravel()


def mode_rate(m: int) -> float:
    """Return the decay rate of mode m of the 5-point stencil (insulated edges), 1/s."""
    h = SIDE / N_PLATE
    g = K_T                              # k t x edge length / centre distance (square cells)
    return g * 2.0 * (1.0 - np.cos(np.pi * m / N_PLATE)) / (RHO_C_T * h * h)


@pytest.mark.parametrize('m', [1, 3, 5])
@pytest.mark.parametrize('axis', [0, 1])
def test_the_rate_of_a_conduction_mode_is_its_eigenvalue(plate, m, axis):
    op = fs.dense_decay_operator(plate)
    F = 5.0 * cosine_mode(m, axis)
    rate = fs.decay_rates(op, F, np.full(plate.n_dense, 300.0))
    assert rate[0] == pytest.approx(mode_rate(m), rel=1e-9)


def test_the_dense_model_decays_a_mode_at_that_rate(plate):
    """The HF solve of the mode (no loads, no radiation): explicit Euler's (1 - rate dt)^n."""
    sc = plate.sc
    m, amp, steps = 2, 5.0, 400
    T0 = 300.0 + amp * cosine_mode(m, 0)
    T = plate.solve(T0, np.zeros(sc.n_dense), sc.dense_nodalization,
                    horizon_s=steps * sc.solver.dt, layout='fixed')
    rate = fs.decay_rates(fs.dense_decay_operator(plate), T0 - 300.0, T0)[0]
    want = 300.0 + amp * (1.0 - rate * sc.solver.dt) ** steps * cosine_mode(m, 0)
    np.testing.assert_allclose(T, want, rtol=0, atol=1e-9)
    # and the exponential of fine_structure is that to first order in dt
    assert np.exp(-rate * steps * sc.solver.dt) == pytest.approx(
        (1.0 - rate * sc.solver.dt) ** steps, rel=5e-3)


def test_fine_structure_splits_the_state_and_relaxes_towards_the_quasi_steady_part(sc):
    physics = no_radiation_physics()
    nod = sc.uniform_nodalization(3)
    zero = np.zeros(sc.n_dense)
    assert fs.fine_structure(physics, nod, np.full(sc.n_dense, 321.0), zero) is None  # uniform
    T0 = np.random.default_rng(4).uniform(250.0, 330.0, sc.n_dense)
    Q = np.random.default_rng(6).uniform(0.0, 2.0, sc.n_dense)
    fine = fs.fine_structure(physics, nod, T0, Q)
    L, U = fs.temperature_downsampler(sc, nod), fs.upsampler(sc, nod)
    # the coarse solve (from L T0) sees neither the start's fine part nor the quasi-steady one
    np.testing.assert_allclose(L @ fine.F0, 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(L @ fine.G, 0.0, rtol=0, atol=1e-9)
    x = np.random.default_rng(5).uniform(250.0, 330.0, L.shape[0])
    np.testing.assert_allclose(fs.fine_part(sc, nod, U @ x), 0.0, rtol=0, atol=1e-9)  # U x: none
    np.testing.assert_allclose(fs.fine_part(sc, nod, T0 - fine.F0), 0.0, rtol=0, atol=1e-9)
    assert np.all(fine.rate > 0)          # conduction and the loss to space relax it
    at = fine.at([0.0, 50.0, 500.0, 1e6])
    np.testing.assert_allclose(at[0], fine.F0, rtol=0, atol=1e-12)
    gap = np.abs(at - fine.G)
    assert np.all(gap[1] <= gap[0]) and np.all(gap[2] <= gap[1])
    np.testing.assert_allclose(at[3], fine.G, rtol=0, atol=1e-9)
    assert fs.fine_structure(physics, sc.dense_nodalization, T0, Q) is None  # nothing unresolved


@pytest.mark.parametrize('count', [2, 3, 4])
def test_the_quasi_steady_part_is_the_dense_models_fine_part_once_transients_decayed(
        plate, count):
    """
    Closed form: conduction only under a constant uneven load.

    The dense state tends to a uniform drift plus a fixed profile, whose fine part the KKT
    system gives exactly.

    (K phi = q - C a, a uniform: the drift is an up-sampled field, so G = (I - P) phi.)
    """
    sc = plate.sc
    n = sc.n_dense
    nod = (count,)
    xy = np.stack(np.meshgrid(np.arange(N_PLATE), np.arange(N_PLATE), indexing='ij'), -1)
    Q = 0.2 + 0.5 * np.exp(-np.sum((xy.reshape(-1, 2) - [1.0, 4.0]) ** 2, axis=1))
    T0 = np.full(n, 300.0)
    T = plate.solve(T0, Q, sc.dense_nodalization, horizon_s=300.0, layout='fixed')
    F = fs.fine_part(sc, nod, T)
    assert np.max(np.abs(F)) > 1e-3           # a profile the coarse mesh cannot hold
    np.testing.assert_allclose(fs.quasi_steady(plate, nod, T - F, Q), F, rtol=0, atol=1e-8)
    # and a floor segment from there keeps it: relaxing from the fine part to itself
    fine = fs.fine_structure(plate, nod, T, Q)
    np.testing.assert_allclose(fine.at(50.0), F, rtol=0, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), scale=st.floats(1e-3, 1e3))
def test_rates_are_finite_non_negative_and_scale_free(sc, seed, scale):
    physics = no_radiation_physics()
    op = fs.dense_decay_operator(physics)
    rng = np.random.default_rng(seed)
    F = rng.normal(0.0, 1.0, sc.n_dense) * (rng.random(len(sc.surfaces)) < 0.7)[op.owner]
    T0 = rng.uniform(100.0, 400.0, sc.n_dense)
    rate = fs.decay_rates(op, F, T0)
    assert np.all(np.isfinite(rate)) and np.all(rate >= 0)
    np.testing.assert_allclose(fs.decay_rates(op, scale * F, T0), rate, rtol=1e-9, atol=0)
    # a surface without fine structure gets no rate (nothing to decay)
    none = np.bincount(op.owner, weights=F * F, minlength=op.n_surfaces) == 0
    assert np.all(rate[none] == 0)
