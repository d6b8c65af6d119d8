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
The thermal network of a spacecraft at one nodalization: the solver's operator.

:func:`build_network` combines the mesh geometry (:mod:`~.geometry.mesh`), the conduction
stencil (:mod:`.conduction`), looked-up view factors (:mod:`.resampling`) and the
Gebhart radiation exchange (:mod:`~.radiation.gebhart`) with the material properties into
an :class:`Operator` -- a pytree of arrays that :mod:`.explicit_solver` steps in time.

Two layouts of the same operator exist:

* **compressed** (fixed nodalizations such as HF and LF): nodes that exchange
  radiation with other nodes come first, so the dense radiation matrix covers
  only those ``n_coupled`` nodes (e.g. 530 of the default 830: the +-X and
  zenith faces see only space);
* **padded** (variable nodalizations): the node vector is padded to a bucket
  size so that every nodalization in a bucket shares one compiled solver.

Material properties, conductor values and dissipations (a :class:`Couplings`) may be
passed as JAX arrays, which makes the operator (and so the prediction) differentiable
with respect to them. Conductors between surfaces enter as links on top of the
conduction stencil (:class:`~.conduction.LinkedStencil`) at every nodalization; a
surface's constant dissipation is spread over its nodes by area and added to
``Operator.source``. A spacecraft without either gets exactly the operator it had.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from thermal_piml_ros.common.constants import SIGMA
from thermal_piml_ros.geometry.mesh import (conductor_links, max_links, node_mesh,
                                            radiating_areas)
from thermal_piml_ros.geometry.spacecraft import Spacecraft, SpacecraftError
from thermal_piml_ros.physics.conduction import build_stencil, laplacian_matrix, link_stencil
from thermal_piml_ros.physics.resampling import coarse_view_factors
from thermal_piml_ros.radiation.gebhart import gebhart_conductances

MATERIAL_FIELDS = ('emissivity', 'absorptivity', 'specific_heat', 'conductivity', 'density',
                   'thickness')


class MaterialTable(NamedTuple):
    """Material properties, one entry per material in file order (a pytree)."""

    emissivity: object
    absorptivity: object
    specific_heat: object
    conductivity: object
    density: object
    thickness: object


def material_table(sc: Spacecraft) -> MaterialTable:
    mats = list(sc.materials.values())
    return MaterialTable(*(np.array([getattr(m, f) for m in mats], float)
                           for f in MATERIAL_FIELDS))


class Couplings(NamedTuple):
    """
    Conductor values and the dissipation of every surface (a pytree).

    Conductor values (C,) in file order (W/m/K contact, W/K others) and the dissipation
    (S,) W of every surface.
    """

    conductance: object
    dissipation: object


def couplings_table(sc: Spacecraft) -> Couplings:
    return Couplings(np.array([c.conductance for c in sc.conductors], float),
                     sc.dissipation_w())


def node_dissipation(sc: Spacecraft, nodalization, dissipation, xp=np):
    """(N,) dissipated power of every node, W: a surface's power spread over its nodes."""
    counts = np.array([s.node_count(int(n)) for s, n in zip(sc.surfaces, nodalization)])
    owner = np.repeat(np.arange(len(counts)), counts)
    return (xp.asarray(dissipation) / counts)[owner]


def link_conductances(sc: Spacecraft, nodalization, couplings: Couplings,
                      materials: MaterialTable):
    """
    Return (links, g (L,) W/K) of the conductors at ``nodalization``.

    g is JAX when the couplings or materials are. Contacts are in series with both half
    cells (geometry/mesh).
    """
    links = conductor_links(sc, nodalization)
    m = node_mesh(sc, nodalization).material_of
    kt = materials.conductivity * materials.thickness
    kt_i, kt_j = kt[m[links.i]], kt[m[links.j]]
    safe = 1e-30          # a material with k = 0 makes its half cell a perfect insulator
    return links, links.conductances(couplings.conductance, kt_i + safe, kt_j + safe)


