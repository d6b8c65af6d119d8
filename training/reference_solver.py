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
The independent reference solver behind the synthetic TD-format dataset.

No Thermal Desktop licence exists here, so ``thermal-piml reference`` writes
Thermal-Desktop-format CSV exports from this solver instead; everything that
shows its data calls it a **synthetic TD-format dataset**. It is built to differ
from the embedded FD solver (:mod:`thermal_piml_ros.physics.explicit_solver`) in numerics and to
carry more physics, so that training on it and comparing against it means
something:

* **time stepping**: embedded -- explicit Euler at the file's dt (0.1 s);
  reference -- implicit and adaptive, scipy ``solve_ivp(method='BDF')`` (variable
  order 1-5, local error control ``rtol``/``atol``, Newton iterations on the
  nonlinear radiation with a sparse Jacobian of conduction + own emission).
* **loads within a horizon**: embedded -- held constant; reference -- vary
  continuously in time, linear in orbit angle between load tables every
  ``--load-resolution`` deg (1 by default, the resolution of
  the precomputed load tables), with both sides of the eclipse entry
  and exit in the table and an integration break at each (the solar step is not
  smeared by the step-size control).
* **mesh**: embedded -- the dense mesh (10 x 10 per face, 10 per cylinder);
  reference -- ``refine`` x finer per dimension (default 2: 20 x 20 / 20, 3260
  nodes for the default spacecraft), reported as the area-weighted mean over every
  dense cell (the TD node).
* **conduction**: assembled here independently (scipy sparse; the same
  finite-volume formula k t w / d, on the fine cells); the file's conductors between
  surfaces are laid onto the fine cells (:func:`~thermal_piml_ros.geometry.mesh.conductor_links`
  at the fine resolution) and a surface's constant dissipation is spread over its cells.
