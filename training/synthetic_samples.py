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
Tiny self-made datasets for the tests (no ray tracing, seconds to build).

The real pipeline is ``thermal-piml generate -> reference -> dataset``
(:mod:`thermal_piml_ros.training.dataset_builder`). :func:`analytic_dataset` makes a dataset of the
same format directly:

* loads: a sun-like cosine on every 2D node with a smooth partial shadow;
* initial states: 250-320 K plus a smooth per-surface pattern;
* ``python`` targets: the HF solve (10 nodes) over the horizon with the loads held;
* ``td`` targets (a stand-in for the synthetic TD-format data): the HF solve of a
  perturbed spacecraft (emissivities x 1.04, conductivities x 1.3) plus a fixed
  per-surface offset -- a systematic difference an output shift can learn.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.training.dataset_format import Dataset

TD_OFFSETS_K = (0.8, -0.5, 0.3, 0.6, -0.9, 1.2, -1.5, -1.0, 2.0, -0.7, 0.9)


def perturbed(sc: Spacecraft) -> Spacecraft:
    mats = {k: dataclasses.replace(m, emissivity=min(1.0, m.emissivity * 1.04),
                                   conductivity=m.conductivity * 1.3)
            for k, m in sc.materials.items()}
    return dataclasses.replace(sc, materials=mats)


def analytic_dataset(physics: PhysicsSolver, n_orbits: int = 4, samples_per_orbit: int = 8,
                     sources=('python',), horizon_s: float | None = None,
                     seed: int = 0) -> Dataset:
    """
    Build a tiny dataset without ray tracing (for tests): smooth random fields.

    Loads: ``alpha * 1361 W/m^2 * node area * max(0, cos)`` for a sun direction that turns
    with the orbit angle, times a smooth per-surface modulation (a partial shadow);
    initial temperatures: 250-320 K plus a smooth per-surface pattern. Targets: the HF
    solve (``python``) or the perturbed-spacecraft HF solve plus per-surface offsets
    (``td``). Orbit k has beta = 90 k / (n_orbits - 1).
    """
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
    period = orbit_period_s(sc.environment)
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
            'sources': list(sources),
            'created_by': 'thermal_piml_ros.training.synthetic_samples.analytic_dataset',
            'n_dense': sc.n_dense, 'surface_names': sc.surface_names,
            'synthetic_td': 'td' in sources}
    return Dataset(**arrays, meta=meta)
