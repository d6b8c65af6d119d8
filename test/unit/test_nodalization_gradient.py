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
The gradient through the discrete nodalization (per-surface separable relaxation).

Constructed cases: the default spacecraft with structured initial fields and loads. The
derivative of the matching loss with respect to a surface's continuous node count, taken
half-way between two integers, must have the sign of the *true discrete difference*
L(k + 1) - L(k) obtained from two hard solves -- and, without cross-surface radiation
(exact separability), equal it.
"""
from helpers import synthetic_view_factors
import numpy as np
import pytest
from thermal_piml_ros.learning.losses import PimlLoss
from thermal_piml_ros.learning.nodalization_relaxation import bracket, RelaxedNodalization
from thermal_piml_ros.models.piml import round_nodes
from thermal_piml_ros.physics.batch_solver import BatchSolver
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
import torch

HORIZON = 5.0


def _case(sc, seed=0):
    """(T0, Q) with per-surface structure: a hot corner, a gradient and a shadowed strip."""
    from thermal_piml_ros.geometry.mesh import dense_mesh
    rng = np.random.default_rng(seed)
    pos = dense_mesh(sc).positions
    T0 = 285.0 + 15.0 * np.tanh(4.0 * (pos @ rng.normal(size=3))) + 4.0 * np.sin(9.0 * pos[:, 0])
    Q = 0.4 * (1.0 + np.tanh(6.0 * (pos @ rng.normal(size=3))))
    return T0[None], Q[None]


def _physics(sc, coupled: bool):
    n = sc.n_dense
    vf = synthetic_view_factors(sc) if coupled else (np.zeros((n, n)), np.ones(n))
    return PhysicsSolver(sc, view_factors=vf, rad_dtype=np.float64)


def test_bracket_gives_floor_and_fraction_and_round_nodes_rounds_half_up():
    n = torch.tensor([[2.0, 2.3, 9.99, 10.0, 5.5]], dtype=torch.float64, requires_grad=True)
    lo, w = bracket(n, 2, 10)
    assert lo.tolist() == [[2, 2, 9, 9, 5]]
    assert np.allclose(w.detach().numpy(), [[0.0, 0.3, 0.99, 1.0, 0.5]])
    w.sum().backward()
    assert np.all(n.grad.numpy() == 1.0)
    assert round_nodes(n, 2, 10).tolist() == [[2, 2, 10, 10, 6]]


def test_batch_solver_matches_physics_solve(sc):
    physics = _physics(sc, coupled=True)
    T0, Q = _case(sc)
    nods = [(2, 3, 4, 2, 2, 5, 3, 2, 7, 2, 10), (10,) * 11]
    plain = BatchSolver(physics, HORIZON, increment=False)
    out = plain.solve(np.repeat(T0, 2, 0), np.repeat(Q, 2, 0), nods)
    for k, nod in enumerate(nods):
        ref = physics.solve(T0[0], Q[0], nod, HORIZON, layout='padded')
        assert np.allclose(out[k], ref, atol=1e-9)
    inc = BatchSolver(physics, HORIZON, increment=True).solve(T0, Q, [(10,) * 11])
    assert np.allclose(inc[0], out[1], atol=1e-9)           # same at the dense mesh


def _grad_and_difference(sc, physics, base, s, k, increment):
    T0, Q = _case(sc)
    target = physics.solve(T0, Q, sc.dense_nodalization, HORIZON, layout='fixed')
    loss = PimlLoss(sc)
    relaxed = RelaxedNodalization(physics, HORIZON, increment=increment)
    nodes = torch.tensor([base], dtype=torch.float64)
    nodes[0, s] = k + 0.5
    nodes.requires_grad_()
    lm = loss.matching(relaxed(nodes, T0, Q), torch.from_numpy(target))
    lm.backward()
    hard = BatchSolver(physics, HORIZON, increment=increment)
    values = []
    for n in (k, k + 1):
        nod = list(base)
        nod[s] = n
        pred = hard.solve(T0, Q, [tuple(nod)])
        values.append(float(loss.matching(torch.from_numpy(pred), torch.from_numpy(target))))
    return float(nodes.grad[0, s]), values[1] - values[0]


CASES = [(s, k) for s in (0, 5, 6, 9) for k in (2, 4)]


@pytest.mark.parametrize('increment', [False, True])
def test_gradient_equals_discrete_difference_when_separable(sc, increment):
    """No cross-surface radiation: at the midpoint the gradient IS the discrete difference."""
    physics = _physics(sc, coupled=False)
    base = [3] * 11
    for s, k in CASES:
        g, diff = _grad_and_difference(sc, physics, base, s, k, increment)
        assert np.sign(g) == np.sign(diff), (s, k, g, diff)
        assert g == pytest.approx(diff, rel=1e-6, abs=1e-12), (s, k)


def test_gradient_sign_with_radiation_coupling(sc):
    """With cross-surface radiation the blend neglects the coupling: the sign still holds."""
    physics = _physics(sc, coupled=True)
    base = [2, 3, 4, 2, 3, 2, 3, 4, 5, 3, 2]
    checked = 0
    for s, k in CASES:
        g, diff = _grad_and_difference(sc, physics, base, s, k, increment=False)
        if abs(diff) < 1e-6:
            continue
        assert np.sign(g) == np.sign(diff), (s, k, g, diff)
        checked += 1
    assert checked >= 6
