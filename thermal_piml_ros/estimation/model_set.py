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
Every model of :data:`~thermal_piml_ros.models.names.MODEL_NAMES`, built once and warmed up.

A learned model whose checkpoint is missing or corrupt is replaced by a physics
*fallback* model and the reason is kept (reported in ``/diagnostics``). The requests a
PIML model served by its physics floor (input outside its training data,
:mod:`thermal_piml_ros.models.piml`) are counted per model (:meth:`ModelSet.count_floor`,
also in ``/diagnostics``).
"""
from __future__ import annotations

import threading
import time
from typing import Callable, Mapping

import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.models.names import LEARNED_MODELS, MODEL_NAMES, PHYSICS_MODELS, PIML_MODELS
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import PhysicsSolver


def default_orbit_loads(sc: Spacecraft) -> Callable:
    """
    ``f(beta_deg, orbit_angle_deg) -> (loads_W (N,), in_eclipse)`` from the precompute module.

    Raises ValueError (one line) at call time when the module is not available.
    """
    def orbit_loads(beta_deg: float, orbit_angle_deg: float):
        try:
            from thermal_piml_ros.radiation.cache import loads_at
        except ImportError as exc:
            raise ValueError(f'orbit-derived loads are not available ({exc}); send loads_w '
                             f'explicitly') from None
        Q, eclipse = loads_at(sc, float(beta_deg), float(orbit_angle_deg))
        return np.asarray(Q, float), bool(eclipse)
    return orbit_loads


class ModelSet:
    """
    Every model of :data:`MODEL_NAMES`, each built and warmed up once.

    ``checkpoints`` maps learned model names to checkpoint paths (None: the
    loader's default). A learned model that cannot be built or warmed up is
    served by ``fallback`` (a physics model); :attr:`fallback_reasons` says why.
    """

    def __init__(self, physics: PhysicsSolver, checkpoints: Mapping[str, object] | None = None,
                 fallback: str = 'lf', factory: Callable = create_model, warm_up: bool = True,
                 warm_buckets: bool = True):
        if fallback not in PHYSICS_MODELS:
            raise ValueError(f'fallback model must be one of {", ".join(PHYSICS_MODELS)}, '
                             f'got {fallback!r}')
        self.physics = physics
        self.fallback = fallback
        self.models: dict = {}
        self.fallback_reasons: dict = {}
        self.warm_up_s: dict = {}
        self.floor_counts: dict = {}
        self._floor_lock = threading.Lock()
        checkpoints = dict(checkpoints or {})
        for name in PHYSICS_MODELS:
            self.models[name] = self._build(factory, name, None, warm_up)
        for name in LEARNED_MODELS:
            ckpt = checkpoints.get(name)
            try:
                self.models[name] = self._build(factory, name, ckpt, warm_up)
            except Exception as exc:   # noqa: BLE001 -- any loader failure means: fall back
                where = f'checkpoint {ckpt}: ' if ckpt else ''
                self.fallback_reasons[name] = f'{where}{one_line(exc)}'
                self.models[name] = self.models[fallback]
        if warm_up and warm_buckets and any(n in self.models and n not in self.fallback_reasons
                                            for n in PIML_MODELS):
            # Variable nodalizations run in padded buckets: compile every bucket now, so that
            # no request pays for a compile (documented in physics.py).
            t = time.perf_counter()
            physics.warm_up(padded=bucket_nodalizations(physics.sc))
            self.warm_up_s['padding buckets'] = time.perf_counter() - t

    def _build(self, factory, name, checkpoint, warm_up):
        model = factory(name, self.physics, checkpoint=checkpoint)
        if warm_up:
            t = time.perf_counter()
            try:
                model.warm_up()
            except ValueError:
                # A model bound to its trained horizon (ann) refuses the one-step warm-up:
                # warm it up at the spacecraft's horizon instead.
                sc = self.physics.sc
                model.predict(np.full(sc.n_dense, DEFAULT_TEMPERATURE_K), np.zeros(sc.n_dense),
                              sc.solver.horizon)
            self.warm_up_s[name] = time.perf_counter() - t
        return model

    def get(self, name: str):
        """(model, note) for ``name``; note is '' or says which fallback answers and why."""
        if name not in MODEL_NAMES:
            raise ValueError(f'unknown model {name!r} (choose from {", ".join(MODEL_NAMES)})')
        if name in self.fallback_reasons:
            return self.models[name], (f'{name} unavailable ({self.fallback_reasons[name]}); '
                                       f'answered by fallback model {self.fallback}')
        return self.models[name], ''

    def count_floor(self, name: str) -> None:
        """Count one request of model ``name`` served (at least in part) by its physics floor."""
        with self._floor_lock:
            self.floor_counts[name] = self.floor_counts.get(name, 0) + 1

    def floor_snapshot(self) -> dict:
        """Return {model: requests served by its physics floor} so far (a copy)."""
        with self._floor_lock:
            return dict(self.floor_counts)

    def floor_counts_of_served(self) -> dict:
        """Return {model: requests served by its floor} of every served PIML model with one."""
        counts = self.floor_snapshot()
        return {n: counts.get(n, 0) for n in PIML_MODELS if n not in self.fallback_reasons
                and getattr(self.models.get(n), 'novelty', None) is not None}

    def in_use(self, name: str) -> str:
        """Name of the model that actually answers for ``name``."""
        return self.fallback if name in self.fallback_reasons else name


def bucket_nodalizations(sc: Spacecraft) -> list:
    """
    Return one nodalization per reachable padding bucket, from the fewest nodes up.

    The buckets are those of the solver that variable-nodalization models can reach; each
    nodalization is within the node limits.
    """
    from thermal_piml_ros.physics.explicit_solver import BUCKETS, bucket_size
    lim = sc.node_limits
    out, seen = [], set()
    nod = [lim.min] * len(sc.surfaces)
    top = sc.node_total([lim.max] * len(sc.surfaces))
    targets = sorted({bucket_size(t) for t in (*BUCKETS, top) if t <= bucket_size(top)})
    for target in targets:
        # Grow the nodalization (largest step that stays within the bucket) into it.
        while bucket_size(sc.node_total(nod)) < target:
            steps = []
            for i in range(len(nod)):
                if nod[i] < lim.max:
                    trial = nod[:i] + [nod[i] + 1] + nod[i + 1:]
                    total = sc.node_total(trial)
                    if bucket_size(total) <= target:
                        steps.append((total, i))
            if not steps:
                break
            nod[max(steps)[1]] += 1
        b = bucket_size(sc.node_total(nod))
        if b == target and b not in seen:
            seen.add(b)
            out.append(tuple(nod))
    return out
