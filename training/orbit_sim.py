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
HF orbit simulations spun up to a periodic steady state (the data behind ``generate``).

One orbit is ``M`` load segments: ``M = round(P / cadence)`` for the orbit period
``P``; segment ``k`` starts at orbit angle ``360 k / M`` (angle 0 = orbit noon) and
holds the absorbed loads of that angle for ``n`` explicit steps of the spacecraft
file's ``dt``, with ``n = round(P / M / dt)`` (so the record cadence is ``n dt``,
59.8 s for the default 500 km orbit and a 60 s request; the simulated orbit lasts
``M n dt``, within ``M dt / 2`` of ``P``). The load sequence repeats every orbit,
so the model has a periodic steady state.

Periodicity criterion (documented, checked on the HF model itself)::

    max_i |T_i(t0 + orbit) - T_i(t0)| < tol_k      (default 0.05 K, every dense node)

Spin-up, fast:

1. **Orbit-averaged equilibrium**: Newton's method on the steady-state network
   equations (conduction + Gebhart radiation + sink) with the orbit-mean loads.
2. **Cheap spin-up**: the same FD network (same view factors, same held loads)
   stepped explicitly with a large stable step ``dt_spin`` (at most
   :data:`DT_SPIN_MAX` s and half the explicit stability limit, dividing the
   segment), orbit after orbit until the criterion holds for that scheme (at
   most ``max_spin_orbits``). At 5 s this costs ~1/50 of an HF orbit.
