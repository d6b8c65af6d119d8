"""Small self-made datasets for developing and testing the learned models.

The real pipeline is ``thermal-piml generate -> reference -> dataset``
(:mod:`training.dataset_builder`). This module makes a dataset of the same
format directly, in seconds, for the tests and tiny presets:

* loads: ray-traced orbit loads (:func:`thermal_piml_ros.precompute.orbit_loads`,
  falling back to :func:`environment_loads.load_components` on a coarse ray
  count when the precompute cache is not available);
* initial states: an HF orbit rollout (:meth:`PhysicsSolver.solve_orbit`) from
  a uniform start, spun up for ``spin_orbits`` orbits;
* ``python`` targets: the HF solve (10 nodes) over the horizon with the loads held;
* ``td`` targets (stand-in for the reference solver's synthetic TD-format data,
  used only where that data is not available): the HF solve of a perturbed
  spacecraft (emissivities x 1.04, conductivities x 1.3) plus a fixed
  per-surface offset -- a systematic difference an output shift can learn.
"""
from __future__ import annotations

import dataclasses
import numpy as np

from thermal_piml_ros.physics import PhysicsSolver
from thermal_piml_ros.spacecraft import Spacecraft

from .dataset_format import Dataset

TD_OFFSETS_K = (0.8, -0.5, 0.3, 0.6, -0.9, 1.2, -1.5, -1.0, 2.0, -0.7, 0.9)


def _period_s(sc: Spacecraft) -> float:
    from thermal_piml_ros.orbit import orbit_period_s
    return orbit_period_s(sc.environment)


def orbit_loads(sc: Spacecraft, beta_deg: float, angles_deg, vf=None) -> np.ndarray:
    """(M, N_d) absorbed loads, W."""
    try:
        from thermal_piml_ros.precompute import orbit_loads as precomputed
    except ImportError:
        precomputed = None
    if precomputed is not None and vf is None:
        return np.asarray(precomputed(sc, float(beta_deg), np.asarray(angles_deg)).loads_W)
    from thermal_piml_ros.environment_loads import load_components
    return np.asarray(load_components(sc, vf, beta_deg, angles_deg).total)


def dev_view_factors(sc: Spacecraft, n_rays: int = 512):
    """Coarse ray-traced view factors (only when the precompute cache is unavailable)."""
    from thermal_piml_ros.viewfactors import compute_view_factors
    return compute_view_factors(sc, n_rays=n_rays, seed=0)


def make_physics(sc: Spacecraft, n_rays: int = 512):
    """(PhysicsSolver, view-factor data or None) for ``sc``."""
    try:
        from thermal_piml_ros import precompute  # noqa: F401
        return PhysicsSolver(sc), None
    except ImportError:
        vf = dev_view_factors(sc, n_rays)
        return PhysicsSolver(sc, view_factors=(vf.F, vf.F_space)), vf


def perturbed(sc: Spacecraft) -> Spacecraft:
    mats = {k: dataclasses.replace(m, emissivity=min(1.0, m.emissivity * 1.04),
                                   conductivity=m.conductivity * 1.3)
            for k, m in sc.materials.items()}
    return dataclasses.replace(sc, materials=mats)


def make_dataset(physics: PhysicsSolver, n_orbits: int = 4, samples_per_orbit: int = 24,
                 beta_max: float = 90.0, sources=('python',), spin_orbits: int = 2,
                 vf=None, seed: int = 0) -> Dataset:
    """Orbits k = 0..n_orbits-1 at beta = beta_max k / (n_orbits - 1); even k train, odd test."""
    sc = physics.sc
    rng = np.random.default_rng(seed)
    period = _period_s(sc)
    horizon = sc.solver.horizon
    M = max(4, int(round(period / horizon)))             # load segments of ~one horizon
    seg = round(period / M / sc.solver.dt) * sc.solver.dt
    td_physics = None
    if 'td' in sources:
        td_physics = PhysicsSolver(perturbed(sc), view_factors=physics.view_factors)
    offsets = np.zeros(sc.n_dense)
    for s, sl in enumerate(sc.dense_slices()):
        offsets[sl] = TD_OFFSETS_K[s % len(TD_OFFSETS_K)]
    cols = {k: [] for k in ('T0', 'Q', 'T_target', 'orbit', 'beta_deg', 'orbit_angle_deg',
                            'time_s', 'source')}
    betas = beta_max * np.arange(n_orbits) / max(1, n_orbits - 1)
    for k, beta in enumerate(betas):
        angles = np.arange(M) * 360.0 / M
        Qs = orbit_loads(sc, beta, angles, vf)
        T = np.full(sc.n_dense, 280.0)
        for _ in range(spin_orbits):
            states = physics.solve_orbit(T, Qs, segment_s=seg)
            T = states[-1]
        states = np.concatenate([T[None], physics.solve_orbit(T, Qs, segment_s=seg)[:-1]])
        # sample times: random points inside segments (state advanced from the segment start)
        picks = np.sort(rng.choice(M, size=min(samples_per_orbit, M), replace=False))
        for src in sources:
            T0 = states[picks]
            Q = Qs[picks]
            if src == 'python':
                target = physics.solve(T0, Q, sc.dense_nodalization, layout='fixed')
            else:
                target = td_physics.solve(T0, Q, sc.dense_nodalization, layout='fixed') + offsets
            n = len(picks)
            cols['T0'].append(T0)
            cols['Q'].append(Q)
            cols['T_target'].append(target)
            cols['orbit'].append(np.full(n, k))
            cols['beta_deg'].append(np.full(n, beta))
            cols['orbit_angle_deg'].append(angles[picks])
            cols['time_s'].append(angles[picks] / 360.0 * period)
            cols['source'].append(np.full(n, src))
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    meta = {'spacecraft_sha256': sc.sha256, 'spacecraft_name': sc.name, 'horizon_s': horizon,
            'sources': list(sources), 'created_by': 'training.synthetic_samples',
            'n_dense': sc.n_dense, 'surface_names': sc.surface_names,
            'synthetic_td': 'td' in sources, 'segments_per_orbit': M,
            'note': 'development dataset (HF truth); td = perturbed HF + per-surface offsets'}
    return Dataset(**arrays, meta=meta)


