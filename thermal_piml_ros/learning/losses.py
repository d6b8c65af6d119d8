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
The training loss of the transfer networks (SPEC section 2), in PyTorch.

``L = L_m + L_c`` with

* the **matching loss** ``L_m = (1/D) sum_d w_d (1/N) sum_i (T_id - T^_id)^2``, K^2:
  a weighted mean square error over the ``D`` dense nodes and ``N`` samples, with
  ``w_d = 1`` for nodes of 2D surfaces and ``w_d = 10`` for nodes of 1D surfaces
  (a 1D surface has 10x fewer nodes; the weight keeps it from being ignored);
* the **cost loss** ``L_c = (1/N) sum_i 10^(4 kappa_i)`` with
  ``kappa_i = (sum_j tau_ij - kappa_l) / (kappa_u - kappa_l) - 1``, where
  ``tau_ij = n_ij^2`` for a 2D surface and ``n_ij`` for a 1D surface at ``n_ij``
  nodes per dimension. ``kappa_l`` / ``kappa_u`` come from the spacecraft file
  (``node_limits``; 38 = every surface at 2 nodes, 306 = every surface at 6).
  During training ``n_ij`` is the relaxed, continuous node count of the transfer
  network (:mod:`.nodalization_relaxation`), so ``L_c`` is smooth in it.

``L_c`` is 1 at ``kappa_u`` nodes and falls by a factor 10 every
``(kappa_u - kappa_l) / 4`` = 67 nodes below it; it stays positive, so it always
pushes towards fewer nodes, and the matching loss decides where nodes pay.
"""
from __future__ import annotations

import numpy as np
from thermal_piml_ros.geometry.spacecraft import Spacecraft
import torch

WEIGHT_2D = 1.0
WEIGHT_1D = 10.0


def node_weights(sc: Spacecraft) -> np.ndarray:
    """(N_d,) matching-loss weight of every dense node: 1 (2D surface) or 10 (1D surface)."""
    w = np.empty(sc.n_dense)
    for surface, sl in zip(sc.surfaces, sc.dense_slices()):
        w[sl] = WEIGHT_2D if surface.is_2d else WEIGHT_1D
    return w


def matching_loss(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """L_m, K^2. pred, target: (B, D) dense temperatures, K; weights: (D,)."""
    return torch.mean(weights * (pred - target) ** 2)


def node_cost(nodes: torch.Tensor, is_2d: torch.Tensor) -> torch.Tensor:
    """(B,) relaxed total node count sum_j tau_ij. nodes: (B, S) continuous; is_2d: (S,) bool."""
    tau = torch.where(is_2d, nodes * nodes, nodes)
    return tau.sum(dim=-1)


def cost_loss(nodes: torch.Tensor, is_2d: torch.Tensor, kappa_lower: float,
              kappa_upper: float) -> torch.Tensor:
    """L_c (dimensionless). nodes: (B, S) node counts per dimension (continuous)."""
    kappa = (node_cost(nodes, is_2d) - kappa_lower) / (kappa_upper - kappa_lower) - 1.0
    return torch.mean(torch.pow(10.0, 4.0 * kappa))


class PimlLoss:
    """``L = L_m + L_c`` for one spacecraft; tensors live on ``dtype`` (float64 default)."""

    def __init__(self, sc: Spacecraft, dtype=torch.float64):
        self.weights = torch.as_tensor(node_weights(sc), dtype=dtype)
        self.is_2d = torch.tensor([s.is_2d for s in sc.surfaces])
        self.kappa_lower = float(sc.node_limits.kappa_lower)
        self.kappa_upper = float(sc.node_limits.kappa_upper)

    def matching(self, pred, target):
        return matching_loss(pred, target, self.weights.to(pred.dtype))

    def cost(self, nodes):
        return cost_loss(nodes, self.is_2d, self.kappa_lower, self.kappa_upper)

    def __call__(self, pred, target, nodes=None):
        """(total, {'matching': L_m, 'cost': L_c}); ``nodes=None`` gives L_m alone (ANN)."""
        lm = self.matching(pred, target)
        lc = self.cost(nodes) if nodes is not None else torch.zeros((), dtype=lm.dtype)
        return lm + lc.to(lm.dtype), {'matching': lm.detach(), 'cost': lc.detach()}
