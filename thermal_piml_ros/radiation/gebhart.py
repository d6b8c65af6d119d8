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
Gray diffuse radiation exchange with reflections (Gebhart factors).

Choice (SPEC section 5): instead of the ε_i ε_j F_ij approximation we use
Gebhart's absorption factors, which account for every diffuse reflection
between the spacecraft's own surfaces exactly (for gray diffuse surfaces):

    B = (I - F diag(1 - ε))^-1 F diag(ε)          node -> node
    B_space = (I - F diag(1 - ε))^-1 F_space      node -> deep space (black)

B_ij is the fraction of the energy emitted by node i that is finally absorbed
by node j. The radiative conductance (W/K^4 / σ) between nodes i != j is
R_ij = A_i ε_i B_ij (= A_j ε_j B_ji by reciprocity; we symmetrize the round-off),
and to deep space R_space_i = A_i ε_i B_space_i. The net power into node i is

    q_i = σ Σ_j R_ij (T_j^4 - T_i^4) + σ R_space_i (T_sink^4 - T_i^4),

so the exchange between any two nodes is equal and opposite (energy is
conserved exactly). An emissivity of 0 (a perfect reflector) gives R = 0 for
that node; it still reflects for the others. Solar and albedo loads are taken
as absorbed on first incidence (their reflected part is neglected).

Functions take an array module ``xp`` (numpy or jax.numpy) so the same code
builds operators in numpy (fast, no tracing) or in JAX (differentiable with
respect to the emissivities).
"""
from __future__ import annotations

import numpy as np

from thermal_piml_ros.common.constants import SIGMA


def gebhart_conductances(F, F_space, area, emissivity, xp=np):
    """
    Radiative conductances from view factors.

    :param F: (N, N) node-to-node view factors (relative to the emitter's radiating area).
    :param F_space: (N,) view factor to deep space.
    :param area: (N,) radiating area, m^2.
    :param emissivity: (N,) IR emissivity per node.
    :return: (R, R_space): (N, N) symmetric with zero diagonal, and (N,); m^2 (times
        σ -> W/K^4).
    """
    n = F.shape[0]
    rho = 1.0 - emissivity
    system = xp.eye(n) - F * rho[None, :]
    rhs = xp.concatenate([F * emissivity[None, :], F_space[:, None]], axis=1)
    sol = xp.linalg.solve(system, rhs)
    B, B_space = sol[:, :n], sol[:, n]
    ae = (area * emissivity)[:, None]
    R = ae * B
    R = 0.5 * (R + R.T)
    R = R * (1.0 - xp.eye(n))
    return R, (area * emissivity) * B_space


def net_radiation(T, R, R_space, T_sink):
    """Net radiative power into each node, W (numpy reference implementation)."""
    T4 = T ** 4
    return SIGMA * (R @ T4 - R.sum(axis=1) * T4 + R_space * (T_sink ** 4 - T4))