class Operator(NamedTuple):
    """
    Arrays of the explicit update (internal node order, padded length P).

    inv_c: (P,) 1 / capacity, 1/(J/K); pads 0.
    cond: the conduction stencil (:class:`conduction.ShiftStencil` or ``GatherStencil``).
    rad_diag: (P,) σ (Σ_j R_ij + R_space_i), W/K^4.
    rad: (Nc, Nc) σ R_ij between the first Nc nodes, W/K^4 (float32 or float64).
    source: (P,) σ R_space T_sink^4, W.
    dt: () time step, s.
    """

    inv_c: object
    cond: object
    rad_diag: object
    rad: object
    source: object
    dt: object


class Network(NamedTuple):
    """An operator with its layout: how external (SPEC order) nodes map to internal ones."""

    op: Operator
    nodalization: tuple
    n_nodes: int
    n_pad: int
    perm: np.ndarray        # (N,) internal position k holds external node perm[k]
    inv_perm: np.ndarray    # (N,) external node e sits at internal position inv_perm[e]

    def to_internal(self, x, fill: float = 0.0):
        """(..., N) external-order array -> (..., P) internal order, padded with ``fill``."""
        x = np.asarray(x, float)[..., self.perm]
        if self.n_pad > self.n_nodes:
            pad = np.full(x.shape[:-1] + (self.n_pad - self.n_nodes,), fill)
            x = np.concatenate([x, pad], axis=-1)
        return x

    def to_external(self, x):
        """(..., P) internal -> (..., N) external order."""
        return np.asarray(x)[..., self.inv_perm]


def build_network(sc: Spacecraft, nodalization, view_factors, *, materials: MaterialTable = None,
                  couplings: Couplings = None, n_pad: int | None = None, compress: bool = True,
                  rad_dtype=np.float32, xp=np) -> Network:
    """
    Assemble the operator of ``sc`` at ``nodalization``.

    :param view_factors: (F_dense (N_d, N_d), F_space_dense (N_d,)) on the dense mesh.
    :param materials: a :class:`MaterialTable`; numpy (default: the file's) or JAX arrays.
    :param couplings: a :class:`Couplings` (conductors, dissipation); default: the file's.
    :param n_pad: pad the node vector to this length (padded layout, implies
        compress=False).
    :param compress: order radiatively coupled nodes first and keep the radiation
        matrix to those (fixed layouts only).
    :param rad_dtype: storage type of the radiation matrix (float32 halves memory traffic;
        temperatures and all other terms stay float64).
    :param xp: numpy or jax.numpy; with jax.numpy the result is differentiable in
        ``materials``.
    """
    nod = sc.check_nodalization(nodalization) if tuple(nodalization) != sc.dense_nodalization \
        else sc.dense_nodalization
    mats = material_table(sc) if materials is None else materials
    mesh = node_mesh(sc, nod)
    N = mesh.n_nodes
    F_d, Fs_d = view_factors
    if nod == sc.dense_nodalization:
        F, F_space = np.asarray(F_d), np.asarray(Fs_d)
    else:
        F, F_space = coarse_view_factors(sc, nod, np.asarray(F_d), np.asarray(Fs_d))
    # A surface is radiatively coupled if any of its nodes sees another node; whole
    # surfaces move together so that each stays contiguous (constant stencil offsets).
    node_coupled = F.sum(axis=1) > 0.0
    coupled = np.zeros(N, dtype=bool)
    for s in range(len(sc.surfaces)):
        sl = mesh.surface_slice(s)
        coupled[sl] = node_coupled[sl].any()
    if n_pad is not None:
        compress = False
        if n_pad < N:
            raise ValueError(f'n_pad {n_pad} < {N} nodes')
    P = N if n_pad is None else int(n_pad)
    if compress:
        perm = np.argsort(~coupled, kind='stable')
        n_coupled = int(coupled.sum())
    else:
        perm = np.arange(N)
        n_coupled = P
    inv_perm = np.empty(N, dtype=int)
    inv_perm[perm] = np.arange(N)

    # Per-node material properties (differentiable when mats are JAX arrays).
    m = mesh.material_of
    eps = mats.emissivity[m]
    cap = mats.density[m] * mats.specific_heat[m] * mats.thickness[m] * mesh.areas
    em = mesh.edge_material
    g_edge = mats.conductivity[em] * mats.thickness[em] * mesh.edge_geom

    R, R_space = gebhart_conductances(xp.asarray(F), xp.asarray(F_space),
                                      xp.asarray(radiating_areas(sc, nod)), eps, xp=xp)
    T_sink4 = sc.solver.sink_temperature ** 4

    def internal(vec, fill):
        vec = vec[perm]
        if P > N:
            vec = xp.concatenate([vec, xp.full(P - N, fill)])
        return vec

    stencil = build_stencil(P, inv_perm[mesh.edge_i], inv_perm[mesh.edge_j], g_edge, xp=xp,
                            allow_shift=n_pad is None)
    cpl = couplings_table(sc) if couplings is None else couplings
    source = SIGMA * R_space * T_sink4
    if sc.conductors:
        links, g_link = link_conductances(sc, nod, cpl, mats)
        stencil = link_stencil(stencil, max_links(sc) if n_pad is not None else len(links),
                               inv_perm[links.i], inv_perm[links.j], g_link, xp=xp)
    if sc.dissipation:
        source = source + node_dissipation(sc, nod, cpl.dissipation, xp=xp)

    rad_diag = SIGMA * (R.sum(axis=1) + R_space)
    R_int = R[perm][:, perm][:n_coupled, :n_coupled]
    if P > N and n_coupled == P:
        R_int = xp.concatenate([xp.concatenate([R_int, xp.zeros((N, P - N))], axis=1),
                                xp.zeros((P - N, P))], axis=0)
    op = Operator(
        inv_c=internal(1.0 / cap, 0.0),
        cond=stencil,
        rad_diag=internal(rad_diag, 0.0),
        rad=(SIGMA * R_int).astype(rad_dtype),
        source=internal(source, 0.0),
        dt=xp.asarray(sc.solver.dt, dtype=float),
    )
    return Network(op=op, nodalization=nod, n_nodes=N, n_pad=P, perm=perm, inv_perm=inv_perm)


