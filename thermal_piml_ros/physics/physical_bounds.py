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
Physical bounds of a spacecraft's temperatures and loads.

The one validator of states, loads and model outputs that the CLI, the service and the
estimator share.

Bounds (all from the spacecraft file, so a hotter or colder design moves them):

* ``hot_equilibrium_k``: the radiative equilibrium of a one-sided flat plate in full sun
  with full albedo and Earth IR, made of the spacecraft's material with the highest
  absorptivity/emissivity ratio: ``T = ((a S (1 + albedo) + e E) / (e sigma)) ** 0.25``
  (emissivities below ``EMISSIVITY_FLOOR`` = 0.05 count as 0.05: such a surface is held
  by conduction, and the bound stays finite).
  No node under environment loads alone can be hotter in steady state; the default
  spacecraft gives about 382 K. A surface's constant ``dissipation`` (W, spread over its
  nodes) adds its flux per radiating area ``P / A`` to that plate's absorbed flux, made of
  the surface's own material; the hottest of these plates sets the bound.
* ``max_k = 2 * hot_equilibrium_k`` (about 764 K): the largest temperature accepted as a
  state (initial state, measurement, estimate) or returned by a model. A state above it is
  not a spacecraft in orbit (aluminium melts at 933 K).
* ``min_k = 0``: temperatures are absolute; a measurement below the sink temperature
  (``min_measurement_k``, 2.7 K by default) is not physical either.
* ``max_loads_w``: per dense node, the power the node radiates at ``max_k``
  (``e sigma A_rad max_k ** 4``, about 100 W for a default main-box node against 6.5 W
  of environment load at most) less the node's share of its surface's dissipation: a
  larger steady load would drive the node past ``max_k``.

:func:`check_prediction_inputs` and :func:`check_prediction_output` apply these to one
prediction: ``thermal-piml predict`` and the node's ``~/predict_temperatures`` both call them.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from thermal_piml_ros.common.constants import SIGMA
from thermal_piml_ros.geometry.mesh import radiating_areas
from thermal_piml_ros.geometry.spacecraft import Spacecraft

HOT_MARGIN = 2.0     # max_k = HOT_MARGIN * hot_equilibrium_k
EMISSIVITY_FLOOR = 0.05   # a polished metal; below it a surface sheds heat by conduction


@dataclass(frozen=True)
class PhysicalBounds:
    """The stated bounds of one spacecraft (see the module docstring)."""

    hot_equilibrium_k: float
    min_k: float
    max_k: float
    min_measurement_k: float
    max_loads_w: np.ndarray      # (n_dense,) W

    def describe(self) -> str:
        return (f'[{self.min_k:g}, {self.max_k:.1f}] K (twice the hot-case equilibrium '
                f'{self.hot_equilibrium_k:.1f} K)')


def _plate_equilibrium_k(sc: Spacecraft, material, flux_w_m2: float = 0.0) -> float:
    """
    Return the equilibrium of a one-sided plate of ``material`` in full sun.

    The plate gets full sun + albedo + Earth IR, plus an internal flux (W per m^2 of
    radiating area).
    """
    env = sc.environment
    e = max(material.emissivity, EMISSIVITY_FLOOR)
    q = material.absorptivity * env.solar_constant * (1.0 + env.albedo) + e * env.earth_ir
    return float(((q + flux_w_m2) / (e * SIGMA)) ** 0.25)


def dissipation_per_node_w(sc: Spacecraft, nodalization=None) -> np.ndarray:
    """
    Return (N,) each node's share of its surface's constant dissipation, W.

    As the solver spreads it: equally over the surface's nodes.
    """
    nod = sc.dense_nodalization if nodalization is None else nodalization
    counts = np.array([s.node_count(int(n)) for s, n in zip(sc.surfaces, nod)])
    return np.repeat(sc.dissipation_w() / counts, counts)


def hot_equilibrium_k(sc: Spacecraft) -> float:
    """
    Return the hottest plate equilibrium of the module docstring.

    Over every material without dissipation, and every dissipating surface's nodes with
    their flux.
    """
    best = max(_plate_equilibrium_k(sc, m) for m in sc.materials.values())
    if sc.dissipation:
        flux = dissipation_per_node_w(sc) / radiating_areas(sc, sc.dense_nodalization)
        for s, sl in zip(sc.surfaces, sc.dense_slices()):
            if flux[sl].size and flux[sl].max() > 0:
                best = max(best, _plate_equilibrium_k(sc, sc.material_of(s),
                                                      float(flux[sl].max())))
    return float(best)


