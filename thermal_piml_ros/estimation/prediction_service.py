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
The core of ``~/predict_temperatures`` (the node's service callback calls it).

:func:`run_prediction` validates one request, fills in the defaults (the node's default
model and horizon, the current estimate, orbit-derived loads) and predicts. Bad input
raises ``ValueError`` with a one-line message that names the field; inputs and the
model's output are checked against the spacecraft's physical bounds
(:mod:`thermal_piml_ros.physics.physical_bounds`, the same check as ``thermal-piml predict``).
A PIML request outside its model's training data is served by the physics floor
(:mod:`thermal_piml_ros.models.piml`); the response ``message`` says so and the
model set counts it (``/diagnostics``).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from thermal_piml_ros.common.validation import check_beta, check_orbit_angle
from thermal_piml_ros.estimation.model_set import ModelSet
from thermal_piml_ros.physics.embedded_model import MAX_HORIZON_S, PhysicsSolver, surface_stats
from thermal_piml_ros.physics.physical_bounds import (check_prediction_inputs,
                                                      check_prediction_output)


@dataclass
class PredictionResult:
    model: str                       # the model that answered (fallback model if any)
    temperatures_k: np.ndarray       # (N,)
    nodalization: tuple
    surface_min_k: list
    surface_max_k: list
    surface_mean_k: list
    compute_time_s: float
    message: str
    physics_floor: bool = False      # a PIML request served by its physics floor

    @property
    def bounds_regime(self) -> str:
        """Return the error-bound regime of the answer ('fallback' for the physics floor)."""
        return 'fallback' if self.physics_floor else 'learned'


def _dense(physics: PhysicsSolver, name: str, values, *, kelvin: bool) -> np.ndarray:
    x = np.asarray(values, dtype=float).reshape(-1)
    return physics.check_dense(name, x, kelvin=kelvin)


MAX_MODEL_NAME_CHARS = 32


def _model_name(model, default_model: str) -> str:
    """
    Return the requested model name (stripped; '' = the default).

    A long one is refused without being echoed.
    """
    name = model.strip() if isinstance(model, str) else model
    if isinstance(name, str) and len(name) > MAX_MODEL_NAME_CHARS:
        raise ValueError(f'model: a name of {len(name)} characters is not a model name '
                         f'(longer than {MAX_MODEL_NAME_CHARS})')
    return name or default_model


def _horizon(horizon_s) -> float:
    try:
        return float(horizon_s)
    except OverflowError:                  # an integer beyond the float range
        return math.inf
    except (TypeError, ValueError):
        raise ValueError(f'horizon_s must be a number, got {type(horizon_s).__name__}') from None


def _check_inputs(physics: PhysicsSolver, T0, Q, T0_given: bool, Q_given: bool) -> tuple:
    """Check the inputs by the one validator of the CLI and node (physics.physical_bounds)."""
    return check_prediction_inputs(T0, Q, physics.sc, names=(
        'initial_temperatures_k' if T0_given else 'current estimate',
        'loads_w' if Q_given else 'orbit loads'))


def _check_output(models: ModelSet, name: str, T) -> np.ndarray:
    """Check the model's output (finite, within the physical bounds) before it is returned."""
    return check_prediction_output(models.in_use(name), np.asarray(T, float), models.physics.sc)


@dataclass
class PreparedPrediction:
    """A validated request with its defaults filled in, ready to be solved."""

    name: str                        # the requested model (after the default)
    model: object                    # the ThermalModel that answers (fallback if any)
    note: str                        # '' or the fallback note
    T0: np.ndarray                   # (N,) K
    Q: np.ndarray                    # (N,) W
    horizon_s: float


def prepare_prediction(models: ModelSet, *, model: str, horizon_s: float,
                       initial_temperatures_k, loads_w, beta_deg: float,
                       orbit_angle_deg: float, default_model: str, default_horizon_s: float,
                       current_estimate: Callable, orbit_loads: Callable) -> PreparedPrediction:
    """Validate one request and fill in its defaults (see :func:`run_prediction`)."""
    physics = models.physics
    name = _model_name(model, default_model)
    mdl, note = models.get(name)
    h = _horizon(horizon_s)
    if not math.isfinite(h) or h < 0 or h > MAX_HORIZON_S:
        raise ValueError(f'horizon_s must be within (0, {MAX_HORIZON_S:g}] s '
                         f'(0 = node default {default_horizon_s:g} s), got {horizon_s!r}')
    h = h or float(default_horizon_s)
    if len(initial_temperatures_k) == 0:
        T0 = np.array(current_estimate(), dtype=float)
    else:
        T0 = _dense(physics, 'initial_temperatures_k', initial_temperatures_k, kelvin=True)
    if len(loads_w) == 0:
        Q = np.asarray(orbit_loads(check_beta(beta_deg), check_orbit_angle(orbit_angle_deg))[0],
                       float)
    else:
        Q = _dense(physics, 'loads_w', loads_w, kelvin=False)
    T0, Q = _check_inputs(physics, T0, Q, len(initial_temperatures_k) > 0, len(loads_w) > 0)
    return PreparedPrediction(name, mdl, note, T0, Q, h)


def finish_prediction(models: ModelSet, prep: PreparedPrediction, temperatures_k,
                      nodalization, compute_time_s: float,
                      floor: str = '') -> PredictionResult:
    """
    Check a solved request and build its result.

    ``floor``: the PIML model's physics-floor note of this solve ('' when none served it).
    """
    T = _check_output(models, prep.name, temperatures_k)
    mins, maxs, means = surface_stats(models.physics.sc, T)
    if floor:
        models.count_floor(models.in_use(prep.name))
    return PredictionResult(model=models.in_use(prep.name), temperatures_k=T,
                            nodalization=tuple(int(n) for n in nodalization),
                            surface_min_k=mins, surface_max_k=maxs, surface_mean_k=means,
                            compute_time_s=float(compute_time_s),
                            message='; '.join(m for m in (prep.note, floor) if m) or 'ok',
                            physics_floor=bool(floor))


def solve_prepared(models: ModelSet, prep: PreparedPrediction) -> PredictionResult:
    """Solve one prepared request."""
    pred = prep.model.predict(prep.T0, prep.Q, prep.horizon_s)
    return finish_prediction(models, prep, pred.temperatures_K, pred.nodalization,
                             pred.compute_time_s, getattr(pred, 'floor_note', ''))


def run_prediction(models: ModelSet, **request) -> PredictionResult:
    """
    Serve one prediction request (SPEC section 8 semantics).

    Keyword arguments (those of :func:`prepare_prediction`):
      model: a name of MODEL_NAMES, or '' for ``default_model``.
      horizon_s: seconds ahead, 0 for ``default_horizon_s``.
      initial_temperatures_k: (N,) dense K, or empty for ``current_estimate()``.
      loads_w: (N,) dense W, or empty for ``orbit_loads(beta_deg, orbit_angle_deg)[0]``.
      current_estimate: () -> (N,) the estimator's current dense temperatures.
      orbit_loads: (beta_deg, orbit_angle_deg) -> ((N,) loads W, in_eclipse).

    Raises ValueError with a one-line message naming the bad field.
    """
    return solve_prepared(models, prepare_prediction(models, **request))
