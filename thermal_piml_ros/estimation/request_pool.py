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
A bounded compute pool for service requests, batching requests that arrive together.

The node's service callbacks validate a request and hand it to :meth:`RequestPool.run`
``(kind, fn, request, batch_key)``. At most ``workers`` (one per core) computations run at
once; a request beyond them waits in a bounded queue, whose length the node's executor
threads exceed, so the estimator's timer and inputs always find a free one. ``workers``
threads take the queued requests in order. When a *batcher* is registered for a kind,
a worker takes every queued request of that kind with the same ``batch_key`` (up to
``max_batch``, waiting ``gather_s`` for more to arrive) and serves them with one
``batcher(requests)`` call; each result (or exception) goes to its own future. The queue
is bounded: beyond ``max_pending`` waiting requests, :meth:`submit` refuses with
:class:`PoolBusy` (a ValueError, one line). Any service may be routed through it (the
forecast service as ``kind='forecast'``).

**In the caller's thread.** :meth:`run` computes a request in the calling thread when a
compute slot is free and nothing is queued (no batch to join): the same bound of
``workers`` computations at once, without the two thread hand-offs of a queued request.

**Lanes.** ``kind_limits`` caps how many workers may serve one kind at once: the node
lets forecasts (tens to hundreds of ms each) take at most ``workers - 1`` workers, so a
prediction (under 1 ms of compute) never waits behind forecasts for a free worker. A
worker skips the queued items of a kind at its cap and takes the oldest other one (the
skipped items keep their place).
"""
from __future__ import annotations

import collections
import concurrent.futures
from dataclasses import dataclass, field
import os
import threading
import time
from typing import Callable


class PoolBusy(ValueError):
    """The pool's queue is full: the request is refused (try again later)."""


