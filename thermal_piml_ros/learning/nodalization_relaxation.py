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
The gradient through the discrete nodalization: a per-surface separable relaxation.

The problem. A node count is an integer; the solver's prediction is a step
function of it, and the paper reports "extremely shallow gradients" between
integer counts. The transfer network outputs continuous counts ``n`` (B, S),
so the training loss needs a derivative with respect to each ``n_s``.

The estimator (documented choice). For every sample, solve twice:

* at ``lo = floor(n)`` on every surface and
* at ``hi = lo + 1`` on every surface

(``lo`` is clipped to ``[min, max - 1]`` so that ``hi`` always exists and
``w`` stays in [0, 1]; at ``n = max`` the weight is 1), and blend per surface::

    pred_s(n) = (1 - w_s) pred_lo[s] + w_s pred_hi[s],    w_s = n_s - lo_s,

where ``pred[s]`` are the dense nodes of surface ``s``. Then

    d pred_s / d n_s = pred_hi[s] - pred_lo[s]

-- the *true discrete difference* of going from ``lo_s`` to ``lo_s + 1`` nodes,
not the derivative of an interpolation of the solver's internals. For the
(quadratic) matching loss of one surface the derivative at the midpoint
``w_s = 1/2`` equals the discrete loss difference ``L(lo + 1) - L(lo)`` exactly;
everywhere in [0, 1] it has the sign of that difference whenever the loss is
monotone between the two counts. Two solves per sample serve all S surfaces.

Assumption. Surfaces exchange heat only by radiation (no cross-surface
conduction, SPEC section 3), so the prediction of surface ``s`` depends on its
own count and only weakly -- through the radiation of its neighbours, which
their nodalization barely changes over the 50 s horizon -- on the others'. The
blend treats that weak dependence as zero (it solves the others at ``lo`` and
``hi`` too instead of at their own counts).

Limits. (1) Cross-surface radiative coupling is neglected in the derivative,
as above; it is not small for parts that touch (a gimbal and its solar array),
so :class:`RelaxedNodalization` can solve the ``hi`` state once per *coupling
group* (:func:`coupling_groups`; training uses 3 groups, 4 solves per sample),
which takes each surface's difference with its strong neighbours held at ``lo``.
(2) It is a first-difference estimator: it sees one integer step
either side, not a longer-range benefit (a surface that needs 6 nodes is
reached by following the steps). (3) The relaxed prediction between integers
is an interpolation, not a solver result; the network could, in principle,
learn a blend that is better than either integer -- so validation, inference
and evaluation always use the rounded, integer nodalization (:func:`round_nodes`).
(4) The solves themselves are forward-only: under this estimator the loss
depends on ``n`` only through the blend weights, so no reverse pass through the
500 explicit steps is needed. The blend runs in JAX behind
:mod:`.bridge` (a jitted ``jax.vjp``), which also carries the
gradient of the PIML-AS output shift.

