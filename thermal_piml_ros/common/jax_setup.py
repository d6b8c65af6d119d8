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
The package's JAX settings, applied in one place.

:func:`configure_jax` runs in
:class:`~thermal_piml_ros.physics.embedded_model.PhysicsSolver`, through which every
prediction, training step and benchmark of every entry point passes (the console script's
commands, the node), in the node's ``main`` and in the test conftest. Importing a module
changes no global JAX setting, and a command that computes nothing (``--help``, a cache
hit of ``precompute``) does not import JAX.
"""
from __future__ import annotations

_DONE = False


def configure_jax() -> None:
    """
    float64 arrays, and CPU computations dispatched on the calling thread (idempotent).

    * ``jax_enable_x64``: temperatures are float64 (the explicit solver, the JAX-PyTorch
      bridge's float64 tensors, the featurizer).
    * ``jax_cpu_enable_async_dispatch=False``: a prediction is a chain of small dispatches
      (featurizer, solve) whose hand-offs to XLA's worker thread cost more than they
      overlap (medians of 300 predictions, flag off -> on: piml-a 1.5 -> 1.3 ms,
      lf 0.9 -> 0.5 ms).
    """
    global _DONE
    if _DONE:
        return
    import jax
    jax.config.update('jax_enable_x64', True)
    jax.config.update('jax_cpu_enable_async_dispatch', False)
    _DONE = True
