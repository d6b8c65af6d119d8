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
Training samples beyond the recorded orbits: perturbed starts and loads (``train --augment``).

The recorded orbits hold the spacecraft near its periodic orbit; a planner asks from
other states and with other loads. :func:`augment` adds ``n`` samples to the training
split of the python source, each drawn from one recorded training sample (seeded):

* kind 0, **state**: T0 plus a uniform offset in +-:data:`GLOBAL_OFFSET_K` and a
  per-surface offset in +-:data:`SURFACE_OFFSET_K`;
* kind 1, **dissipation**: loads plus 0-:data:`MAX_DISSIPATION_W` W on each of 1-2
  random surfaces, spread by area (an instrument or a heater);
* kind 2: both;
* and, with probability :data:`SWAP_PROBABILITY`, the orbit loads of another training
  sample (sunlit <-> eclipse: a load step), the extra dissipation kept.

States are clipped to [:data:`MIN_K`, :data:`MAX_K`]; the target is the embedded HF
solve over the horizon with the loads held (the python source's own target). Augmented
samples keep the orbit number, beta, angle and time of the sample they came from, so
they stay in the training split; the held-out orbits are not touched. The
out-of-distribution suite (:mod:`~.evaluation.ood`) is not drawn from: its starts are
uniform fields and periodic states of a held-out beta, its loads fixed ones.
The source ``td`` cannot be augmented here: its targets come from the reference solver.
"""
from __future__ import annotations

import numpy as np
from thermal_piml_ros.estimation.forecast import surface_weights
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.physical_bounds import check_loads, check_temperatures
from thermal_piml_ros.radiation.view_factors import node_surface
from thermal_piml_ros.training.dataset_format import ARRAYS, Dataset

GLOBAL_OFFSET_K = 40.0
SURFACE_OFFSET_K = 15.0
MAX_DISSIPATION_W = 25.0
SWAP_PROBABILITY = 0.3
MIN_K, MAX_K = 150.0, 420.0
SOURCE = 'python'


def perturbed_inputs(sc, T0: np.ndarray, Q: np.ndarray, swap_Q: np.ndarray,
                     rng: np.random.Generator) -> tuple:
    """
    Return (T0', Q', kinds, swapped) for samples T0, Q (n, N); ``swap_Q`` (n, N): other loads.

    The perturbations of the module docstring, drawn from ``rng``; ``kinds`` (n,) 0-2,
    ``swapped`` (n,) bool: the sample took ``swap_Q``.
    """
    n = len(T0)
    S = len(sc.surfaces)
    owner = node_surface(sc)
    W = surface_weights(sc)          # (S, N): a node's share of its surface's area
    T, L = np.array(T0, float), np.array(Q, float)
    extra = np.zeros_like(L)
    kinds = rng.integers(0, 3, n)
    swapped = np.zeros(n, bool)
    for i in range(n):
        if kinds[i] in (0, 2):
            T[i] += rng.uniform(-GLOBAL_OFFSET_K, GLOBAL_OFFSET_K) + \
                rng.uniform(-SURFACE_OFFSET_K, SURFACE_OFFSET_K, S)[owner]
        if kinds[i] in (1, 2):
            for j in rng.choice(S, int(rng.integers(1, 3)), replace=False):
                extra[i] += rng.uniform(0.0, MAX_DISSIPATION_W) * W[j]
        if rng.random() < SWAP_PROBABILITY:
            L[i], swapped[i] = swap_Q[i], True
    return np.clip(T, MIN_K, MAX_K), L + extra, kinds, swapped


def augment(ds: Dataset, physics: PhysicsSolver, n: int, seed: int = 0,
            progress=None) -> Dataset:
    """
    Return ``ds`` plus ``n`` augmented python training samples (module docstring).

    ValueError (one line) when ``n`` < 0 or ``ds`` has no python training samples.
    ``ds.meta['augmented']`` records what was added.
    """
    from thermal_piml_ros.training.dataset_builder import hf_targets
    n = int(n)
    if n < 0:
        raise ValueError(f'--augment must be >= 0 samples, got {n}')
    if n == 0:
        return ds
    sc = physics.sc
    base = np.flatnonzero((ds.source == SOURCE) & ds.is_train)
    if base.size == 0:
        raise ValueError(f'--augment: the dataset has no {SOURCE} training samples to '
                         'perturb')
    rng = np.random.default_rng(seed)
    pick = rng.choice(base, n, replace=True)
    swap = rng.choice(base, n, replace=True)
    T0, Q, _, _ = perturbed_inputs(sc, ds.T0[pick], ds.Q[pick], ds.Q[swap], rng)
    T0 = check_temperatures('augmented initial temperatures', T0, sc)
    Q = check_loads('augmented loads', Q, sc)
    target = check_temperatures('augmented targets', hf_targets(
        physics, T0, Q, sc.solver.horizon, progress=progress), sc)
    add = {'T0': T0, 'Q': Q, 'T_target': target}
    out = Dataset(*(np.concatenate([getattr(ds, k), add[k] if k in add else getattr(ds, k)[pick]])
                    for k in ARRAYS), meta=dict(ds.meta))
    out.meta['augmented'] = {'samples': n, 'seed': int(seed), 'source': SOURCE,
                             'module': __name__}
    return out