Output form: :func:`dense_output` -- the paper's ``U T_c`` or (PIML default) the
increment form ``T0 + U (T_c - L T0)``, see docs/learning.md.
"""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from thermal_piml_ros.geometry.mesh import radiating_areas
from thermal_piml_ros.learning.bridge import JaxFunction
from thermal_piml_ros.models.piml import round_nodes
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.batch_solver import BatchSolver
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
import torch


def bracket(nodes: torch.Tensor, n_min: int, n_max: int):
    """(lo (B, S) int64 numpy, w (B, S) tensor in [0, 1], differentiable in ``nodes``)."""
    with torch.no_grad():
        hi_lo = max(n_min, n_max - 1)
        lo = torch.clamp(torch.floor(nodes), n_min, hi_lo)
    w = nodes - lo
    if n_max == n_min:
        w = w * 0.0
    return lo.to(torch.int64).numpy(), w


def _blend(w, shift, pred_lo, pred_hi, surface_of):
    """
    JAX: per-surface blend of two dense predictions plus a per-surface shift.

    w, shift: (B, S); pred_lo, pred_hi: (B, N_d) K; surface_of: (N_d,) int.
    """
    wd = w[:, surface_of]
    return pred_lo + wd * (pred_hi - pred_lo) + shift[:, surface_of]


relaxed_blend = JaxFunction(_blend, name='relaxed_blend')


def coupling_groups(physics: PhysicsSolver, n_groups: int) -> np.ndarray:
    """
    (S,) group of every surface such that strongly coupled surfaces are apart.

    Coupling of surfaces s, t: the radiative exchange area sum_{i in s, j in t} A_i F_ij of
    the dense mesh. Greedy local search for a maximum ``n_groups``-cut (deterministic).
    """
    sc = physics.sc
    S = len(sc.surfaces)
    if n_groups <= 1 or S <= 1:
        return np.zeros(S, int)
    F = np.asarray(physics.view_factors[0], float)
    A = radiating_areas(sc, sc.dense_nodalization)
    off = sc.dense_offsets
    onehot = np.zeros((sc.n_dense, S))
    onehot[np.arange(sc.n_dense), np.repeat(np.arange(S), np.diff(off))] = 1.0
    G = onehot.T @ (A[:, None] * F) @ onehot
    G = G + G.T
    np.fill_diagonal(G, 0.0)
    order = np.argsort(-G.sum(axis=1), kind='stable')
    group = np.zeros(S, int)
    group[order] = np.arange(S) % n_groups
    for _ in range(50):
        changed = False
        for s in order:
            cost = np.array([G[s, group == k].sum() - (G[s, s] if group[s] == k else 0.0)
                             for k in range(n_groups)])
            best = int(np.argmin(cost))
            if cost[best] < cost[group[s]] - 1e-15:
                group[s] = best
                changed = True
        if not changed:
            break
    return group


class RelaxedNodalization:
    """
    Relaxed (training) and rounded (inference) predictions at network-chosen counts.

    ``n_groups`` (default 1: the two-solve estimator of the module docstring): the
    surfaces are split into groups with :func:`coupling_groups`; the ``hi`` solve is then
    done once per group (group at ``lo + 1``, every other surface at ``lo``), so the
    discrete difference of a surface is taken with its strongly coupled neighbours held
    fixed. Costs ``n_groups + 1`` solves per sample.
    """

    def __init__(self, physics: PhysicsSolver, horizon_s: float | None = None,
                 increment: bool = True, n_groups: int = 1):
        self.physics = physics
        self.sc = physics.sc
        self.batch = BatchSolver(physics, horizon_s, increment)
        lim = self.sc.node_limits
        self.n_min, self.n_max = lim.min, lim.max
        off = self.sc.dense_offsets
        self.surface_of = np.repeat(np.arange(len(self.sc.surfaces)), np.diff(off))
        self._surface_of_j = jnp.asarray(self.surface_of)
        self.groups = coupling_groups(physics, n_groups)
        self.n_groups = int(self.groups.max()) + 1

    def brackets(self, nodes: torch.Tensor):
        lo, w = bracket(nodes, self.n_min, self.n_max)
        hi = np.minimum(lo + 1, self.n_max)
        return lo, hi, w

    def __call__(self, nodes: torch.Tensor, T0, Q, shift: torch.Tensor | None = None):
        """
        Relaxed dense prediction (B, N_d) float64 tensor, differentiable in nodes, shift.

        nodes: (B, S) continuous counts; T0, Q: (B, N_d) numpy; shift: (B, S) K or None.
        """
        lo, hi, w = self.brackets(nodes)
        B = len(lo)
        nods = [tuple(r) for r in lo]
        for k in range(self.n_groups):
            mix = np.where((self.groups == k)[None, :], hi, lo)
            nods += [tuple(r) for r in mix]
        G = self.n_groups + 1
        out = self.batch.solve(np.concatenate([T0] * G), np.concatenate([Q] * G), nods)
        p_lo = out[:B]
        if self.n_groups == 1:
            p_hi = out[B:]
        else:
            node_group = self.groups[self.surface_of]
            p_hi = np.empty_like(p_lo)
            for k in range(self.n_groups):
                cols = node_group == k
                p_hi[:, cols] = out[(k + 1) * B:(k + 2) * B][:, cols]
        if shift is None:
            shift = torch.zeros_like(w, dtype=torch.float64)
        return relaxed_blend(w.to(torch.float64), shift.to(torch.float64),
                             torch.from_numpy(p_lo), torch.from_numpy(p_hi), self._surface_of_j)

    def rounded(self, nodes, T0, Q, shift=None):
        """(dense prediction (B, N_d) numpy, integer nodalizations (B, S)) at rounded counts."""
        nod = round_nodes(nodes, self.n_min, self.n_max)
        pred = self.batch.solve(T0, Q, [tuple(r) for r in nod])
        if shift is not None:
            s = shift.detach().cpu().numpy() if isinstance(shift, torch.Tensor) else shift
            pred = pred + np.asarray(s, float)[:, self.surface_of]
        return pred, nod


def rollout_function(physics: PhysicsSolver, nodalization, horizon_s: float | None = None):
    """
    Build a torch-callable, differentiable solve at one nodalization (through the bridge).

    Returns ``(f, net)`` with ``f(T0_i, Q_i) -> T_i``: internal-order (P,) or (B, P)
    tensors (``net.to_internal``), reverse-mode differentiable through every explicit
    step (``jax.vjp`` of the scan). Used by the tests and for gradient benchmarks.
    """
    net = physics.network(nodalization, 'padded')
    steps = physics.n_steps(horizon_s)
    op = net.op
    f = JaxFunction(lambda T0, Q: solver.rollout(op, T0, Q, steps), name='rollout')
    return f, net
