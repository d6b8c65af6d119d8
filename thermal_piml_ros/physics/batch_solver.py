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
Forward solves of many (sample, nodalization) pairs, and the single-sample fast path.

PIML inference (:mod:`thermal_piml_ros.models.piml`), training and evaluation solve each
sample at its own nodalization; :class:`BatchSolver` groups the pairs by padding bucket
so one compiled rollout serves every nodalization of a bucket.
"""
from __future__ import annotations

from collections import defaultdict

import jax
import jax.numpy as jnp
import numpy as np

from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.embedded_model import coarse_inputs, dense_output, PhysicsSolver


def _pow2(n: int, floor: int = 4) -> int:
    p = floor
    while p < n:
        p *= 2
    return p


class BatchSolver:
    """
    Forward solves of many (sample, nodalization) pairs, batched within padding buckets.

    Every pair is down-sampled on the host, placed in the padded layout of its
    nodalization (:meth:`PhysicsSolver.padded_network`, cached), grouped by bucket
    and solved with :func:`.explicit_solver.rollout_per_sample` (operators stacked on axis 0).
    Group sizes are rounded up to powers of two so the number of compiled shapes
    stays small (buckets x a few sizes). ``increment`` selects the output form of
    :func:`dense_output`.
    """

    def __init__(self, physics: PhysicsSolver, horizon_s: float | None = None,
                 increment: bool = True):
        self.physics = physics
        self.sc = physics.sc
        self.n_steps = physics.n_steps(horizon_s)
        self.increment = increment

    def solve(self, T0: np.ndarray, Q: np.ndarray, nodalizations) -> np.ndarray:
        """T0, Q: (B, N_d); nodalizations: B tuples. Returns (B, N_d) dense temperatures."""
        T0 = np.asarray(T0, float)
        Q = np.asarray(Q, float)
        out = np.empty_like(T0)
        groups = defaultdict(list)
        nets = {}
        for i, nod in enumerate(nodalizations):
            nod = tuple(int(n) for n in nod)
            if nod not in nets:
                nets[nod] = self.physics.padded_network(nod)
            groups[nets[nod].n_pad].append((i, nod))
        for P, items in groups.items():
            ops, Ti, Qi, T0c = [], [], [], []
            for i, nod in items:
                net = nets[nod]
                t0, q = coarse_inputs(self.sc, nod, T0[i], Q[i])
                self.physics.check_stable(net, T0[i])
                ops.append(net.op)
                T0c.append(t0)
                Ti.append(net.to_internal(t0, fill=1.0))
                Qi.append(net.to_internal(q))
            size = _pow2(len(items))
            pad = size - len(items)
            ops += [ops[0]] * pad
            Ti += [Ti[0]] * pad
            Qi += [Qi[0]] * pad
            stacked = jax.tree_util.tree_map(lambda *x: np.stack(x), *ops)
            res = np.asarray(solver.rollout_per_sample(stacked, jnp.asarray(np.stack(Ti)),
                                                       jnp.asarray(np.stack(Qi)),
                                                       n_steps=self.n_steps))
            for k, (i, nod) in enumerate(items):
                x = nets[nod].to_external(res[k])
                out[i] = dense_output(self.sc, nod, T0[i], T0c[k], x, self.increment)
        return out


def solve_one(physics: PhysicsSolver, nod: tuple, T0: np.ndarray, Q: np.ndarray, n_steps: int,
              increment: bool = True) -> np.ndarray:
    """One dense sample (N_d,) at ``nod`` in the padded layout (the inference fast path)."""
    return physics.solve_network(physics.padded_network(nod), T0, Q, n_steps, increment)


def batch_shape(n: int) -> int:
    """Return the padded group size :class:`BatchSolver` compiles for ``n`` samples."""
    return _pow2(n)
