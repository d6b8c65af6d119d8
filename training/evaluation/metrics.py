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

"""Error metrics and timings of one model on a test set (per sample, per surface, overall)."""
from __future__ import annotations

from dataclasses import dataclass
import statistics
import time

import numpy as np

from thermal_piml_ros.models.base import ThermalModel
from thermal_piml_ros.training.dataset_format import Dataset

TIMING_SAMPLES = 20


@dataclass
class ModelResult:
    name: str
    pred: np.ndarray            # (S, N)
    nodes: np.ndarray           # (S, n_surfaces) int
    totals: np.ndarray          # (S,) node totals
    ms_per_sample: float

    def metrics(self, sc, target, orbit=None, in_range=None) -> dict:
        err = self.pred - target
        by = {name: float(np.mean(np.abs(err[:, sl])))
              for name, sl in zip(sc.surface_names, sc.dense_slices())}
        out = {'mae_K': float(np.mean(np.abs(err))),
               'rmse_K': float(np.sqrt(np.mean(err ** 2))),
               'mae_by_surface_K': by, 'median_nodes': float(np.median(self.totals)),
               'ms_per_sample': float(self.ms_per_sample)}
        if orbit is not None:
            out['mae_by_orbit_K'] = {str(int(o)): float(np.mean(np.abs(err[orbit == o])))
                                     for o in np.unique(orbit)}
        if in_range is not None and in_range.any():
            out['mae_in_training_beta_range_K'] = float(np.mean(np.abs(err[in_range])))
        return out


def time_model(model: ThermalModel, T0, Q, n: int = TIMING_SAMPLES) -> float:
    """
    Median wall time (ms) of one single-sample prediction, after warm-up.

    The warm-up predicts the same ``n`` samples once, so compiles and the one-time
    assembly of a nodalization's network (cached by the solver) are not timed.
    """
    k = min(n, len(T0))
    for i in range(k):
        model.predict(T0[i], Q[i])
    times = []
    for i in range(k):
        t = time.perf_counter()
        model.predict(T0[i], Q[i])
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def run_model(model: ThermalModel, test: Dataset, chunk: int = 256) -> ModelResult:
    sc = model.sc
    preds, nods = [], []
    for i in range(0, len(test), chunk):
        p, nod = model.predict_batch(test.T0[i:i + chunk], test.Q[i:i + chunk])
        preds.append(np.asarray(p))
        nods += [tuple(int(n) for n in r) for r in nod]
    nodes = np.array(nods, int)
    if model.name in ('ann', 'persistence'):     # no solver nodes
        totals = np.zeros(len(nodes))
    else:
        totals = np.array([sc.node_total(r) for r in nodes])
    ms = time_model(model, test.T0, test.Q)
    return ModelResult(model.name, np.concatenate(preds), nodes, totals, ms)