def analytic_dataset(physics: PhysicsSolver, n_orbits: int = 4, samples_per_orbit: int = 8,
                     sources=('python',), horizon_s: float | None = None,
                     seed: int = 0) -> Dataset:
    """A tiny dataset without ray tracing (for tests): smooth random fields.

    Loads: ``alpha * 1361 W/m^2 * node area * max(0, cos)`` for a sun direction that turns
    with the orbit angle, times a smooth per-surface modulation (a partial shadow);
    initial temperatures: 250-320 K plus a smooth per-surface pattern. Targets: the HF
    solve (``python``) or the perturbed-spacecraft HF solve plus per-surface offsets
    (``td``). Orbit k has beta = 90 k / (n_orbits - 1).
    """
    from thermal_piml_ros.mesh import dense_mesh
    sc = physics.sc
    rng = np.random.default_rng(seed)
    mesh = dense_mesh(sc)
    alpha = np.array([sc.materials[s.material].absorptivity for s in sc.surfaces])
    normals = np.zeros((sc.n_dense, 3))
    for s, (surface, sl) in enumerate(zip(sc.surfaces, sc.dense_slices())):
        normals[sl] = surface.normal if surface.is_2d else 0.0
    pos = mesh.positions
    td_physics = None
    if 'td' in sources:
        td_physics = PhysicsSolver(perturbed(sc), view_factors=physics.view_factors)
    offsets = np.zeros(sc.n_dense)
    for s, sl in enumerate(sc.dense_slices()):
        offsets[sl] = TD_OFFSETS_K[s % len(TD_OFFSETS_K)]
    cols = {k: [] for k in ('T0', 'Q', 'T_target', 'orbit', 'beta_deg', 'orbit_angle_deg',
                            'time_s', 'source')}
    period = _period_s(sc)
    for k in range(n_orbits):
        beta = 90.0 * k / max(1, n_orbits - 1)
        ang = np.sort(rng.uniform(0, 360, samples_per_orbit))
        th = np.radians(ang)
        b = np.radians(beta)
        sun = np.stack([-np.cos(b) * np.sin(th), np.full_like(th, np.sin(b)),
                        -np.cos(b) * np.cos(th)], axis=1)
        cos = np.clip(sun @ normals.T, 0.0, None)
        cos[:, np.linalg.norm(normals, axis=1) == 0] = 0.5
        shade = 0.5 + 0.5 * np.tanh((pos @ rng.normal(size=(3, samples_per_orbit))).T * 6.0)
        Q = alpha[mesh.surface_of] * 1361.0 * mesh.areas * cos * shade
        T0 = (rng.uniform(250, 320, (samples_per_orbit, 1))
              + 8.0 * np.sin(pos @ rng.normal(size=(3, samples_per_orbit)) * 4.0).T)
        for src in sources:
            if src == 'python':
                target = physics.solve(T0, Q, sc.dense_nodalization, horizon_s, layout='fixed')
            else:
                target = td_physics.solve(T0, Q, sc.dense_nodalization, horizon_s,
                                          layout='fixed') + offsets
            cols['T0'].append(T0)
            cols['Q'].append(Q)
            cols['T_target'].append(target)
            cols['orbit'].append(np.full(samples_per_orbit, k))
            cols['beta_deg'].append(np.full(samples_per_orbit, beta))
            cols['orbit_angle_deg'].append(ang)
            cols['time_s'].append(ang / 360.0 * period)
            cols['source'].append(np.full(samples_per_orbit, src))
    arrays = {key: np.concatenate(v) for key, v in cols.items()}
    meta = {'spacecraft_sha256': sc.sha256, 'spacecraft_name': sc.name,
            'horizon_s': sc.solver.horizon if horizon_s is None else horizon_s,
            'sources': list(sources), 'created_by': 'training.synthetic_samples.analytic',
            'n_dense': sc.n_dense, 'surface_names': sc.surface_names,
            'synthetic_td': 'td' in sources}
    return Dataset(**arrays, meta=meta)


__all__ = ['make_dataset', 'analytic_dataset', 'make_physics', 'orbit_loads', 'perturbed']