3. **HF orbits**: :meth:`PhysicsSolver.solve_orbit` at the file's ``dt`` from the
   spun-up state, repeated until the criterion holds for the HF model (at most
   ``max_hf_orbits``); the last HF orbit is the recording. Its residual is
   stored with the recording (and in the bag's metadata); a recording that did
   not meet the criterion is still written but flagged (``periodic: false``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
import time

import numpy as np

from thermal_piml_ros.common.constants import SIGMA
from thermal_piml_ros.geometry.mesh import node_mesh, radiating_areas
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.embedded_model import PhysicsSolver, T_STABILITY_FLOOR
from thermal_piml_ros.physics.network import (conduction_matrix, material_table, max_stable_dt,
                                              stability_rows)
from thermal_piml_ros.radiation.gebhart import gebhart_conductances
from thermal_piml_ros.training.bags import OrbitRecording

TOL_K = 0.05             # periodicity criterion, K
DT_SPIN_MAX = 5.0        # s, largest step of the cheap spin-up scheme
MAX_SPIN_ORBITS = 60
MAX_HF_ORBITS = 6


def _precompute():
    from thermal_piml_ros.radiation import cache as precompute
    return precompute


@dataclass(frozen=True)
class OrbitPlan:
    """Time grid of one recorded orbit."""

    period_s: float          # Keplerian period
    n_records: int           # M
    segment_steps: int       # explicit steps per record
    segment_s: float         # record cadence actually used, s

    @property
    def angles_deg(self) -> np.ndarray:
        return np.arange(self.n_records) * 360.0 / self.n_records

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(self.n_records) * self.segment_s


def orbit_plan(sc: Spacecraft, cadence_s: float) -> OrbitPlan:
    cadence_s = float(cadence_s)
    if not math.isfinite(cadence_s) or cadence_s <= 0:
        raise ValueError(f'--cadence must be > 0 s, got {cadence_s:g}')
    period = orbit_period_s(sc.environment)
    if cadence_s > period / 2:
        raise ValueError(f'--cadence {cadence_s:g} s is longer than half the orbit period '
                         f'({period:.0f} s)')
    m = max(2, int(round(period / cadence_s)))
    dt = sc.solver.dt
    steps = max(1, int(round(period / m / dt)))
    return OrbitPlan(period_s=period, n_records=m, segment_steps=steps, segment_s=steps * dt)


def orbit_loads(sc: Spacecraft, beta_deg: float, angles_deg) -> tuple:
    """Return (loads (M, N) W, eclipse (M,) bool) at the given orbit angles."""
    ol = _precompute().orbit_loads(sc, float(beta_deg), np.asarray(angles_deg, float))
    return np.asarray(ol.loads_W, float), np.asarray(ol.eclipse, bool)


# ----------------------------------------------------------------------------- numpy network

@dataclass(frozen=True, eq=False)
class DenseNetwork:
    """
    The HF network in numpy, dense (external, SPEC section 4) order.

    power(T) = Q - K T + sigma (R T^4 - rowsum(R) T^4) + sigma R_space (T_sink^4 - T^4)
    with the conduction matrix K, the Gebhart conductances R, R_space (m^2).
    """

    K: np.ndarray
    R: np.ndarray
    R_space: np.ndarray
    capacity: np.ndarray
    T_sink: float

    @classmethod
    def of(cls, hf: PhysicsSolver) -> 'DenseNetwork':
        sc = hf.sc
        nod = sc.dense_nodalization
        mesh = node_mesh(sc, nod)
        mats = material_table(sc)
        m = mesh.material_of
        F, F_space = (np.asarray(x, float) for x in hf.view_factors)
        R, R_space = gebhart_conductances(F, F_space, radiating_areas(sc, nod),
                                          mats.emissivity[m])
        cap = mats.density[m] * mats.specific_heat[m] * mats.thickness[m] * mesh.areas
        return cls(K=conduction_matrix(sc, nod), R=R, R_space=R_space, capacity=cap,
                   T_sink=float(sc.solver.sink_temperature))

    def power(self, T: np.ndarray, Q: np.ndarray) -> np.ndarray:
        T4 = T ** 4
        rad = self.R @ T4 - self.R.sum(axis=1) * T4 + self.R_space * (self.T_sink ** 4 - T4)
        return Q - self.K @ T + SIGMA * rad

    def jacobian(self, T: np.ndarray) -> np.ndarray:
        T3 = 4.0 * T ** 3
        J = -self.K + SIGMA * self.R * T3[None, :]
        J[np.diag_indices_from(J)] -= SIGMA * (self.R.sum(axis=1) + self.R_space) * T3
        return J


def equilibrium(netw: DenseNetwork, Q_mean: np.ndarray, T_guess: float = 280.0,
                iters: int = 60) -> np.ndarray:
    """
    Steady-state dense temperatures under constant loads Q_mean, Newton's method.

    Nodes that can neither radiate nor conduct (a lone perfect reflector) keep
    ``T_guess``. Result clipped to [1, 3000] K.
    """
    Q = np.asarray(Q_mean, float)
    T = np.full(len(Q), float(T_guess))
    for _ in range(iters):
        P = netw.power(T, Q)
        J = netw.jacobian(T)
        J[np.diag_indices_from(J)] -= 1e-12 * (1.0 + np.abs(np.diag(J)))  # isolated nodes
        try:
            dT = np.linalg.solve(J, -P)
        except np.linalg.LinAlgError:
            dT = np.linalg.lstsq(J, -P, rcond=None)[0]
        dT = np.clip(np.nan_to_num(dT), -0.5 * T, 0.5 * T)                 # damped
        T = np.clip(T + dT, 1.0, 3000.0)
        if np.max(np.abs(dT)) < 1e-6:
            break
    return T


# ----------------------------------------------------------------------------- simulation

@dataclass
class SimInfo:
    spin_orbits: int = 0
    spin_residual_k: float = float('nan')
    dt_spin_s: float = float('nan')
    hf_orbits: int = 0
    residual_k: float = float('nan')
    periodic: bool = False
    seconds: dict = field(default_factory=dict)


def spin_up_solver(hf: PhysicsSolver, plan: OrbitPlan, T_max: float) -> PhysicsSolver:
    """Return the same network at the largest convenient stable explicit step (<= DT_SPIN_MAX)."""
    sc = hf.sc
    net = hf.network(sc.dense_nodalization, 'fixed')
    limit = max_stable_dt(stability_rows(net.op), max(T_max, T_STABILITY_FLOOR))
    target = min(DT_SPIN_MAX, 0.5 * limit, plan.segment_s)
    m = max(1, int(math.ceil(plan.segment_s / target - 1e-9)))
    dt_spin = plan.segment_s / m
    if dt_spin <= sc.solver.dt * (1 + 1e-9):
        return hf
    fast_sc = dataclasses.replace(sc, solver=dataclasses.replace(sc.solver, dt=dt_spin))
    return PhysicsSolver(fast_sc, view_factors=hf.view_factors, rad_dtype=hf.rad_dtype)


def simulate_orbit(hf: PhysicsSolver, beta_deg: float, orbit_number: int, cadence_s: float = 60.0,
                   tol_k: float = TOL_K, max_spin_orbits: int = MAX_SPIN_ORBITS,
                   max_hf_orbits: int = MAX_HF_ORBITS, loads=None) -> tuple:
    """
    Spin up to the periodic steady state and record one HF orbit.

    Returns (OrbitRecording, SimInfo). ``loads``: optional precomputed
    (loads (M, N), eclipse (M,)) at ``orbit_plan(...).angles_deg``.
    """
    sc = hf.sc
    plan = orbit_plan(sc, cadence_s)
    info = SimInfo()
    t = time.perf_counter()
    Q, ecl = orbit_loads(sc, beta_deg, plan.angles_deg) if loads is None else loads
    info.seconds['loads'] = time.perf_counter() - t

    t = time.perf_counter()
    T0 = equilibrium(DenseNetwork.of(hf), Q.mean(axis=0))
    info.seconds['equilibrium'] = time.perf_counter() - t

    t = time.perf_counter()
    fast = spin_up_solver(hf, plan, float(T0.max()) + 100.0)
    info.dt_spin_s = fast.sc.solver.dt
    if fast is not hf:
        for k in range(max_spin_orbits):
            T_end = fast.solve_orbit(T0, Q, segment_s=plan.segment_s)[-1]
            info.spin_orbits = k + 1
            info.spin_residual_k = float(np.max(np.abs(T_end - T0)))
            T0 = T_end
            if info.spin_residual_k < tol_k:
                break
    info.seconds['spin_up'] = time.perf_counter() - t

    t = time.perf_counter()
    for k in range(max_hf_orbits):
        seq = hf.solve_orbit(T0, Q, segment_s=plan.segment_s)
        info.hf_orbits = k + 1
        info.residual_k = float(np.max(np.abs(seq[-1] - T0)))
        states = np.concatenate([T0[None, :], seq[:-1]], axis=0)
        T0 = seq[-1]
        if info.residual_k < tol_k:
            info.periodic = True
            break
    info.seconds['hf'] = time.perf_counter() - t

    rec = OrbitRecording(
        time_s=plan.time_s, temperatures_k=states, loads_w=Q, orbit_angle_deg=plan.angles_deg,
        eclipse=ecl, orbit_number=int(orbit_number), beta_deg=float(beta_deg),
        surface_names=sc.surface_names, nodalization=list(sc.dense_nodalization), model='hf',
        custom={'spacecraft_sha256': sc.sha256, 'spacecraft_name': sc.name,
                'orbit_number': int(orbit_number), 'beta_deg': float(beta_deg),
                'cadence_s': plan.segment_s, 'period_s': plan.period_s,
                'dt_s': sc.solver.dt, 'periodicity_tol_k': tol_k,
                'periodicity_residual_k': info.residual_k, 'periodic': info.periodic,
                'spin_orbits': info.spin_orbits, 'dt_spin_s': info.dt_spin_s,
                'hf_orbits': info.hf_orbits, 'source': 'thermal_piml_ros generate (HF FD model)'})
    return rec, info


def beta_schedule(n_orbits: int, beta_max: float) -> np.ndarray:
    """Orbit k (0-based) at beta = beta_max * k / (n_orbits - 1) (one orbit: beta 0)."""
    if n_orbits < 1:
        raise ValueError(f'--orbits must be >= 1, got {n_orbits}')
    if not math.isfinite(beta_max) or not 0.0 <= beta_max <= 90.0:
        raise ValueError(f'--beta-max must be within [0, 90] deg, got {beta_max:g}')
    if n_orbits == 1:
        return np.zeros(1)
    return beta_max * np.arange(n_orbits) / (n_orbits - 1)