* **radiation**: Gebhart factors (every diffuse reflection between the
  spacecraft's surfaces, gray bodies) from the ray-traced dense view factors; a
  fine node exchanges with its parent's partners in proportion to its area and
  with its *own* T^4 (partners see the mean T^4 of a parent's children), so
  fine-scale temperature gradients radiate as they should; deep space at the sink
  temperature.
* **orbit**: the true Keplerian period P (orbit angle = 360 t / P, t = 0 at orbit
  noon), not the whole number of record segments of ``generate``.

Orbit: the true Keplerian period ``P`` (orbit angle = 360 t / P, t = 0 at orbit
noon). Spin-up to the periodic steady state: the orbit-averaged equilibrium
(Newton, on the dense mesh), then orbits of the same solver on the dense mesh
(``refine = 1``, rtol 1e-5, atol 1e-3 K) until ``max |T(t0 + P) - T(t0)| < tol``
(0.05 K), one relaxation orbit on the fine mesh (the parents' temperatures copied
to their children), then fine orbits until the same criterion holds on the fine
mesh (dense-cell means); the last fine orbit is the export.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np
from scipy.integrate import solve_ivp
import scipy.sparse as sp

from thermal_piml_ros.common.constants import SIGMA
from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.geometry.mesh import conductor_links
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.radiation.gebhart import gebhart_conductances

TOL_K = 0.05
RTOL = 1e-6
ATOL_K = 1e-4
LOAD_RESOLUTION_DEG = 1.0
EDGE_DEG = 1e-6               # the two sides of an eclipse edge in the load table
MAX_COARSE_ORBITS = 60
T_CLIP_K = 1e4                # radiation of trial iterates is evaluated at <= this
COARSE_RTOL = 1e-5            # dense-mesh spin-up: looser, but well below the criterion
COARSE_ATOL_K = 1e-3
MAX_FINE_ORBITS = 6


def _precompute():
    from thermal_piml_ros.radiation import cache as precompute
    return precompute


# ----------------------------------------------------------------------------- model

@dataclass(frozen=True, eq=False)
class ReferenceModel:
    """Fine-mesh network: N_f fine nodes, each with one parent dense node (N_d)."""

    refine: int
    parent: np.ndarray        # (N_f,) dense index of every fine node
    n_children: np.ndarray    # (N_d,)
    capacity: np.ndarray      # (N_f,) J/K
    K: sp.csr_matrix          # (N_f, N_f) conduction, power = -K T
    E: sp.csr_matrix          # (N_d, N_f) parent membership (0/1)
    R: np.ndarray             # (N_d, N_d) Gebhart conductances, m^2
    R_out: np.ndarray         # (N_d,) row sum of R + R_space
    R_space: np.ndarray       # (N_d,)
    T_sink: float
    coupled: np.ndarray = None   # (N_c,) dense nodes that exchange with other nodes
    dissipation: np.ndarray = None   # (N_d,) constant internal power per dense node, W

    def __post_init__(self):
        if self.dissipation is None:
            object.__setattr__(self, 'dissipation', np.zeros(len(self.n_children)))
        if self.coupled is None:
            c = np.flatnonzero(np.abs(self.R).sum(axis=1) > 0)
            object.__setattr__(self, 'coupled', c)
            object.__setattr__(self, '_R_c', np.ascontiguousarray(self.R[np.ix_(c, c)]))

    def exchange(self, U: np.ndarray) -> np.ndarray:
        """R @ U, using only the rows and columns of coupled nodes (R is zero elsewhere)."""
        out = np.zeros_like(U)
        out[self.coupled] = self._R_c @ U[self.coupled]
        return out

    @property
    def n_fine(self) -> int:
        return len(self.parent)

    @property
    def n_dense(self) -> int:
        return len(self.n_children)

    def to_dense(self, T_f: np.ndarray) -> np.ndarray:
        """Mean over each dense cell (equal-area children): (N_f,) or (R, N_f) -> N_d."""
        return (self.E @ np.asarray(T_f, float).T).T / self.n_children

    def to_fine(self, T_d: np.ndarray) -> np.ndarray:
        return np.asarray(T_d)[..., self.parent]

    def rhs(self, T: np.ndarray, Q_dense: np.ndarray) -> np.ndarray:
        """dT/dt of every fine node, K/s, for dense loads Q_dense (spread by area)."""
        p, c = self.parent, self.n_children
        T4 = np.clip(T, 0.0, T_CLIP_K) ** 2      # trial Newton iterates may overshoot:
        T4 *= T4                                  # no overflow to inf / nan
        U = (self.E @ T4) / c                                   # mean T^4 of every parent
        absorbed = (SIGMA * (self.exchange(U) + self.R_space * self.T_sink ** 4) + Q_dense
                    + self.dissipation)
        power = (absorbed[p] - SIGMA * self.R_out[p] * T4) / c[p] - self.K @ T
        return power / self.capacity

    def jacobian(self, T: np.ndarray) -> sp.csc_matrix:
        """
        Return an approximate Jacobian: conduction + each node's own emission.

        The cross-surface absorption term is left to the Newton iterations.
        """
        p, c = self.parent, self.n_children
        diag = -4.0 * SIGMA * self.R_out[p] / c[p] * np.clip(T, 0.0, T_CLIP_K) ** 3
        J = sp.diags(1.0 / self.capacity) @ (sp.diags(diag) - self.K)
        return sp.csc_matrix(J)


def _surface_grid(surface, n_dense: int, refine: int):
    """(parent local index (n_f,), edges a, b, conductance per k t, capacity per rho c t)."""
    nf = n_dense * refine
    if surface.is_2d:
        lu, lv = surface.length_u, surface.length_v
        I, J = np.meshgrid(np.arange(nf), np.arange(nf), indexing='ij')
        parent = ((I // refine) * n_dense + J // refine).ravel()
        idx = np.arange(nf * nf).reshape(nf, nf)
        a = np.concatenate([idx[:-1, :].ravel(), idx[:, :-1].ravel()])
        b = np.concatenate([idx[1:, :].ravel(), idx[:, 1:].ravel()])
        g = np.concatenate([np.full(nf * (nf - 1), lv / lu), np.full(nf * (nf - 1), lu / lv)])
        area = np.full(nf * nf, lu * lv / (nf * nf))
        return parent, a, b, g, area
    length, r = surface.length, surface.radius
    parent = np.arange(nf) // refine
    a = np.arange(nf - 1)
    dl = length / nf
    g = np.full(nf - 1, 2.0 * math.pi * r / dl)
    area = np.full(nf, 2.0 * math.pi * r * dl)
    return parent, a, a + 1, g, area


def build_model(sc: Spacecraft, view_factors, refine: int = 2, gebhart=None) -> ReferenceModel:
    """
    Build the reference network of ``sc`` at ``refine`` x the dense resolution.

    ``view_factors``: (F (N_d, N_d), F_space (N_d,)) on the dense mesh; ``gebhart``:
    optional precomputed (R, R_space) of these view factors.
    """
    if refine < 1:
        raise ValueError(f'refine must be >= 1, got {refine}')
    nd = sc.node_limits.dense
    parents, ei, ej, ge, caps, eps_d, a_rad = [], [], [], [], [], [], []
    off_f = off_d = 0
    for surface in sc.surfaces:
        mat = sc.material_of(surface)
        parent, a, b, g, area = _surface_grid(surface, nd, refine)
        parents.append(parent + off_d)
        ei.append(a + off_f)
        ej.append(b + off_f)
        ge.append(mat.conductivity * mat.thickness * g)
        caps.append(mat.density * mat.specific_heat * mat.thickness * area)
        n_d = surface.node_count(nd)
        eps_d.append(np.full(n_d, mat.emissivity))
        sides = surface.sides if surface.is_2d else 1
        a_rad.append(np.full(n_d, surface.area * sides / n_d))
        off_f += len(parent)
        off_d += n_d
    parent = np.concatenate(parents)
    if sc.conductors:       # conductor links on the fine cells (fine order = SPEC order at nd*r)
        links = conductor_links(sc, tuple(nd * refine for _ in sc.surfaces))
        mat_of = np.concatenate([np.full(len(p), list(sc.materials).index(s.material))
                                 for p, s in zip(parents, sc.surfaces)])
        kt = np.array([m.conductivity * m.thickness for m in sc.materials.values()]) + 1e-30
        ei.append(links.i)
        ej.append(links.j)
        ge.append(links.conductances(np.array([c.conductance for c in sc.conductors]),
                                     kt[mat_of[links.i]], kt[mat_of[links.j]]))
    ei, ej, ge = np.concatenate(ei), np.concatenate(ej), np.concatenate(ge)
    n_f = len(parent)
    K = sp.coo_matrix((np.concatenate([-ge, -ge, ge, ge]),
                       (np.concatenate([ei, ej, ei, ej]), np.concatenate([ej, ei, ei, ej]))),
                      shape=(n_f, n_f)).tocsr()
    E = sp.csr_matrix((np.ones(n_f), (parent, np.arange(n_f))), shape=(off_d, n_f))
    F, F_space = (np.asarray(x, float) for x in view_factors)
    if F.shape != (off_d, off_d):
        raise ValueError(f'view factors are {F.shape}, the dense mesh has {off_d} nodes')
    if gebhart is None:
        gebhart = gebhart_conductances(F, F_space, np.concatenate(a_rad), np.concatenate(eps_d))
    R, R_space = gebhart
    counts = np.array([s.node_count(nd) for s in sc.surfaces])
    dissipation = np.repeat(sc.dissipation_w() / counts, counts)
    return ReferenceModel(refine=refine, parent=parent, dissipation=dissipation,
                          n_children=np.bincount(parent, minlength=off_d).astype(float),
                          capacity=np.concatenate(caps), K=K, E=E, R=R,
                          R_out=R.sum(axis=1) + R_space, R_space=R_space,
                          T_sink=float(sc.solver.sink_temperature))


# ----------------------------------------------------------------------------- loads

@dataclass(frozen=True, eq=False)
class LoadTable:
    """Dense loads tabulated in orbit angle; linear interpolation, periodic in 360 deg."""

    angles_deg: np.ndarray    # (A,) increasing in [0, 360)
    loads: np.ndarray         # (A, N_d)
    eclipse: np.ndarray       # (A,)
    period_s: float
    edges_deg: tuple = ()     # eclipse entry / exit angles

    @classmethod
    def constant(cls, loads, period_s: float) -> 'LoadTable':
        """Return a table that gives the dense ``loads`` (N_d,) W at every time."""
        Q = np.asarray(loads, float)
        return cls(angles_deg=np.array([0.0, 180.0]), loads=np.stack([Q, Q]),
                   eclipse=np.zeros(2, bool), period_s=float(period_s))

    def angle(self, t_s):
        return np.mod(np.asarray(t_s, float) * 360.0 / self.period_s, 360.0)

    def at(self, t_s: float) -> np.ndarray:
        th = float(self.angle(t_s))
        a = self.angles_deg
        j = int(np.searchsorted(a, th, side='right')) - 1
        a0, q0 = (a[j], self.loads[j]) if j >= 0 else (a[-1] - 360.0, self.loads[-1])
        if j + 1 < len(a):
            a1, q1 = a[j + 1], self.loads[j + 1]
        else:
            a1, q1 = a[0] + 360.0, self.loads[0]
        w = 0.0 if a1 <= a0 else (th - a0) / (a1 - a0)
        return (1.0 - w) * q0 + w * q1

    def many(self, t_s) -> np.ndarray:
        return np.stack([self.at(t) for t in np.atleast_1d(t_s)])


def load_table(sc: Spacecraft, beta_deg: float, resolution_deg: float = LOAD_RESOLUTION_DEG):
    """Orbit loads every ``resolution_deg`` plus both sides of the eclipse edges."""
    if not resolution_deg > 0:
        raise ValueError(f'load resolution must be > 0 deg, got {resolution_deg}')
    n = max(4, int(math.ceil(360.0 / resolution_deg)))
    angles = list(np.arange(n) * 360.0 / n)
    half = orbit.eclipse_half_angle_deg(sc.environment, beta_deg)
    edges = ()
    if 0.0 < half < 180.0 - 10 * EDGE_DEG:
        edges = (180.0 - half, 180.0 + half)
        for e in edges:
            angles += [e - EDGE_DEG, e + EDGE_DEG]
    angles = np.unique(np.mod(angles, 360.0))
    ol = _precompute().orbit_loads(sc, float(beta_deg), angles)
    ecl = np.asarray(ol.eclipse, bool)
    if edges:       # trust the edges only where the load model agrees they are edges
        ok = all(not ecl[np.argmin(np.abs(angles - (e0 - EDGE_DEG)))] and
                 ecl[np.argmin(np.abs(angles - (e0 + EDGE_DEG)))] for e0 in edges[:1]) and \
            all(ecl[np.argmin(np.abs(angles - (e1 - EDGE_DEG)))] and
                not ecl[np.argmin(np.abs(angles - (e1 + EDGE_DEG)))] for e1 in edges[1:])
        edges = edges if ok else ()
    period = orbit_period_s(sc.environment)
    return LoadTable(angles_deg=angles, loads=np.asarray(ol.loads_W, float), eclipse=ecl,
                     period_s=period, edges_deg=edges)


# ----------------------------------------------------------------------------- integration

@dataclass
class IntegrationStats:
    rhs_evals: int = 0
    jac_evals: int = 0
    lu: int = 0
    steps_ok: bool = True


def integrate(model: ReferenceModel, T0: np.ndarray, table: LoadTable, t_start: float,
              t_end: float, t_eval=(), rtol: float = RTOL, atol: float = ATOL_K,
              stats: IntegrationStats | None = None) -> tuple:
    """
    Integrate with BDF from ``t_start`` to ``t_end`` with time-varying loads.

    Integration breaks at the eclipse edges. Returns (states at t_eval (E, N_f), final
    state (N_f,)).
    """
    t_eval = np.asarray(sorted(t_eval), float)
    breaks = [t_start]
    P = table.period_s
    for e in table.edges_deg:
        k0 = math.floor(t_start / P)
        for k in range(k0, k0 + int(math.ceil((t_end - t_start) / P)) + 2):
            tb = (k + e / 360.0) * P
            if t_start < tb < t_end:
                breaks.append(tb)
    breaks = sorted(set(breaks)) + [t_end]
    out = np.empty((len(t_eval), model.n_fine))
    T = np.asarray(T0, float)
    eps = 2.0 * EDGE_DEG / 360.0 * P        # loads inside a piece come from that piece

    def jac(t, y):
        return model.jacobian(y)

    for a, b in zip(breaks[:-1], breaks[1:]):
        if b - a <= 0:
            continue
        last = b == breaks[-1]
        sel = np.flatnonzero((t_eval >= a) & ((t_eval <= b) if last else (t_eval < b)))
        t_seg = np.unique(np.concatenate([t_eval[sel], [b]]))
        lo, hi = a + min(eps, (b - a) / 4), b - min(eps, (b - a) / 4)

        def fun(t, y, lo=lo, hi=hi):
            return model.rhs(y, table.at(min(max(t, lo), hi)))

        res = solve_ivp(fun, (a, b), T, method='BDF', jac=jac, rtol=rtol, atol=atol,
                        t_eval=t_seg, first_step=min(1.0, (b - a) / 4))
        if not res.success:
            raise ValueError(f'reference solver: BDF failed at t = {res.t[-1]:.1f} s '
                             f'({res.message})')
        if len(sel):
            out[sel] = res.y[:, np.searchsorted(t_seg, t_eval[sel])].T
        T = res.y[:, -1]
        if stats is not None:
            stats.rhs_evals += res.nfev
            stats.jac_evals += res.njev
            stats.lu += res.nlu
    return out, T


def extrapolate(T_end: np.ndarray, d: np.ndarray, prev):
    """
    Accelerate spin-up: jump to the geometric limit once orbit changes shrink steadily.

    Once two successive orbit-to-orbit changes shrink by a steady ratio r (a slow mode
    dominating), jump to the geometric limit T_end + d r / (1 - r).

    Returns (state, memory for the next call).
    """
    if prev is None:
        return T_end, (d, None)
    d_prev, r_prev = prev
    r = float(np.linalg.norm(d) / max(np.linalg.norm(d_prev), 1e-300))
    if r_prev is not None and 0.0 < r < 0.9 and abs(r - r_prev) < 0.1 * r:
        return T_end + d * (r / (1.0 - r)), None
    return T_end, (d, r)


def equilibrium(model: ReferenceModel, Q_dense: np.ndarray, T_guess: float = 280.0,
                iters: int = 80) -> np.ndarray:
    """Steady state of the dense-level model (refine must be 1) under constant loads."""
    if model.refine != 1:
        raise ValueError('equilibrium is solved on the dense model (refine = 1)')
    K = model.K.toarray()
    T = np.full(model.n_dense, float(T_guess))
    for _ in range(iters):
        T4 = T ** 4
        P = (Q_dense + model.dissipation
             + SIGMA * (model.R @ T4 + model.R_space * model.T_sink ** 4 - model.R_out * T4)
             - K @ T)
        T3 = 4.0 * T ** 3
        J = SIGMA * model.R * T3[None, :] - K
        J[np.diag_indices_from(J)] -= SIGMA * model.R_out * T3 + 1e-12
        dT = np.linalg.lstsq(J, -P, rcond=None)[0] if not np.all(np.isfinite(J)) else \
            np.linalg.solve(J, -P)
        dT = np.clip(np.nan_to_num(dT), -0.5 * T, 0.5 * T)
        T = np.clip(T + dT, 1.0, 3000.0)
        if np.max(np.abs(dT)) < 1e-6:
            break
    return T


# ----------------------------------------------------------------------------- orbit

@dataclass
class ReferenceOrbit:
    """A synthetic TD-format export of one orbit (R output rows, N_d dense nodes)."""

    times_s: np.ndarray           # (R,) s since orbit noon
    temperatures_k: np.ndarray    # (R, N_d)
    loads_w: np.ndarray           # (R, N_d) absorbed power at the row time
    orbit_angle_deg: np.ndarray   # (R,)
    eclipse: np.ndarray           # (R,)
    sun_body: np.ndarray          # (R, 3)
    beta_deg: float
    orbit_number: int
    period_s: float
    info: dict = field(default_factory=dict)


def output_times(period_s: float, cadence_s: float, horizon_s: float) -> np.ndarray:
    """
    Return the row times of an export, all within one orbit.

    Every ``cadence_s`` from orbit noon, each followed by a row ``horizon_s`` later (so a
    sample's target falls on a row).
    """
    if not cadence_s > 0:
        raise ValueError(f'--cadence must be > 0 s, got {cadence_s:g}')
    starts = np.arange(0.0, period_s - horizon_s + 1e-9, cadence_s)
    times = np.unique(np.round(np.concatenate([starts, starts + horizon_s]), 9))
    return times[times <= period_s + 1e-9]


class ReferenceSolver:
    """The reference models (dense and fine) of one spacecraft, built once."""

    def __init__(self, sc: Spacecraft, view_factors, refine: int = 2):
        self.sc = sc
        self.refine = int(refine)
        self.coarse = build_model(sc, view_factors, refine=1)
        self.fine = self.coarse if self.refine == 1 else build_model(
            sc, view_factors, refine=self.refine,
            gebhart=(self.coarse.R, self.coarse.R_space))

    def simulate_orbit(self, beta_deg: float, orbit_number: int, **kw) -> 'ReferenceOrbit':
        return simulate_reference_orbit(self, beta_deg, orbit_number, **kw)


def simulate_reference_orbit(ref: ReferenceSolver, beta_deg: float, orbit_number: int,
                             cadence_s: float = 60.0, horizon_s: float | None = None,
                             tol_k: float = TOL_K, rtol: float = RTOL, atol: float = ATOL_K,
                             load_resolution_deg: float = LOAD_RESOLUTION_DEG,
                             max_coarse_orbits: int = MAX_COARSE_ORBITS,
                             max_fine_orbits: int = MAX_FINE_ORBITS) -> ReferenceOrbit:
    """Spin up to the periodic steady state and export one orbit of the fine model."""
    sc, refine, coarse, fine = ref.sc, ref.refine, ref.coarse, ref.fine
    horizon_s = sc.solver.horizon if horizon_s is None else float(horizon_s)
    secs = {}
    t = time.perf_counter()
    table = load_table(sc, beta_deg, load_resolution_deg)
    P = table.period_s
    secs['loads'] = time.perf_counter() - t

    t = time.perf_counter()
    # orbit-mean load (trapezoid over the periodic table)
    a = np.concatenate([table.angles_deg, [table.angles_deg[0] + 360.0]])
    q = np.concatenate([table.loads, table.loads[:1]], axis=0)
    Q_mean = np.trapezoid(q, a, axis=0) / 360.0
    T = equilibrium(coarse, Q_mean)
    secs['setup'] = time.perf_counter() - t

    t = time.perf_counter()
    stats = IntegrationStats()
    coarse_orbits, resid = 0, float('nan')
    times = output_times(P, cadence_s, horizon_s)
    if refine > 1:
        # dense-mesh spin-up (looser tolerances), then one relaxation orbit on the fine mesh
        prev = None
        for k in range(max_coarse_orbits):
            _, T_end = integrate(coarse, T, table, 0.0, P, rtol=max(rtol, COARSE_RTOL),
                                 atol=max(atol, COARSE_ATOL_K), stats=stats)
            d = T_end - T
            coarse_orbits, resid = k + 1, float(np.max(np.abs(d)))
            T, prev = extrapolate(T_end, d, prev) if resid >= tol_k else (T_end, None)
            if resid < tol_k:
                break
        _, T = integrate(fine, fine.to_fine(T), table, 0.0, P, rtol=10 * rtol,
                         atol=10 * atol, stats=stats)
    secs['spin_up'] = time.perf_counter() - t

    t = time.perf_counter()
    fine_orbits, periodic = 0, False
    for k in range(max_fine_orbits if refine > 1 else max_coarse_orbits):
        states, T_end = integrate(fine, T, table, 0.0, P, t_eval=times, rtol=rtol, atol=atol,
                                  stats=stats)
        fine_orbits = k + 1
        resid = float(np.max(np.abs(fine.to_dense(T_end) - fine.to_dense(T))))
        T = T_end
        if resid < tol_k:
            periodic = True
            break
    secs['recorded_orbits'] = time.perf_counter() - t

    angles = table.angle(times)
    return ReferenceOrbit(
        times_s=times, temperatures_k=fine.to_dense(states), loads_w=table.many(times),
        orbit_angle_deg=angles,
        eclipse=np.asarray(orbit.in_eclipse(sc.environment, beta_deg, angles), bool),
        sun_body=orbit.sun_body(beta_deg, angles), beta_deg=float(beta_deg),
        orbit_number=int(orbit_number), period_s=P,
        info={'refine': refine, 'n_fine_nodes': fine.n_fine, 'coarse_orbits': coarse_orbits,
              'fine_orbits': fine_orbits + (1 if refine > 1 else 0),
              'periodicity_residual_k': resid,
              'periodic': periodic, 'tol_k': tol_k, 'rtol': rtol, 'atol_k': atol,
              'load_table_angles': len(table.angles_deg), 'rhs_evals': stats.rhs_evals,
              'lu_decompositions': stats.lu, 'seconds': secs})
