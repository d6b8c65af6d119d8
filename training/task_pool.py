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
Work spread over processes: in-process, local spawned processes, or a dask cluster.

Each worker gets the spacecraft as YAML text and builds its
:class:`~thermal_piml_ros.physics.embedded_model.PhysicsSolver` once per process
(:func:`solver_for`); the view factors are computed once, beforehand, in the parent
(:func:`prepare_view_factors`), so workers only read the cache.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import pathlib
import sys
import threading

from thermal_piml_ros.common.io_utils import patched_environ
from thermal_piml_ros.geometry.spacecraft import SpacecraftError
from thermal_piml_ros.geometry.spacecraft_parser import (DEFAULT_SPACECRAFT, load_spacecraft,
                                                         parse_spacecraft)
import yaml


def progress(total: int, desc: str, unit: str):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=None,
                dynamic_ncols=True)


def spacecraft_text(path) -> tuple:
    """(yaml text, source name) of a spacecraft file (validated on load)."""
    p = pathlib.Path(path) if path else DEFAULT_SPACECRAFT
    try:
        return p.read_text(), str(p)
    except OSError as exc:
        raise SpacecraftError(f'spacecraft file {p}: {exc.strerror or exc}') from None


_LOCK = threading.Lock()
_CACHE: dict = {}


def spacecraft_from_text(text: str, source: str):
    """Return the spacecraft of a file's text (the file itself when it still has that text)."""
    if source and pathlib.Path(source).is_file() and pathlib.Path(source).read_text() == text:
        return load_spacecraft(source)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        raise SpacecraftError(f'spacecraft file {source}: not valid YAML') from None
    return parse_spacecraft(data, source=source, text=text)


def solver_for(text: str, source: str):
    """(Spacecraft, PhysicsSolver), built once per process (thread-safe)."""
    with _LOCK:
        key = (text, source)
        if key not in _CACHE:
            from thermal_piml_ros.physics.embedded_model import PhysicsSolver
            sc = spacecraft_from_text(text, source)
            _CACHE[key] = (sc, PhysicsSolver(sc))
        return _CACHE[key]


DASK_CONNECT_TIMEOUT_S = 5


def worker_env() -> dict:
    """
    Return a worker process's environment: one thread per worker (BLAS and XLA).

    Several workers share the cores, and multi-threaded small matrix products only
    contend (measured 1.5-5x slower).
    """
    xla = os.environ.get('XLA_FLAGS', '')
    if 'multi_thread_eigen' not in xla:
        xla = (xla + ' --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1').strip()
    return {'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
            'XLA_FLAGS': xla}


def run_tasks(fn, tasks: list, workers: int, scheduler: str | None, desc: str, on_result):
    """
    Run ``fn`` over ``tasks``: in-process, on local spawned processes, or on a dask cluster.

    In-process when workers = 1; the dask cluster is the one at ``scheduler``.
    ``on_result(result)`` runs here as results arrive.
    """
    bar = progress(len(tasks), desc, 'orbit')
    try:
        if scheduler:
            try:
                from distributed import Client, as_completed
            except ImportError:
                raise ValueError('--dask-scheduler needs dask.distributed installed') from None
            try:
                client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT_S)
            except Exception as exc:
                raise ValueError(f'--dask-scheduler {scheduler}: cannot connect '
                                 f'({type(exc).__name__}: {exc})') from None
            try:
                futures = client.map(fn, tasks, pure=False)
                for fut in as_completed(futures):
                    on_result(fut.result())
                    bar.update(1)
            finally:
                client.close()
        elif workers <= 1 or len(tasks) <= 1:
            for task in tasks:
                on_result(fn(task))
                bar.update(1)
        else:
            ctx = multiprocessing.get_context('spawn')
            # inherited by the spawned workers
            with patched_environ(worker_env()), \
                    cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)),
                                           mp_context=ctx) as pool:
                futures = [pool.submit(fn, task) for task in tasks]
                try:
                    for fut in cf.as_completed(futures):
                        on_result(fut.result())
                        bar.update(1)
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()


def default_workers(n_tasks: int) -> int:
    return max(1, min(os.cpu_count() or 1, n_tasks))


def prepare_view_factors(sc) -> None:
    """Compute (or load) the view factors here once, so workers only read the cache."""
    from thermal_piml_ros.radiation import cache as precompute
    precompute.view_factors(sc, progress=sys.stderr.isatty())


def check_stable(text: str, source: str) -> None:
    """Refuse an unstable explicit step here (one line), before any worker starts."""
    import numpy as np
    sc, hf = solver_for(text, source)
    hf.check_stable(hf.network(sc.dense_nodalization, 'fixed'), np.zeros(1))
