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
The interface every prediction model implements.

Dense initial temperatures and loads in, dense temperatures after the horizon out
(SPEC sections 4, 10).
"""
from __future__ import annotations

from dataclasses import dataclass
import time

import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.embedded_model import PhysicsSolver, surface_stats


@dataclass
class Prediction:
    model: str
    temperatures_K: np.ndarray          # (N_dense,)
    nodalization: tuple                 # nodes per dimension, per surface
    compute_time_s: float

    def surface_stats(self, sc: Spacecraft):
        return surface_stats(sc, self.temperatures_K)

    def as_dict(self, sc: Spacecraft) -> dict:
        return {'model': self.model, 'surface_names': sc.surface_names,
                'nodalization': [int(n) for n in self.nodalization],
                'temperatures_K': [float(t) for t in self.temperatures_K],
                'compute_time_s': float(self.compute_time_s)}


class ThermalModel:
    """Base class: subclasses implement :meth:`predict_batch`."""

    name = 'model'

    def __init__(self, physics: PhysicsSolver):
        self.physics = physics
        self.sc = physics.sc

    def predict_batch(self, T0, Q, horizon_s=None):
        """(B, N) x (B, N) -> ((B, N) dense temperatures, list of B nodalizations)."""
        raise NotImplementedError

    def predict(self, T0, Q, horizon_s=None) -> Prediction:
        t = time.perf_counter()
        T, nods = self.predict_batch(np.asarray(T0, float)[None], np.asarray(Q, float)[None],
                                     horizon_s)
        return Prediction(self.name, np.asarray(T[0]), tuple(int(n) for n in nods[0]),
                          time.perf_counter() - t)

    def warm_up(self) -> None:
        """Compile what a first prediction would compile."""
        N = self.sc.n_dense
        self.predict(np.full(N, DEFAULT_TEMPERATURE_K), np.zeros(N), None)
