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
Predictions that arrive together, served together.

The ``predict`` batcher of the node's :class:`~.request_pool.RequestPool`, and the
compute budget of a request.

:meth:`PredictionBatcher.batch_key` groups prepared requests by the model that answers
and the step count. :meth:`PredictionBatcher.__call__` serves one group:

* PIML models: the requests whose chosen nodalizations fall in one padding bucket are
  solved as one batch (:class:`~thermal_piml_ros.physics.batch_solver.BatchSolver`,
  one compiled rollout per bucket and batch size; the answers are those of single
  requests, bit for bit on this CPU, tested to 1e-9 K). Only shapes compiled
  beforehand are batched (:meth:`warm_up` + :meth:`compile_wanted`, at node start
  before the service appears); a group of a shape not compiled yet is served request
  by request, so that no request waits for a compilation (``compile_on_demand``: and
  its shape is compiled in the background, :meth:`start`; off by default: compiling
  while serving slowed a loaded 2-core node).
* HF / LF / persistence / ANN: not batched (key None), each request goes to the next
  free worker, so they run in parallel. A stacked (B, N) rollout of the one HF/LF
  operator is no faster on this CPU than B single ones (4 x hf 50 s: 32 ms either way)
  and differs from them by up to 8e-7 K (float32 radiation term), so it is not used.

