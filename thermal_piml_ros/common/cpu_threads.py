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
Process-wide CPU thread settings of the numeric libraries, applied by the entry points.

A prediction interleaves small numpy/scipy matrix work (resampling, assembling
the network of a new nodalization) with XLA computations and a small torch
forward pass. With their default thread pools these contend: OpenBLAS workers
spin while XLA's are busy. On the 2-core development machine a first prediction
at a new nodalization (``thermal-piml bench``: ``piml_new_nodalization_ms``) took
15.8 ms with the default pools and 6.9-9.2 ms with one BLAS thread; in a
development script with more nodes on the large surfaces the gap was 44 ms
against 8 ms, and inside the loaded
node it set the p99 latency (docs/ros_node.md). The entry points (the
``thermal-piml`` CLI and the ``thermal_estimator`` node) therefore run BLAS
single-threaded; the heavy numerics run in XLA, which keeps its own pool.
Library users who import the package keep their own settings.
"""
from __future__ import annotations

import torch

_LIMITS = []


def limit_blas_threads(n: int = 1) -> None:
    """
    Limit numpy/scipy's BLAS and LAPACK pools to ``n`` threads for this process, once.

    Later calls (e.g. the CLI's ``main`` run again in one process) do nothing.
    """
    if _LIMITS:
        return
    import numpy  # noqa: F401 -- threadpoolctl limits the libraries loaded so far:
    import scipy.linalg  # noqa: F401 -- numpy's and scipy's OpenBLAS builds are separate
    from threadpoolctl import threadpool_limits
    _LIMITS.append(threadpool_limits(limits=n, user_api='blas'))   # keep the limit alive


def single_threaded_torch() -> None:
    """
    Use one torch thread: per-sample inference is latency-bound.

    More threads only contend with the JAX solver's threads on a loaded machine (measured
    0.08 ms vs 30 ms per forward pass).
    """
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