@lru_cache(maxsize=16)
def physical_bounds(sc: Spacecraft) -> PhysicalBounds:
    """Return the bounds of ``sc`` (cached per spacecraft)."""
    t_hot = hot_equilibrium_k(sc)
    t_max = HOT_MARGIN * t_hot
    nod = sc.dense_nodalization
    eps = np.concatenate([np.full(s.node_count(n), max(sc.material_of(s).emissivity,
                                                       EMISSIVITY_FLOOR))
                          for s, n in zip(sc.surfaces, nod)])
    q_max = eps * SIGMA * radiating_areas(sc, nod) * t_max ** 4 - dissipation_per_node_w(sc)
    q_max.setflags(write=False)
    return PhysicalBounds(hot_equilibrium_k=t_hot, min_k=0.0, max_k=t_max,
                          min_measurement_k=float(sc.solver.sink_temperature),
                          max_loads_w=q_max)


def _first(mask: np.ndarray, n: int) -> int:
    return int(np.flatnonzero(mask.reshape(-1, n).any(0))[0])


def _dense(name: str, x, n: int) -> np.ndarray:
    """``x`` as a float array whose last axis has the ``n`` dense nodes."""
    x = np.asarray(x, dtype=float)
    if x.ndim < 1 or x.shape[-1] != n:
        raise ValueError(f'{name}: expected {n} values (one per dense node), '
                         f'got {x.shape[-1] if x.ndim else "a scalar"}')
    return x


def check_temperatures(name: str, T, sc: Spacecraft) -> np.ndarray:
    """
    Check that ``T`` (..., n_dense) in kelvin is finite and within the bounds.

    Otherwise raise ``ValueError`` naming ``name``, the first offending dense node and the
    bounds.
    """
    b = physical_bounds(sc)
    T = _dense(name, T, sc.n_dense)
    n = sc.n_dense
    bad = ~np.isfinite(T)
    if bad.any():
        raise ValueError(f'{name}: non-finite temperature at dense node {_first(bad, n)}')
    bad = (T < b.min_k) | (T > b.max_k)
    if bad.any():
        k = _first(bad, n)
        value = T.reshape(-1, n)[:, k]
        value = value[(value < b.min_k) | (value > b.max_k)][0]
        if value < 0:
            raise ValueError(f'{name}: negative kelvin temperature {value:.6g} K at dense node '
                             f'{k}')
        raise ValueError(f'{name}: non-physical temperature {value:.6g} K at dense node {k} '
                         f'(physical bounds {b.describe()})')
    return T


def check_loads(name: str, Q, sc: Spacecraft) -> np.ndarray:
    """``Q`` (..., n_dense) in W: finite, non-negative and at most ``max_loads_w`` per node."""
    b = physical_bounds(sc)
    Q = _dense(name, Q, sc.n_dense)
    n = sc.n_dense
    bad = ~np.isfinite(Q)
    if bad.any():
        raise ValueError(f'{name}: non-finite load at dense node {_first(bad, n)}')
    bad = Q < 0
    if bad.any():
        raise ValueError(f'{name}: negative load at dense node {_first(bad, n)}')
    bad = Q > b.max_loads_w
    if bad.any():
        k = _first(bad, n)
        raise ValueError(f'{name}: load {Q.reshape(-1, n)[:, k].max():.6g} W at dense node {k} '
                         f'exceeds its physical bound {b.max_loads_w[k]:.3g} W (the power it '
                         f'radiates at {b.max_k:.0f} K)')
    return Q


def check_prediction_inputs(T0, Q, sc: Spacecraft, *,
                            names=('initial_temperatures_k', 'loads_w')) -> tuple:
    """
    Return (T0, Q) of one prediction, checked.

    T0 by :func:`check_temperatures`, Q by :func:`check_loads` (the same rule for the CLI's
    ``predict`` and the node's service).
    """
    return check_temperatures(names[0], T0, sc), check_loads(names[1], Q, sc)


def check_prediction_output(model: str, T, sc: Spacecraft) -> np.ndarray:
    """
    Check a model's dense output by :func:`check_temperatures`.

    The CLI and the service call it before they report the output: a non-finite or
    non-physical prediction is an error, never a result.
    """
    try:
        return check_temperatures(f'model {model} output', T, sc)
    except ValueError as exc:
        raise ValueError(f'{exc}; prediction refused') from None
