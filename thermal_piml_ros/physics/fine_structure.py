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
The fine structure a coarse mesh cannot hold, and its decay under the dense model.

A dense state ``T0`` seen through a coarse nodalization (down-sampling ``L``, up-sampling
``U``: :mod:`.resampling`) splits into what the coarse mesh holds and the rest,

    T0 = P T0 + F0,    P = U (L U)^-1 L,    F0 = (I - P) T0   (the fine structure, K)

``P`` projects onto the up-sampled fields along what the down-sampling does not see:
``L F0 = 0``, so the coarse solve (which starts from ``L T0``, as LF's does) does not see
``F0``, and a field the coarse model produced, ``U x``, has none, so chaining predictions
does not pile up up-sampling artefacts as fine structure. (``L U`` is close to the
identity: both maps interpolate.)

LF's output form ``U T_c`` drops ``F0`` at once; the increment form of the PIML networks
keeps it unchanged for ever. The physics floor (:mod:`~thermal_piml_ros.models.piml`)
keeps it and lets it decay as the dense model would: each surface s at the Rayleigh
quotient of ``F0`` under the dense operator linearized at ``T0``,

    lambda_s = sum_{i in s} F_i ((K F)_i + 4 sigma r_i T_i^3 F_i) / sum_{i in s} C_i F_i^2

with ``K`` the dense conduction matrix (stencil and conductors, power = -K T), ``sigma
r_i`` the node's radiative loss coefficient (``Operator.rad_diag``), ``C_i`` its heat
capacity; the exchange between nodes is left out. For a pattern that is one conduction
mode of the dense mesh, ``lambda_s`` is that mode's decay rate exactly
(``test/unit/test_fine_structure.py``). The state at time t after the start is then

    T(t) = U T_c(t) + F0 exp(-lambda_s t)

which keeps the start's fine structure at first and is LF's output form once it has
decayed (tens of seconds to a few minutes on the default spacecraft). A surface whose
fine structure is below :data:`FINE_TOLERANCE_K` everywhere (e.g. a uniform start:
rounding only) carries none, so such a start is LF's solve bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools

import numpy as np
from scipy import sparse
from thermal_piml_ros.physics.network import conduction_matrix
from thermal_piml_ros.physics.resampling import temperature_downsampler, upsampler
from thermal_piml_ros.radiation.view_factors import node_surface

FINE_TOLERANCE_K = 1e-6


@dataclass(frozen=True)
class DenseDecayOperator:
    """The dense model's pieces of the decay rate (external node order)."""

    K: sparse.csr_matrix        # (N, N) conduction, W/K: power = -K @ T
    rad_loss: np.ndarray        # (N,) sigma r_i, W/K^4
    capacity: np.ndarray        # (N,) C_i, J/K
    owner: np.ndarray           # (N,) surface index of every node
    n_surfaces: int


@functools.lru_cache(maxsize=8)
def dense_decay_operator(physics) -> DenseDecayOperator:
    """Return the :class:`DenseDecayOperator` of ``physics`` (its dense fixed network)."""
    sc = physics.sc
    net = physics.network(sc.dense_nodalization, 'fixed')
    K = sparse.csr_matrix(conduction_matrix(sc, sc.dense_nodalization))
    return DenseDecayOperator(K, net.to_external(np.asarray(net.op.rad_diag, float)),
                              1.0 / net.to_external(np.asarray(net.op.inv_c, float)),
                              node_surface(sc), len(sc.surfaces))


@dataclass(frozen=True)
class FineStructure:
    """``F0`` (N,) K and the decay rate of every node (its surface's ``lambda_s``), 1/s."""

    F0: np.ndarray
    rate: np.ndarray

    def at(self, t_s):
        """Return the fine structure after ``t_s`` s: (N,) for a number, (K, N) for (K,)."""
        t = np.asarray(t_s, float)
        return self.F0 * np.exp(-np.multiply.outer(t, self.rate))

    def add_to(self, dense, t_s):
        """Return ``dense`` (N,) or (K, N) plus :meth:`at` ``t_s``, floored at 0 K."""
        return np.maximum(np.asarray(dense, float) + self.at(t_s), 0.0)


@functools.lru_cache(maxsize=256)
def coarse_weights(sc, nodalization: tuple) -> np.ndarray:
    """
    Return the (n, n) inverse of ``L U``: ``P T0 = U @ (coarse_weights @ (L @ T0))``.

    Built once per nodalization (warm-up builds the floor's); a request then multiplies
    with numpy only: no LAPACK call on the service threads.
    """
    LU = sparse.csr_matrix(temperature_downsampler(sc, nodalization)) @ \
        sparse.csr_matrix(upsampler(sc, nodalization))        # block-diagonal per surface
    return np.linalg.inv(LU.toarray())


def fine_part(sc, nodalization: tuple, T0) -> np.ndarray:
    """Return ``F0 = T0 - P T0`` (..., N) of dense states ``T0`` at ``nodalization``."""
    nod = tuple(int(n) for n in nodalization)
    T0 = np.asarray(T0, float)
    if nod == tuple(sc.dense_nodalization):
        return np.zeros_like(T0)
    x = (T0 @ temperature_downsampler(sc, nod).T) @ coarse_weights(sc, nod).T
    return T0 - x @ upsampler(sc, nod).T


def decay_rates(op: DenseDecayOperator, F, T0) -> np.ndarray:
    """Return the (S,) Rayleigh-quotient decay rates of ``F`` (N,) linearized at ``T0``, 1/s."""
    F, T0 = np.asarray(F, float), np.asarray(T0, float)
    num = F * (op.K @ F) + 4.0 * op.rad_loss * T0 ** 3 * F * F
    den = op.capacity * F * F
    num_s = np.bincount(op.owner, weights=num, minlength=op.n_surfaces)
    den_s = np.bincount(op.owner, weights=den, minlength=op.n_surfaces)
    return np.where(den_s > 0, np.maximum(num_s, 0.0) / np.where(den_s > 0, den_s, 1.0), 0.0)


def fine_structure(physics, nodalization: tuple, T0) -> FineStructure | None:
    """
    Return the :class:`FineStructure` of dense ``T0`` (N,) at ``nodalization``, or None.

    None when no surface's fine structure reaches :data:`FINE_TOLERANCE_K` (module
    docstring).
    """
    sc = physics.sc
    op = dense_decay_operator(physics)
    F = fine_part(sc, nodalization, T0)
    big = np.zeros(op.n_surfaces, bool)
    np.logical_or.at(big, op.owner, np.abs(F) > FINE_TOLERANCE_K)
    if not big.any():
        return None
    F = np.where(big[op.owner], F, 0.0)
    return FineStructure(F, decay_rates(op, F, T0)[op.owner])