def stability_rows(op: Operator):
    """
    Gershgorin rows of the linearized Jacobian: |λ| <= max_i (a_i + b_i T_max^3).

    The Jacobian of the right-hand side at temperatures <= T_max has absolute row sums
    bounded by (2 Σ_k g_ik + 4 T_max^3 (rad_diag_i + Σ_j |rad_ij|)) / C_i.
    """
    inv_c = np.asarray(op.inv_c, float)
    rad_row = np.asarray(op.rad_diag, float).copy()
    rad = np.abs(np.asarray(op.rad, float)).sum(axis=1)
    rad_row[:rad.size] += rad
    return 2.0 * inv_c * op.cond.row_sum(), 4.0 * inv_c * rad_row


def max_stable_dt(rows, T_max: float) -> float:
    """Largest stable explicit Euler step, s: dt * max eigenvalue bound <= 2."""
    a, b = rows
    lmax = float(np.max(a + b * T_max ** 3))
    return float('inf') if lmax <= 0 else 2.0 / lmax


def check_stability(sc: Spacecraft, net: Network, T_max: float, rows=None) -> None:
    """Refuse an unstable explicit step before running (SpacecraftError naming solver.dt)."""
    limit = max_stable_dt(stability_rows(net.op) if rows is None else rows, max(T_max, 1.0))
    if sc.solver.dt > limit:
        raise SpacecraftError(
            f'solver.dt = {sc.solver.dt:g} s is unstable for this spacecraft at nodalization '
            f'{",".join(map(str, net.nodalization))} (explicit limit {limit:.3g} s at '
            f'T <= {T_max:.0f} K); use a smaller dt')


def conduction_matrix(sc: Spacecraft, nodalization) -> np.ndarray:
    """Dense conduction matrix K (N, N), external order, power = -K @ T, conductors included."""
    mats = material_table(sc)
    mesh = node_mesh(sc, nodalization)
    em = mesh.edge_material
    g = mats.conductivity[em] * mats.thickness[em] * mesh.edge_geom
    links, g_link = link_conductances(sc, tuple(nodalization), couplings_table(sc), mats)
    return laplacian_matrix(mesh.n_nodes, np.concatenate([mesh.edge_i, links.i]),
                            np.concatenate([mesh.edge_j, links.j]), np.concatenate([g, g_link]))
