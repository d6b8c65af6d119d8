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

"""The models an evaluation compares: shipped (or given) checkpoints and the physical baselines."""
from __future__ import annotations

import pathlib

import numpy as np

from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.models.base import ThermalModel
from thermal_piml_ros.models.checkpoints import default_checkpoint
from thermal_piml_ros.models.names import LEARNED_MODELS, MODEL_NAMES
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.batch_solver import BatchSolver
from thermal_piml_ros.physics.embedded_model import PhysicsSolver


class LfIncrementModel(ThermalModel):
    """3-node model with the increment output form (reference row, not a contract model)."""

    name = 'lf-increment'

    def __init__(self, physics: PhysicsSolver, n: int = 3):
        super().__init__(physics)
        lim = self.sc.node_limits
        self.nod = self.sc.uniform_nodalization(min(max(n, lim.min), lim.max))
        self._cache = {}

    def predict_batch(self, T0, Q, horizon_s=None):
        steps = self.physics.n_steps(horizon_s)
        if steps not in self._cache:
            self._cache[steps] = BatchSolver(self.physics, steps * self.sc.solver.dt, True)
        T0 = np.atleast_2d(T0)
        return self._cache[steps].solve(T0, np.atleast_2d(Q), [self.nod] * len(T0)), \
            [self.nod] * len(T0)


def build_models(physics: PhysicsSolver, source: str, checkpoints: dict | None = None,
                 models_dir=None):
    """
    {name: model} for every contract model that can be built; {name: reason} for the rest.

    Learned models come from ``checkpoints[name]`` or else the shipped file for ``source``
    (in ``models_dir`` when given, see
    :func:`thermal_piml_ros.models.checkpoints.default_checkpoint`).
    """
    checkpoints = dict(checkpoints or {})
    models, missing = {}, {}
    for name in MODEL_NAMES:
        ckpt = checkpoints.get(name)
        if ckpt is None and name in LEARNED_MODELS:
            ckpt = default_checkpoint(name, source, models_dir)
        try:
            models[name] = create_model(name, physics, checkpoint=ckpt)
        except (ValueError, OSError) as exc:
            missing[name] = one_line(exc)
    return models, missing


def residual_ann_checkpoint(source: str, models_dir=None) -> pathlib.Path:
    """
    Return the path of the residual ANN's checkpoint (the file may not be shipped).

    The ANN predicts T - T0 (a reference row beyond the paper).
    """
    name = f'ann_residual_{source}.pt'
    return pathlib.Path(models_dir) / name if models_dir else shipped('models', name)