:class:`ComputeBudget` estimates a request's cost (steps x nodes x the measured seconds
per node-step) and refuses one above ``max_compute_s`` with a message that says so.
"""
from __future__ import annotations

import logging
import threading
import time

import numpy as np

from thermal_piml_ros.estimation.model_set import bucket_nodalizations, ModelSet
from thermal_piml_ros.estimation.prediction_service import (finish_prediction, PreparedPrediction,
                                                            solve_prepared)
from thermal_piml_ros.models.names import PIML_MODELS
from thermal_piml_ros.physics.batch_solver import batch_shape, BatchSolver
from thermal_piml_ros.physics.explicit_solver import bucket_size

log = logging.getLogger(__name__)


class PredictionBatcher:
    """The ``predict`` batcher (see the module docstring)."""

    def __init__(self, models: ModelSet, max_batch: int = 4, compile_on_demand: bool = False):
        self.models = models
        self.compile_on_demand = compile_on_demand
        self.sc = models.physics.sc
        self.max_batch = int(max_batch)
        self._warm: set = set()          # (model name, bucket, padded size, steps) compiled
        self._wanted: list = []
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = None

    def batch_key(self, prep: PreparedPrediction):
        """Return the key; requests with one key may be solved together (None: never batched)."""
        name = self.models.in_use(prep.name)
        if name not in PIML_MODELS:
            return None          # served by whichever worker is free, in parallel
        return (name, self.models.physics.n_steps(prep.horizon_s))

    # ------------------------------------------------------------------ serving
    def __call__(self, preps: list) -> list:
        name = self.models.in_use(preps[0].name)
        if name not in PIML_MODELS or len(preps) == 1:
            return [_solve_one(self.models, p) for p in preps]
        mdl = preps[0].model
        steps = self.models.physics.n_steps(preps[0].horizon_s)
        results: list = [None] * len(preps)
        try:
            nod, _ = mdl.choose(np.stack([p.T0 for p in preps]), np.stack([p.Q for p in preps]))
        except Exception as exc:     # noqa: BLE001 -- served one by one, each with its error
            log.debug('batch choose failed (%s); serving one by one', exc)
            return [_solve_one(self.models, p) for p in preps]
        groups: dict = {}
        for i, row in enumerate(nod):
            groups.setdefault(bucket_size(self.sc.node_total(tuple(int(n) for n in row))),
                              []).append(i)
        for bucket, idx in groups.items():
            shape = (name, bucket, batch_shape(len(idx)), steps)
            if len(idx) > 1 and shape in self._warm:
                t = time.perf_counter()
                try:
                    T, nods, decision = mdl.solve_batch(np.stack([preps[i].T0 for i in idx]),
                                                        np.stack([preps[i].Q for i in idx]),
                                                        preps[idx[0]].horizon_s)
                    notes = mdl.floor_notes(decision, len(idx))
                except Exception:   # noqa: BLE001 -- then each request gets its own answer
                    for i in idx:
                        results[i] = _solve_one(self.models, preps[i])
                    continue
                dt = time.perf_counter() - t
                for k, i in enumerate(idx):
                    try:
                        results[i] = finish_prediction(self.models, preps[i], T[k], nods[k], dt,
                                                       notes[k])
                    except Exception as exc:     # noqa: BLE001
                        results[i] = exc
            else:
                if len(idx) > 1 and self.compile_on_demand:
                    self.want(shape)
                for i in idx:
                    results[i] = _solve_one(self.models, preps[i])
        return results

    # ------------------------------------------------------------------ compiling
    def want(self, shape: tuple) -> None:
        """Compile ``shape`` = (model, bucket, padded size, steps) in the background."""
        with self._lock:
            if shape in self._warm or shape in self._wanted:
                return
            self._wanted.append(shape)
        self._wake.set()

    def warm_up(self, steps: int, models=PIML_MODELS, buckets=None) -> None:
        """
        Queue the batch shapes of ``steps`` for compilation.

        The shapes are those of the buckets the PIML models' checkpoints use most (or
        ``buckets``), at the batch sizes up to ``max_batch``.
        """
        for name in models:
            if name in self.models.fallback_reasons or name not in self.models.models:
                continue
            mdl = self.models.models[name]
            use = buckets
            if use is None:
                nods = getattr(mdl, 'nodalizations', [])[:32]
                use = sorted({bucket_size(self.sc.node_total(n)) for n in nods})
            for b in use:
                for size in sorted({batch_shape(k) for k in range(2, self.max_batch + 1)}):
                    self.want((name, b, size, int(steps)))

    def compile_wanted(self) -> float:
        """Compile every queued shape now, in the calling thread; returns seconds taken."""
        t = time.perf_counter()
        nods_of_bucket = {bucket_size(self.sc.node_total(n)): n
                          for n in bucket_nodalizations(self.sc)}
        while True:
            with self._lock:
                if not self._wanted:
                    break
                shape = self._wanted.pop(0)
            self.compile(shape, nods_of_bucket)
        return time.perf_counter() - t

    def start(self) -> None:
        """Start the background compile thread (low CPU priority)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._compile_loop, daemon=True,
                                            name='batch-warm-up')
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()

    def warm_shapes(self) -> set:
        with self._lock:
            return set(self._warm)

    def _compile_loop(self) -> None:
        _lower_priority()
        nods_of_bucket = {bucket_size(self.sc.node_total(n)): n
                          for n in bucket_nodalizations(self.sc)}
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            while not self._stop.is_set():
                with self._lock:
                    if not self._wanted:
                        break
                    shape = self._wanted.pop(0)
                self.compile(shape, nods_of_bucket)

    # A003: ``compile`` is the batcher's public method (its tests call it); the name stays.
    def compile(self, shape: tuple, nods_of_bucket: dict | None = None) -> None:  # noqa: A003
        """Compile one batch shape now (in the calling thread)."""
        name, bucket, size, steps = shape
        if nods_of_bucket is None:
            nods_of_bucket = {bucket_size(self.sc.node_total(n)): n
                              for n in bucket_nodalizations(self.sc)}
        nod = nods_of_bucket.get(bucket)
        mdl = self.models.models[name]
        if nod is not None:
            t = time.perf_counter()
            N = self.sc.n_dense
            solver = BatchSolver(self.models.physics, steps * self.sc.solver.dt,
                                 getattr(getattr(mdl, 'cfg', None), 'increment', True))
            solver.solve(np.full((size, N), 290.0), np.zeros((size, N)), [nod] * size)
            log.info('batch shape %s bucket %d x %d, %d steps compiled in %.1f s', name,
                     bucket, size, steps, time.perf_counter() - t)
        with self._lock:
            self._warm.add(shape)


