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
keeps it and relaxes it towards the fine structure that the segment's loads sustain.

**The quasi-steady fine structure** ``G``: with the coarse field ``U c`` given, the fine
part that is in equilibrium under the dense model. Per surface (surfaces do not conduct to
each other), linearized about ``U c``: ``C_i dT_i/dt = p_i(U c) - (A F)_i`` with ``p`` the
dense model's net power per node at ``U c`` (loads, conduction, emission and exchange:
:func:`~thermal_piml_ros.physics.explicit_solver.power` on the dense network) and
``A = K_s + diag(4 sigma r_i T^3)`` (the surface's conduction and radiative loss). The fine
part is in equilibrium when the rate ``C^-1 (p - A F)`` is an up-sampled field (the coarse
cells warm or cool as a whole):

    A G + C U mu = p,    L G = 0        (one KKT system per surface; mu: the coarse rates)

whose solution is linear in ``p``: ``G = R_s(T) p``. ``R_s`` is built once per surface and
node count at temperature levels ``LEVEL_RATIO`` apart (the radiative term at the level;
a surface takes the level nearest its mean ``T^3``), so a request only multiplies with
numpy. :data:`QS_ITERATIONS` chord steps ``G += R_s p(U c + G)`` from ``G = 0`` correct
the level's radiative term to each node's own emission (the
exchange between nodes held at ``U c``'s: :meth:`DenseDecayOperator.power_near`); for a
surface that exchanges with nothing their fixed point is exact: at a steady state of the
dense model ``G`` is its fine part (``test/unit/test_fine_structure.py``,
``test/unit/test_floor_segments.py``).

**The relaxation**: each surface s at the Rayleigh quotient of ``D = F0 - G`` under the
dense operator linearized at the state,

    lambda_s = sum_{i in s} D_i ((K D)_i + 4 sigma r_i T_i^3 D_i) / sum_{i in s} C_i D_i^2

with ``K`` the dense conduction matrix (stencil and conductors, power = -K T), ``sigma
r_i`` the node's radiative loss coefficient (``Operator.rad_diag``), ``C_i`` its heat
capacity; the exchange between nodes is left out. For a pattern that is one conduction
mode of the dense mesh, ``lambda_s`` is that mode's decay rate exactly. Over a segment
with constant loads, ``t`` after its start,

    T(t) = U T_c(t) + G + (F0 - G) exp(-lambda_s t)

which keeps the start's fine structure at first and tends to the one the loads sustain
(tens of seconds to a few minutes on the default spacecraft); the next segment starts
from the fine part reached (:meth:`FineStructure.at`) and its own loads
(:func:`continued`). A surface whose ``F0`` and ``G`` are below :data:`FINE_TOLERANCE_K`
everywhere carries none (e.g. a surface at the dense count).
"""
from __future__ import annotations

from dataclasses import dataclass
import functools

import numpy as np
from scipy import sparse
from thermal_piml_ros.physics import explicit_solver
from thermal_piml_ros.physics.network import conduction_matrix, Network
from thermal_piml_ros.physics.physical_bounds import physical_bounds
from thermal_piml_ros.physics.resampling import temperature_downsampler, upsampler
from thermal_piml_ros.radiation.view_factors import node_surface

FINE_TOLERANCE_K = 1e-6
LEVEL_RATIO = 1.1           # the temperature levels of the quasi-steady response
LEVEL_MIN_K = 10.0          # the lowest level (below it the radiative term is negligible)
QS_ITERATIONS = 3           # chord steps of the quasi-steady fine part


@dataclass(frozen=True)
class DenseDecayOperator:
    """The dense model's pieces of the decay rate (external node order)."""

    K: sparse.csr_matrix        # (N, N) conduction, W/K: power = -K @ T
    rad_loss: np.ndarray        # (N,) sigma r_i, W/K^4
    capacity: np.ndarray        # (N,) C_i, J/K
    owner: np.ndarray           # (N,) surface index of every node
    n_surfaces: int
    network: Network            # the dense fixed network (the net power of the forcing)
    levels: np.ndarray          # (J,) K, the temperature levels of the quasi-steady response

    def power_near(self, p0, T, X) -> np.ndarray:
        """
        Return the net heat flow at ``T + X`` from ``p0``, the one at ``T`` (all (N,)).

        Conduction and each node's emission at ``T + X``; the exchange between nodes held
        at ``T``'s (a fine part ``X`` changes it little: the view factors are smooth).
        """
        return p0 - self.K @ X - self.rad_loss * ((T + X) ** 4 - T ** 4)

    def power(self, T, Q) -> np.ndarray:
        """Return the dense model's net heat flow into every node at ``T`` (N,) K, (N,) W."""
        net = self.network
        return net.to_external(np.asarray(explicit_solver.power_jit(
            net.op, net.to_internal(T, 1.0), net.to_internal(Q))))


@functools.lru_cache(maxsize=8)
def dense_decay_operator(physics) -> DenseDecayOperator:
    """Return the :class:`DenseDecayOperator` of ``physics`` (its dense fixed network)."""
    sc = physics.sc
    net = physics.network(sc.dense_nodalization, 'fixed')
    K = sparse.csr_matrix(conduction_matrix(sc, sc.dense_nodalization))
    t_max = physical_bounds(sc).max_k
    levels = LEVEL_MIN_K * LEVEL_RATIO ** np.arange(
        int(np.ceil(np.log(max(t_max, LEVEL_MIN_K) / LEVEL_MIN_K) / np.log(LEVEL_RATIO))) + 1)
    return DenseDecayOperator(K, net.to_external(np.asarray(net.op.rad_diag, float)),
                              1.0 / net.to_external(np.asarray(net.op.inv_c, float)),
                              node_surface(sc), len(sc.surfaces), net, levels)


@dataclass(frozen=True)
class FineStructure:
    """
    The fine part over one segment, its start and its quasi-steady end.

    ``F0`` (N,) K at its start, ``G`` (N,) K the quasi-steady one under its loads, and the
    decay rate of every node (its surface's ``lambda_s``), 1/s.
    """

    F0: np.ndarray
    G: np.ndarray
    rate: np.ndarray

    def at(self, t_s):
        """Return the fine part ``t_s`` s into the segment: (N,) for a number, (K, N) for (K,)."""
        t = np.asarray(t_s, float)
        return self.G + (self.F0 - self.G) * np.exp(-np.multiply.outer(t, self.rate))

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


@functools.lru_cache(maxsize=512)
def surface_response(physics, surface: int, count: int) -> np.ndarray | None:
    """
    Return the (J, n_s, n_s) quasi-steady responses ``R_s`` of a surface at ``count`` nodes.

    One per temperature level of :class:`DenseDecayOperator` (module docstring); None at
    the dense count (no fine part). Built once (warm-up builds the floor's).
    """
    sc = physics.sc
    if int(count) == sc.dense_nodalization[surface]:
        return None
    op = dense_decay_operator(physics)
    nod = list(sc.dense_nodalization)
    nod[surface] = int(count)
    nod = sc.check_nodalization(tuple(nod))
    i = np.arange(sc.dense_offsets[surface], sc.dense_offsets[surface + 1])
    off = sc.offsets(nod)
    j = np.arange(off[surface], off[surface + 1])
    L = temperature_downsampler(sc, nod)[np.ix_(j, i)]
    W = op.capacity[i, None] * upsampler(sc, nod)[np.ix_(i, j)]
    K = op.K[i][:, i].toarray()
    n, m = len(i), len(j)
    out = np.empty((len(op.levels), n, n))
    for k, T in enumerate(op.levels):
        M = np.zeros((n + m, n + m))
        M[:n, :n] = K + np.diag(4.0 * op.rad_loss[i] * T ** 3)
        M[:n, n:], M[n:, :n] = W, L
        out[k] = np.linalg.inv(M)[:n, :n]
    out.setflags(write=False)
    return out


def quasi_steady(physics, nodalization: tuple, Uc, Q,
                 iterations: int = QS_ITERATIONS) -> np.ndarray:
    """
    Return the quasi-steady fine part ``G`` (N,) K of the coarse field ``Uc`` under loads Q.

    ``Uc`` (N,) K: an up-sampled coarse field (no fine part); ``Q`` (N,) W: the dense
    loads. ``iterations`` chord steps ``G += R p(Uc + G)`` from ``G = 0`` (module
    docstring): the first is the linear response, each later one takes the emission at
    every node's own temperature and the exchange into account.
    """
    sc = physics.sc
    op = dense_decay_operator(physics)
    Uc, Q = np.asarray(Uc, float), np.asarray(Q, float)
    off = sc.dense_offsets
    cubes = op.levels ** 3
    k = nearest_level(cubes, (np.add.reduceat(Uc, off[:-1]) / np.diff(off)) ** 3)
    blocks = [(slice(off[s], off[s + 1]), R[k[s]]) for s, n in enumerate(nodalization)
              if (R := surface_response(physics, s, int(n))) is not None]
    G = np.zeros_like(Uc)
    p0 = op.power(Uc, Q)
    for _ in range(iterations):
        p = op.power_near(p0, Uc, G)
        for cols, R in blocks:
            G[cols] += R @ p[cols]
    return G


def nearest_level(cubes, x, xp=np):
    """Return the index of the level whose ``T^3`` (``cubes``) is nearest ``x`` (per entry)."""
    k = xp.clip(xp.searchsorted(cubes, x) - 1, 0, len(cubes) - 2)
    return k + (x - cubes[k] > cubes[k + 1] - x)


def continued(physics, nodalization: tuple, F0, Uc, Q) -> FineStructure | None:
    """
    Return the :class:`FineStructure` of a segment that starts at ``Uc + F0`` with loads Q.

    ``F0`` (N,) K: the fine part the segment starts with (``L F0 = 0``), e.g. the end of
    the segment before (:meth:`FineStructure.at`); ``Uc`` (N,) K: the up-sampled coarse
    field. None when no surface's ``F0`` or ``G`` reaches :data:`FINE_TOLERANCE_K`.
    """
    op = dense_decay_operator(physics)
    F0 = np.asarray(F0, float)
    G = quasi_steady(physics, nodalization, Uc, Q)
    big = np.zeros(op.n_surfaces, bool)
    np.logical_or.at(big, op.owner, np.maximum(np.abs(F0), np.abs(G)) > FINE_TOLERANCE_K)
    if not big.any():
        return None
    keep = big[op.owner]
    F0, G = np.where(keep, F0, 0.0), np.where(keep, G, 0.0)
    return FineStructure(F0, G, decay_rates(op, F0 - G, np.asarray(Uc, float) + F0)[op.owner])


def fine_structure(physics, nodalization: tuple, T0, Q) -> FineStructure | None:
    """
    Return the :class:`FineStructure` of a segment from dense ``T0`` (N,) with loads Q, or None.

    ``F0 = (I - P) T0`` (module docstring); then :func:`continued`.
    """
    T0 = np.asarray(T0, float)
    F = fine_part(physics.sc, nodalization, T0)
    return continued(physics, nodalization, F, T0 - F, Q)