def default_workers() -> int:
    """
    Return the number of compute threads: one per core of this process.

    The solves run in XLA, outside the GIL. The estimator does not need a core of its own,
    only a free executor thread: its propagation takes a few ms per tick, which the OS
    scheduler grants it among the workers (measured: ~/thermal_state at its rate under six
    longest requests).
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else \
        (os.cpu_count() or 1)
    return max(1, cores)


@dataclass
class _Item:
    kind: str
    fn: Callable
    request: object
    batch_key: object
    future: concurrent.futures.Future
    queued_at: float = field(default_factory=time.perf_counter)


@dataclass
class PoolStats:
    submitted: int = 0
    refused: int = 0
    completed: int = 0
    batches: int = 0              # batcher calls with more than one request
    batched_requests: int = 0     # requests served in those calls
    largest_batch: int = 0


class RequestPool:
    """``workers`` threads serving queued requests; see the module docstring."""

    def __init__(self, workers: int | None = None, max_pending: int = 64, max_batch: int = 4,
                 gather_s: float = 0.0, name: str = 'request-pool',
                 kind_limits: dict | None = None):
        self.workers = default_workers() if workers is None else int(workers)
        if self.workers < 1 or max_pending < 1 or max_batch < 1 or not gather_s >= 0:
            raise ValueError('request pool: workers, max_pending and max_batch must be >= 1, '
                             'gather_s >= 0')
        self.kind_limits = {k: int(v) for k, v in (kind_limits or {}).items()}
        if any(v < 1 for v in self.kind_limits.values()):
            raise ValueError(f'request pool: kind_limits must be >= 1, got {kind_limits}')
        self._running: collections.Counter = collections.Counter()
        self._active = 0              # computations in progress: workers' and callers'
        self.max_pending = int(max_pending)
        self.max_batch = int(max_batch)
        self.gather_s = float(gather_s)
        self.stats = PoolStats()
        self._batchers: dict = {}
        self._queue: collections.deque = collections.deque()
        self._cond = threading.Condition()
        self._closed = False
        self._threads = [threading.Thread(target=self._run, name=f'{name}-{i}', daemon=True)
                         for i in range(self.workers)]
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------ API
    def register_batcher(self, kind: str, batcher: Callable) -> None:
        """
        Register ``batcher(requests) -> results`` for the requests of ``kind``.

        It serves the requests of ``kind`` that share a batch key: one result per request; an
        Exception instance fails only its own request.
        """
        self._batchers[kind] = batcher

    def submit(self, kind: str, fn: Callable, request, batch_key=None
               ) -> concurrent.futures.Future:
        """
        Queue ``fn(request)`` (or a batch of ``kind``/``batch_key``); return its result's Future.

        Raises PoolBusy when ``max_pending`` requests are already waiting.
        """
        future: concurrent.futures.Future = concurrent.futures.Future()
        with self._cond:
            if self._closed:
                raise PoolBusy('the node is shutting down')
            if len(self._queue) >= self.max_pending:
                self.stats.refused += 1
                raise PoolBusy(f'server busy: {len(self._queue)} requests already queued '
                               f'(limit {self.max_pending}); try again later')
            self._queue.append(_Item(kind, fn, request, batch_key, future))
            self.stats.submitted += 1
            self._cond.notify()
        return future

    def run(self, kind: str, fn: Callable, request, batch_key=None):
        """
        Return ``fn(request)`` (or its batch's result); raise what it raised or PoolBusy.

        Computed here when a slot is free, nothing is queued and the request could not
        join a batch; else queued as by :meth:`submit` and waited for.
        """
        batchable = kind in self._batchers and batch_key is not None and self.max_batch > 1
        with self._cond:
            here = (not self._closed and not batchable and not self._queue and
                    self._active < self.workers and self._below_cap(kind))
            if here:
                self._active += 1
                self._running[kind] += 1
                self.stats.submitted += 1
        if not here:
            return self.submit(kind, fn, request, batch_key).result()
        try:
            result = self._serve(kind, fn, [request], batch_key)[0]
            if isinstance(result, BaseException):
                raise result
            return result
        finally:
            with self._cond:
                self._active -= 1
                self._running[kind] -= 1
                self.stats.completed += 1
                self._cond.notify_all()

    def pending(self) -> int:
        with self._cond:
            return len(self._queue)

    def shutdown(self, timeout_s: float = 1.0) -> None:
        """Refuse new work, fail what is still queued, let running work finish."""
        with self._cond:
            self._closed = True
            left = list(self._queue)
            self._queue.clear()
            self._cond.notify_all()
        for item in left:
            item.future.set_exception(PoolBusy('the node is shutting down'))
        end = time.monotonic() + timeout_s
        for t in self._threads:
            t.join(max(0.0, end - time.monotonic()))

    # ------------------------------------------------------------------ workers
    def _below_cap(self, kind: str) -> bool:
        cap = self.kind_limits.get(kind)
        return cap is None or self._running[kind] < cap

    def _eligible(self):
        """Return the oldest queued item whose kind is below its lane cap (or None)."""
        if self._active >= self.workers:        # every slot taken (callers run some)
            return None
        for item in self._queue:
            if self._below_cap(item.kind):
                return item
        return None

    def _take(self) -> list | None:
        """Take the next item and, for a batchable kind, the queued items batched with it."""
        with self._cond:
            while not self._closed and (first := self._eligible()) is None:
                self._cond.wait()
            if self._closed:
                return None
            self._queue.remove(first)
            self._running[first.kind] += 1
            self._active += 1
            if first.kind not in self._batchers or first.batch_key is None:
                return [first]
            batch = [first]
            end = time.perf_counter() + self.gather_s
            while True:
                for item in list(self._queue):
                    if len(batch) >= self.max_batch:
                        break
                    if item.kind == first.kind and item.batch_key == first.batch_key:
                        self._queue.remove(item)
                        batch.append(item)
                left = end - time.perf_counter()
                if len(batch) >= self.max_batch or left <= 0 or self._closed:
                    return batch
                self._cond.wait(left)

    def _serve(self, kind: str, fn: Callable, requests: list, batch_key) -> list:
        """
        Return one result or exception per request.

        By the kind's batcher when it has one and a batch key is given, else ``fn`` of the
        one request.
        """
        if kind not in self._batchers or batch_key is None:
            return [_call(fn, requests[0])]
        results = _call(self._batchers[kind], requests)
        if isinstance(results, BaseException):
            return [results] * len(requests)
        if len(results) != len(requests):
            return [RuntimeError('batcher returned the wrong number of results')] * len(requests)
        return list(results)

    def _run(self) -> None:
        while True:
            batch = self._take()
            if batch is None:
                return
            live = [it for it in batch if it.future.set_running_or_notify_cancel()]
            if not live:
                with self._cond:
                    self._running[batch[0].kind] -= 1
                    self._active -= 1
                    self._cond.notify_all()
                continue
            try:
                first = live[0]
                results = self._serve(first.kind, first.fn, [it.request for it in live],
                                      first.batch_key)
            except BaseException as exc:     # noqa: BLE001 -- a worker never dies
                results = [exc] * len(live)
            with self._cond:
                self._running[batch[0].kind] -= 1
                self._active -= 1
                self._cond.notify_all()             # a capped kind may run again
                self.stats.completed += len(live)
                if len(live) > 1:
                    self.stats.batches += 1
                    self.stats.batched_requests += len(live)
                    self.stats.largest_batch = max(self.stats.largest_batch, len(live))
            for item, res in zip(live, results):
                if isinstance(res, BaseException):
                    item.future.set_exception(res)
                else:
                    item.future.set_result(res)


def _call(fn, arg):
    try:
        return fn(arg)
    except Exception as exc:     # noqa: BLE001 -- the exception is the request's answer
        return exc
