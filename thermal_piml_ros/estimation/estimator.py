"""The thermal state estimator (no ROS): :class:`ThermalEstimator`, the dense estimate.

The node (:mod:`thermal_piml_ros.node.estimator_node`) propagates it on a timer and
corrects it with every measurement; it is plain Python and tested without ROS.

Estimator method
----------------

State: dense temperatures ``T`` (N,) in kelvin and their covariance, one full block per
surface (:mod:`.covariance`; ``P`` is its diagonal, the per-node variance in K^2).

*Propagation.* :meth:`ThermalEstimator.propagate_to` advances the estimate to
a time ``t`` (the node's clock: ROS time, or simulated time with
``use_sim_time``) with a model (default ``hf``, the dense explicit FD solver)
and the current loads, in whole solver steps ``dt``; the remainder of the
interval is carried to the next call, so the estimate never drifts against
the clock. The loads are, in this order of preference: the latest
``ThermalLoads`` message if it is younger than ``input_timeout_s``; otherwise
the loads of the latest ``OrbitState``, re-evaluated at the orbit angle
propagated to ``t`` (``angle + 360 deg * (t - t_msg) / period`` of the circular
orbit); otherwise the last known loads (zeros at start). The covariance grows by
``process_noise_k2_per_s * elapsed * rho`` (capped). A clock that goes backwards
(a simulation restart) or jumps by more than ``max_gap_s`` re-anchors the
estimate in time without integrating over the jump.

*Physical bounds* (:func:`~thermal_piml_ros.physics.physical_bounds.physical_bounds`):
loads above a node's ``max_loads_w`` (or negative, non-finite) are refused and counted;
a propagation is *divergent* when the model raises, or returns a non-finite or negative
temperature, or one above ``DIVERGENCE_FACTOR * max_k``: the estimate then stays at the
last good estimate (the one before that propagation), counted in ``resets`` with the
reason in ``last_error``. Nodes of an accepted propagation outside
``[min_measurement_k, max_k]`` are clamped to those bounds (counted in ``clamps``).
The estimate therefore always lies within the physical bounds.

*Correction.* Each point measurement ``z`` of dense node ``k`` (variance ``R``) must be
a temperature within ``[min_measurement_k, max_k]`` (else refused and counted). It is a
scalar Kalman update of the surface's covariance block in the Joseph form
(:meth:`SurfaceCovariance.update`): ``S = P_kk + R``, gains ``P_jk / S``,
``T_j += gain_j (z - T_k)``; nodes of other surfaces do not move. The *innovation
gate* (``innovation_gate_sigma``, default 5) refuses a reading with
``|z - T_k| > gate * sqrt(S)``. So that a true change larger than the gate is not
locked out, ``reacquire_count`` consecutive gated readings of one sensor that agree
with each other (spread at most ``2 gate sqrt(R)``) are believed: the surface's
covariance grows by ``y^2 rho`` (``y``: the innovation) and the last one is applied, so
the sensor node and, by ``rho``, its neighbours move to it (counted in ``reacquired``).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.validation import check_beta, check_orbit_angle
from thermal_piml_ros.estimation.covariance import SurfaceCovariance
from thermal_piml_ros.estimation.model_set import default_orbit_loads
from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.embedded_model import surface_stats
from thermal_piml_ros.physics.physical_bounds import (check_loads, check_temperatures,
                                                      physical_bounds)

DIVERGENCE_FACTOR = 2.0     # a propagated node above this times max_k: divergent, not clamped
FRAME_INDEX = re.compile(r'0|[1-9][0-9]{0,8}')   # ASCII digits, no sign, '_' or leading zero


@dataclass
class EstimatorConfig:
    """Tuning of :class:`ThermalEstimator` (see the module docstring)."""

    process_noise_k2_per_s: float = 0.05
    initial_variance_k2: float = 25.0
    measurement_variance_k2: float = 0.25    # used when a message's variance is 0 (unknown)
    correlation_length_m: float = 0.15
    innovation_gate_sigma: float = 5.0       # 0: no gating
    reacquire_count: int = 5                 # consistent gated readings that are believed
    input_timeout_s: float = 5.0             # loads older than this give way to orbit loads
    max_gap_s: float = 600.0                 # longer clock jumps re-anchor without integrating
    max_variance_k2: float = 1.0e4
    min_variance_k2: float = 1.0e-6


@dataclass
class OrbitFix:
    """The latest orbit state: where the spacecraft was at ``stamp_s``."""

    stamp_s: float
    orbit_number: int
    beta_deg: float
    orbit_angle_deg: float
    in_eclipse: bool


@dataclass
class EstimatorCounters:
    propagations: int = 0
    steps: int = 0
    measurements: int = 0
    rejected_measurements: int = 0    # all refused readings (frame, bounds, variance, gate)
    rejected_frames: int = 0
    rejected_bounds: int = 0          # readings outside the physical bounds (or NaN / inf)
    rejected_gate: int = 0            # readings refused by the innovation gate
    reacquired: int = 0               # gated runs of one sensor that were believed
    rejected_loads: int = 0
    rejected_orbit: int = 0
    clamps: int = 0                   # propagations whose result was clamped to the bounds
    resets: int = 0                   # divergent propagations (estimate kept at last good)
    clock_resets: int = 0
    gap_skips: int = 0
    last_error: str = ''
    errors: int = 0                   # propagation errors (= resets)


class ThermalEstimator:
    """Dense temperature estimate, propagated with a model and corrected by point sensors.

    Not thread-safe: the caller serialises access (the node holds a lock).

    Args:
      sc: the spacecraft.
      model: object with ``predict(T0 (N,), Q (N,), horizon_s) -> Prediction``.
      config: :class:`EstimatorConfig`.
      initial_temperature_k: uniform initial estimate, K (within the physical bounds).
      orbit_loads: (beta_deg, orbit_angle_deg) -> ((N,) loads W, in_eclipse); default
        from the precompute module.
      positions: (N, 3) dense node centres (default: the spacecraft's dense mesh).
    """

    def __init__(self, sc: Spacecraft, model, config: EstimatorConfig | None = None,
                 initial_temperature_k: float = DEFAULT_TEMPERATURE_K,
                 orbit_loads: Callable | None = None, positions: np.ndarray | None = None):
        self.sc = sc
        self.model = model
        self.config = config or EstimatorConfig()
        self.bounds = physical_bounds(sc)
        self.n = sc.n_dense
        self.dt = float(sc.solver.dt)
        self.orbit_loads = orbit_loads or default_orbit_loads(sc)
        self.period_s = orbit_period_s(sc.environment)
        if positions is None:
            positions = dense_mesh(sc).positions
        self.positions = np.asarray(positions, float)
        self.slices = sc.dense_slices()
        self.surface_names = list(sc.surface_names)
        self.counters = EstimatorCounters()
        self.T = self._check_state(np.full(self.n, float(initial_temperature_k)),
                                   'initial_temperature_k')
        cfg = self.config
        self.cov = SurfaceCovariance(self.positions, self.slices, cfg.initial_variance_k2,
                                     cfg.correlation_length_m, cfg.min_variance_k2,
                                     cfg.max_variance_k2)
        self.Q = np.zeros(self.n)
        self.nodalization = tuple(sc.dense_nodalization)
        self.time_s: float | None = None       # clock time the estimate refers to
        self._carry_s = 0.0
        self.loads_stamp_s: float | None = None
        self.orbit: OrbitFix | None = None
        self._orbit_Q: np.ndarray | None = None
        self.last_measurement_s: float | None = None
        self.loads_source = 'none'
        self._gated: dict = {}                 # node -> consecutive gated readings (K)

    @property
    def P(self) -> np.ndarray:
        """(N,) variance of every node, K^2 (the diagonal of the covariance)."""
        return self.cov.diagonal()

    # ------------------------------------------------------------------ inputs
    def _check_state(self, T, what: str) -> np.ndarray:
        """A dense state within [min_measurement_k, max_k] (ValueError otherwise)."""
        T = check_temperatures(what, np.asarray(T, float).reshape(-1), self.sc)
        b = self.bounds
        if np.any(T < b.min_measurement_k):
            k = int(np.argmin(T))
            raise ValueError(f'{what}: {T[k]:.6g} K at dense node {k} is below the sink '
                             f'temperature {b.min_measurement_k:g} K')
        return T.copy()

    def reset(self, temperatures_k=None, time_s: float | None = None) -> None:
        """Restart the estimate (uniform initial value unless given) at ``time_s``."""
        if temperatures_k is not None:
            self.T = self._check_state(temperatures_k, 'temperatures')
        cfg = self.config
        self.cov.reset(cfg.initial_variance_k2, cfg.correlation_length_m)
        self._gated.clear()
        self.time_s = time_s
        self._carry_s = 0.0

    def set_loads(self, loads_w, stamp_s: float) -> None:
        """Dense absorbed loads (W) received at clock time ``stamp_s``; loads outside the
        physical bounds raise ValueError and are counted in ``rejected_loads``."""
        try:
            Q = check_loads('loads_w', np.asarray(loads_w, float).reshape(-1), self.sc)
        except ValueError:
            self.counters.rejected_loads += 1
            raise
        self.Q = Q.copy()
        self.loads_stamp_s = float(stamp_s)
        self.loads_source = 'loads'

    def check_orbit(self, beta_deg: float, orbit_angle_deg: float) -> tuple:
        """Validated (beta, orbit angle in [0, 360)) in degrees; raises ValueError and
        counts it in ``rejected_orbit``."""
        try:
            return check_beta(beta_deg), check_orbit_angle(orbit_angle_deg)
        except (ValueError, TypeError, OverflowError) as exc:
            self.counters.rejected_orbit += 1
            raise ValueError(one_line(exc)) from None

    def set_orbit(self, beta_deg: float, orbit_angle_deg: float, stamp_s: float,
                  orbit_number: int = 0, in_eclipse: bool = False, loads_w=None) -> None:
        """Orbit state at clock time ``stamp_s``.

        ``loads_w``: its loads if already evaluated (``orbit_loads(beta, angle)[0]``);
        otherwise they are evaluated here (slow on the first call for a new beta).
        """
        b, a = self.check_orbit(beta_deg, orbit_angle_deg)
        Q = self.orbit_loads(b, a)[0] if loads_w is None else loads_w
        try:
            self._orbit_Q = check_loads('orbit loads', np.asarray(Q, float), self.sc)
        except ValueError:
            self.counters.rejected_orbit += 1
            raise
        self.orbit = OrbitFix(float(stamp_s), int(orbit_number), b, a, bool(in_eclipse))

    def orbit_angle_at(self, t_s: float) -> float:
        """Orbit angle (deg) of the latest orbit state propagated to clock time ``t_s``."""
        if self.orbit is None:
            raise ValueError('no orbit state received')
        return (self.orbit.orbit_angle_deg
                + 360.0 * (t_s - self.orbit.stamp_s) / self.period_s) % 360.0

    def loads_at(self, t_s: float) -> tuple:
        """(loads (N,), source) used to propagate at clock time ``t_s``."""
        fresh = (self.loads_stamp_s is not None
                 and t_s - self.loads_stamp_s <= self.config.input_timeout_s)
        if fresh or self.orbit is None:
            return self.Q, ('loads' if fresh else ('held' if self.loads_stamp_s else 'none'))
        if t_s == self.orbit.stamp_s and self._orbit_Q is not None:
            Q = self._orbit_Q
        else:
            Q = np.asarray(self.orbit_loads(self.orbit.beta_deg, self.orbit_angle_at(t_s))[0],
                           float)
        self.Q = Q
        return Q, 'orbit'

    def last_input_s(self) -> float | None:
        """Clock time of the latest loads, orbit or measurement input (None: none yet)."""
        stamps = [s for s in (self.loads_stamp_s,
                              self.orbit.stamp_s if self.orbit else None,
                              self.last_measurement_s) if s is not None]
        return max(stamps) if stamps else None

    # ------------------------------------------------------------------ propagation
    def propagate_to(self, t_s: float) -> int:
        """Advance the estimate to clock time ``t_s`` (s); returns the solver steps taken.

        A divergent propagation (module docstring) leaves the estimate at the last good
        one and is counted (``resets``, ``errors``, ``last_error``); it does not raise.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f'clock time {t_s!r} is not finite')
        if self.time_s is None:
            self.time_s = t_s
            return 0
        gap = t_s - self.time_s
        cfg = self.config
        if gap < 0:
            self.counters.clock_resets += 1
            self.time_s, self._carry_s = t_s, 0.0
            return 0
        if gap > cfg.max_gap_s:
            self.counters.gap_skips += 1
            self._grow_variance(gap)
            self.time_s, self._carry_s = t_s, 0.0
            return 0
        total = gap + self._carry_s
        n = int(math.floor(total / self.dt + 1e-9))
        self._carry_s = max(total - n * self.dt, 0.0)
        self.time_s = t_s
        if n > 0:
            Q, self.loads_source = self.loads_at(t_s)
            try:
                pred = self.model.predict(self.T, Q, n * self.dt)
                T = self._accept_propagation(pred.temperatures_K)
            except (ValueError, ArithmeticError, RuntimeError) as exc:
                self.counters.resets += 1
                self.counters.errors += 1
                self.counters.last_error = one_line(exc)
            else:
                self.T = T
                self.nodalization = tuple(int(k) for k in pred.nodalization)
                self.counters.propagations += 1
                self.counters.steps += n
        self._grow_variance(gap)
        return n

    def _accept_propagation(self, T) -> np.ndarray:
        """The propagated state clamped to the bounds; ValueError when it is divergent."""
        b = self.bounds
        T = np.asarray(T, float).reshape(-1)
        if T.shape != (self.n,):
            raise ValueError(f'propagation returned {T.size} values, expected {self.n}')
        if not np.all(np.isfinite(T)):
            raise ValueError(f'divergent propagation: non-finite temperature at dense node '
                             f'{int(np.flatnonzero(~np.isfinite(T))[0])}')
        hi = DIVERGENCE_FACTOR * b.max_k
        if np.any((T < 0) | (T > hi)):
            k = int(np.flatnonzero((T < 0) | (T > hi))[0])
            raise ValueError(f'divergent propagation: {T[k]:.6g} K at dense node {k} '
                             f'(physical bounds {b.describe()})')
        clamped = np.clip(T, b.min_measurement_k, b.max_k)
        if np.any(clamped != T):
            self.counters.clamps += 1
        return clamped

    def _grow_variance(self, seconds: float) -> None:
        cfg = self.config
        self.cov.min_variance_k2, self.cov.max_variance_k2 = (cfg.min_variance_k2,
                                                              cfg.max_variance_k2)
        self.cov.grow(cfg.process_noise_k2_per_s * max(seconds, 0.0), cfg.correlation_length_m)

    def check_model(self, horizon_s: float) -> None:
        """Raise ValueError when the model cannot propagate the estimate by ``horizon_s``
        (a start-up check: one propagation of the initial estimate under zero loads)."""
        steps = max(1, int(round(horizon_s / self.dt)))
        try:
            pred = self.model.predict(self.T, np.zeros(self.n), steps * self.dt)
            T = np.asarray(pred.temperatures_K, float)
            check_temperatures(f'{steps * self.dt:g} s propagation', T, self.sc)
        except (ValueError, ArithmeticError, RuntimeError) as exc:
            raise ValueError(f'cannot propagate the estimate by {steps * self.dt:g} s: '
                             f'{one_line(exc)}') from None

    # ------------------------------------------------------------------ correction
    def parse_frame_id(self, frame_id: str) -> int:
        """Dense node index of a sensor ``'<surface>/<index within the surface>'``.

        Strict: the surface name as in the spacecraft file, one '/', and the index in
        ASCII digits without sign, '_', spaces or leading zeros. Refusals are counted.
        """
        try:
            return self._parse_frame_id(frame_id)
        except ValueError:
            self.counters.rejected_frames += 1
            self.counters.rejected_measurements += 1
            raise

    def _parse_frame_id(self, frame_id: str) -> int:
        text = str(frame_id)
        shown = repr(text[:80] + ('...' if len(text) > 80 else ''))
        surface, sep, idx = text.rpartition('/')
        if not sep or not surface:
            raise ValueError(f'frame_id {shown}: expected "<surface>/<dense index>"')
        if surface not in self.surface_names:
            raise ValueError(f'frame_id {shown}: unknown surface {surface[:40]!r}')
        s = self.surface_names.index(surface)
        sl = self.slices[s]
        if not FRAME_INDEX.fullmatch(idx):
            raise ValueError(f'frame_id {shown}: index {idx[:20]!r} is not a plain decimal '
                             f'integer')
        k = int(idx)
        count = sl.stop - sl.start
        if not 0 <= k < count:
            raise ValueError(f'frame_id {shown}: index {k} outside 0..{count - 1} '
                             f'(dense nodes of {surface})')
        return sl.start + k

    def _reject(self, counter: str, message: str):
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self.counters.rejected_measurements += 1
        return ValueError(message)

    def correct(self, node: int, value_k: float, variance_k2: float = 0.0,
                stamp_s: float | None = None) -> float:
        """Kalman update with measurement ``value_k`` (K) of dense node ``node``.

        Returns the innovation (K). Raises ValueError (counted) for a reading outside the
        physical bounds, an invalid variance or a gated outlier.
        """
        cfg = self.config
        b = self.bounds
        z = float(value_k)
        if not (math.isfinite(z) and b.min_measurement_k <= z <= b.max_k):
            raise self._reject('rejected_bounds',
                               f'measurement {z:.6g} K is not a valid temperature (physical '
                               f'bounds [{b.min_measurement_k:g}, {b.max_k:.1f}] K)')
        v = float(variance_k2)
        if not (math.isfinite(v) and v >= 0):
            raise self._reject('rejected_bounds', f'measurement variance {v!r} K^2 is not '
                                                  f'a finite value >= 0')
        R = v if v > 0 else cfg.measurement_variance_k2
        k = int(node)
        y = z - self.T[k]
        S = self.cov.variance(k) + R
        gate = cfg.innovation_gate_sigma
        if gate > 0 and abs(y) > gate * math.sqrt(S):
            run = self._gated.setdefault(k, [])
            run.append(z)
            del run[:-max(cfg.reacquire_count, 1)]
            consistent = (cfg.reacquire_count > 0 and len(run) >= cfg.reacquire_count
                          and max(run) - min(run) <= 2.0 * gate * math.sqrt(R))
            if not consistent:
                raise self._reject('rejected_gate',
                                   f'measurement rejected by the innovation gate: '
                                   f'|{y:.2f}| K > {gate:g} sigma ({math.sqrt(S):.2f} K)')
            self.counters.reacquired += 1
            self.cov.inflate(k, y * y, cfg.correlation_length_m)
        self._gated.pop(k, None)
        sl, gain, _ = self.cov.update(k, R)
        b = self.bounds
        self.T[sl] = np.clip(self.T[sl] + gain * y, b.min_measurement_k, b.max_k)
        self.counters.measurements += 1
        if stamp_s is not None:
            self.last_measurement_s = float(stamp_s)
        return y

    # ------------------------------------------------------------------ output
    def stats(self) -> tuple:
        """Per-surface (mins, maxs, means) of the estimate, K."""
        return surface_stats(self.sc, self.T)

    def snapshot(self) -> dict:
        mins, maxs, means = self.stats()
        return {'temperatures_k': self.T.copy(), 'nodalization': self.nodalization,
                'surface_min_k': mins, 'surface_max_k': maxs, 'surface_mean_k': means,
                'time_s': self.time_s, 'loads_source': self.loads_source}