def _solve_one(models: ModelSet, prep: PreparedPrediction):
    try:
        return solve_prepared(models, prep)
    except Exception as exc:     # noqa: BLE001 -- the request's own answer
        return exc


def _lower_priority() -> None:
    """Nice this thread (Linux: per thread) so that compiling yields to requests."""
    import os
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)
    except (AttributeError, OSError):
        pass


class ComputeBudget:
    """
    Refuses requests whose estimated compute time exceeds ``max_compute_s``.

    Estimate: steps x nodes of the model x ``seconds_per_node_step`` (measured once with
    :meth:`calibrate`); learned models count at their largest nodalization.
    """

    def __init__(self, models: ModelSet, max_compute_s: float,
                 seconds_per_node_step: float = 2e-8):
        self.models = models
        self.max_compute_s = float(max_compute_s)
        self.seconds_per_node_step = float(seconds_per_node_step)

    def calibrate(self, horizon_s: float = 100.0, repeats: int = 3) -> float:
        """
        Time hf solves of ``horizon_s`` and set the seconds per node-step.

        The time is the fastest of ``repeats`` solves.
        """
        sc = self.models.physics.sc
        mdl, _ = self.models.get('hf')
        T0 = np.full(sc.n_dense, 290.0)
        Q = np.zeros(sc.n_dense)
        mdl.predict(T0, Q, horizon_s)
        best = float('inf')
        for _ in range(max(1, repeats)):
            t = time.perf_counter()
            mdl.predict(T0, Q, horizon_s)
            best = min(best, time.perf_counter() - t)
        steps = self.models.physics.n_steps(horizon_s)
        self.seconds_per_node_step = best / (steps * sc.n_dense)
        return self.seconds_per_node_step

    def nodes(self, prep: PreparedPrediction, chosen: bool = True) -> int:
        """
        Return the number of nodes the request's solve runs on.

        The model's fixed nodalization, or for a PIML model the padding bucket of the
        nodalization it chooses for this request (``chosen=False``: its largest possible one,
        no network evaluation).
        """
        sc = self.models.physics.sc
        in_use = self.models.in_use(prep.name)
        if in_use == 'persistence':
            return 0
        mdl = self.models.models[in_use]
        nod = getattr(mdl, 'nodalization', None)
        if nod is not None:
            return int(sc.node_total(nod))
        if chosen and in_use in PIML_MODELS:
            pick, _ = mdl.choose(prep.T0[None], prep.Q[None])
            return bucket_size(sc.node_total(tuple(int(n) for n in pick[0])))
        return int(sc.node_total([sc.node_limits.max] * len(sc.surfaces)))

    def estimate_s(self, prep: PreparedPrediction, chosen: bool = True) -> float:
        steps = self.models.physics.n_steps(prep.horizon_s)
        return steps * self.nodes(prep, chosen) * self.seconds_per_node_step

    def check(self, prep: PreparedPrediction) -> None:
        """Raise ValueError (one line) when the request would cost more than the budget."""
        if self.max_compute_s <= 0 or \
                self.estimate_s(prep, chosen=False) <= self.max_compute_s:
            return               # within the budget even at the largest nodalization
        cost = self.estimate_s(prep)
        if cost > self.max_compute_s:
            name = self.models.in_use(prep.name)
            per_s = cost / prep.horizon_s
            raise ValueError(
                f'request refused: model {name} over horizon_s {prep.horizon_s:g} s would take '
                f'about {cost:.1f} s of compute, more than the node allows '
                f'(service.max_compute_s = {self.max_compute_s:g} s); ask a horizon up to '
                f'{self.max_compute_s / per_s:.0f} s or a cheaper model (lf, piml-a)')
