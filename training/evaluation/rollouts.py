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

"""Chained predictions along a held-out orbit (the full-orbit rollout of the report)."""
from __future__ import annotations

import numpy as np

from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.training.dataset_format import Dataset


def pick_orbit(test: Dataset, beta: float = 45.0) -> int:
    """Pick the held-out orbit whose beta is nearest to ``beta``."""
    orbits = np.unique(test.orbit)
    betas = np.array([test.beta_deg[test.orbit == o][0] for o in orbits])
    return int(orbits[np.argmin(np.abs(betas - beta))])


def orbit_rollout(physics: PhysicsSolver, models: dict, test: Dataset, orbit: int,
                  max_steps: int | None = None) -> dict | None:
    """
    Chain 50 s predictions over one orbit from the orbit's first sample; truth: HF rollout.

    Returns {'time_s': (M,), 'truth': (M, N), name: (M, N) predictions} or None when the
    orbit loads cannot be computed.
    """
    from thermal_piml_ros.geometry.orbit import orbit_period_s
    from thermal_piml_ros.radiation.cache import orbit_loads
    sc = physics.sc
    sel = np.flatnonzero(test.orbit == orbit)
    first = sel[np.argmin(test.time_s[sel])]
    beta = float(test.beta_deg[first])
    period = orbit_period_s(sc.environment)
    h = sc.solver.horizon
    m = int(period // h) if max_steps is None else min(int(period // h), max_steps)
    angles = (float(test.orbit_angle_deg[first]) + np.arange(m) * h / period * 360.0) % 360.0
    Q_seq = np.asarray(orbit_loads(sc, beta, angles).loads_W)
    T0 = test.T0[first]
    truth = physics.solve_orbit(T0, Q_seq, segment_s=h)
    out = {'time_s': (np.arange(m) + 1) * h, 'truth': truth, 'beta_deg': beta, 'orbit': orbit}
    for name, model in models.items():
        if name == 'hf':
            continue
        T = T0.copy()
        seq = []
        for k in range(m):
            T = np.asarray(model.predict_batch(T[None], Q_seq[k][None])[0][0])
            seq.append(T)
        out[name] = np.array(seq)
    return out
