"""The thermal state estimator (no ROS): :class:`ThermalEstimator`, the dense estimate.

The node (:mod:`thermal_piml_ros.node.estimator_node`) propagates it on a timer and
corrects it with every measurement; it is plain Python and tested without ROS.

Estimator method
----------------

State: dense temperatures ``T`` (N,) in kelvin and a per-node variance ``P``
(N,) in K^2.

*Propagation.* :meth:`ThermalEstimator.propagate_to` advances the estimate to
a time ``t`` (the node's clock: ROS time, or simulated time with
``use_sim_time``) with a model (default ``hf``, the dense explicit FD solver)
and the current loads, in whole solver steps ``dt``; the remainder of the
interval is carried to the next call, so the estimate never drifts against
the clock. The loads are, in this order of preference: the latest
``ThermalLoads`` message if it is younger than ``input_timeout_s``; otherwise
the loads of the latest ``OrbitState``, re-evaluated at the orbit angle
propagated to ``t`` (``angle + 360 deg * (t - t_msg) / period`` of the circular
orbit); otherwise the last known loads (zeros at start). The variance grows by
``process_noise_k2_per_s * elapsed`` (capped). A clock that goes backwards
(a simulation restart) or jumps by more than ``max_gap_s`` re-anchors the
estimate in time without integrating over the jump.

*Correction.* Each point measurement ``z`` of dense node ``k`` (variance ``R``)
is a scalar Kalman update under a prior covariance that correlates nodes of
the *same surface* with a Gaussian kernel of their distance
(``C_jk = rho_jk sqrt(P_j P_k)``, ``rho_jk = exp(-d_jk^2 / (2 L^2))``,
``L = correlation_length_m``; nodes of other surfaces are uncorrelated):

    S = P_k + R,   gain_j = C_jk / S,   T_j += gain_j (z - T_k),   P_j -= gain_j C_jk

so the measured node moves by ``P_k / (P_k + R)`` of the innovation, its
neighbours on the same surface by less, and no other surface moves.
``innovation_gate_sigma > 0`` rejects measurements with
``|z - T_k| > gate * sqrt(S)`` (outlier rejection; off by default).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.validation import check_beta, check_dense, check_orbit_angle
from thermal_piml_ros.estimation.model_set import default_orbit_loads
from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.embedded_model import surface_stats


@dataclass
class EstimatorConfig:
    """Tuning of :class:`ThermalEstimator` (see the module docstring)."""

    process_noise_k2_per_s: float = 0.05
    initial_variance_k2: float = 25.0
    measurement_variance_k2: float = 0.25    # used when a message's variance is 0 (unknown)
    correlation_length_m: float = 0.15
    innovation_gate_sigma: float = 0.0       # 0: no gating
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
    rejected_measurements: int = 0
    clock_resets: int = 0
    gap_skips: int = 0
    last_error: str = ''
    errors: int = 0


class ThermalEstimator:
    """Dense temperature estimate, propagated with a model and corrected by point sensors.

    Not thread-safe: the caller serialises access (the node holds a lock).

    Args:
      sc: the spacecraft.
      model: object with ``predict(T0 (N,), Q (N,), horizon_s) -> Prediction``.
      config: :class:`EstimatorConfig`.
      initial_temperature_k: uniform initial estimate, K.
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
        self.T = np.full(self.n, float(initial_temperature_k))
        self.P = np.full(self.n, float(self.config.initial_variance_k2))
        self.Q = np.zeros(self.n)
        self.nodalization = tuple(sc.dense_nodalization)
        self.time_s: float | None = None       # clock time the estimate refers to
        self._carry_s = 0.0
        self.loads_stamp_s: float | None = None
        self.orbit: OrbitFix | None = None
        self._orbit_Q: np.ndarray | None = None
        self.last_measurement_s: float | None = None
        self.loads_source = 'none'

    # ------------------------------------------------------------------ inputs
    def reset(self, temperatures_k=None, time_s: float | None = None) -> None:
        """Restart the estimate (uniform initial value unless given) at ``time_s``."""
        if temperatures_k is not None:
            self.T = self._check(temperatures_k, 'temperatures', kelvin=True).copy()
        self.P = np.full(self.n, float(self.config.initial_variance_k2))
        self.time_s = time_s
        self._carry_s = 0.0

    def _check(self, x, what: str, *, kelvin: bool) -> np.ndarray:
        return check_dense(what, np.asarray(x, float).reshape(-1), self.n, kelvin=kelvin)

    def set_loads(self, loads_w, stamp_s: float) -> None:
        """Dense absorbed loads (W) received at clock time ``stamp_s``."""
        self.Q = self._check(loads_w, 'loads_w', kelvin=False).copy()
        self.loads_stamp_s = float(stamp_s)
        self.loads_source = 'loads'

    @staticmethod
    def check_orbit(beta_deg: float, orbit_angle_deg: float) -> tuple:
        """Validated (beta, orbit angle in [0, 360)) in degrees; raises ValueError."""
        return check_beta(beta_deg), check_orbit_angle(orbit_angle_deg)

    def set_orbit(self, beta_deg: float, orbit_angle_deg: float, stamp_s: float,
                  orbit_number: int = 0, in_eclipse: bool = False, loads_w=None) -> None:
        """Orbit state at clock time ``stamp_s``.

        ``loads_w``: its loads if already evaluated (``orbit_loads(beta, angle)[0]``);
        otherwise they are evaluated here (slow on the first call for a new beta).
        """
        b, a = self.check_orbit(beta_deg, orbit_angle_deg)
        Q = self.orbit_loads(b, a)[0] if loads_w is None else loads_w
        self._orbit_Q = self._check(Q, 'orbit loads', kelvin=False)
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
        """Advance the estimate to clock time ``t_s`` (s); returns the solver steps taken."""
        t_s = float(t_s)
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
            pred = self.model.predict(self.T, Q, n * self.dt)
            T = np.asarray(pred.temperatures_K, float)
            if not np.all(np.isfinite(T)):
                raise ValueError('propagation produced non-finite temperatures')
            self.T = T
            self.nodalization = tuple(int(k) for k in pred.nodalization)
            self.counters.propagations += 1
            self.counters.steps += n
        self._grow_variance(gap)
        return n

    def _grow_variance(self, seconds: float) -> None:
        cfg = self.config
        self.P = np.minimum(self.P + cfg.process_noise_k2_per_s * max(seconds, 0.0),
                            cfg.max_variance_k2)

    # ------------------------------------------------------------------ correction
    def parse_frame_id(self, frame_id: str) -> int:
        """Dense node index of a sensor ``'<surface>/<index within the surface>'``."""
        surface, sep, idx = str(frame_id).strip().rpartition('/')
        if not sep or not surface:
            raise ValueError(f'frame_id {frame_id!r}: expected "<surface>/<dense index>"')
        if surface not in self.surface_names:
            raise ValueError(f'frame_id {frame_id!r}: unknown surface {surface!r}')
        s = self.surface_names.index(surface)
        sl = self.slices[s]
        try:
            k = int(idx)
        except ValueError:
            raise ValueError(f'frame_id {frame_id!r}: index {idx!r} is not an integer') from None
        count = sl.stop - sl.start
        if not 0 <= k < count:
            raise ValueError(f'frame_id {frame_id!r}: index {k} outside 0..{count - 1} '
                             f'(dense nodes of {surface})')
        return sl.start + k

    def correct(self, node: int, value_k: float, variance_k2: float = 0.0,
                stamp_s: float | None = None) -> float:
        """Scalar Kalman update with measurement ``value_k`` (K) of dense node ``node``.

        Returns the innovation (K). Raises ValueError for a bad value or a gated outlier.
        """
        cfg = self.config
        z = float(value_k)
        if not math.isfinite(z) or z < 0:
            self.counters.rejected_measurements += 1
            raise ValueError(f'measurement {value_k!r} K is not a valid temperature')
        R = float(variance_k2) if variance_k2 and variance_k2 > 0 else cfg.measurement_variance_k2
        k = int(node)
        s = next(i for i, sl in enumerate(self.slices) if sl.start <= k < sl.stop)
        sl = self.slices[s]
        P = self.P[sl]
        Pk = self.P[k]
        S = Pk + R
        y = z - self.T[k]
        if cfg.innovation_gate_sigma > 0 and abs(y) > cfg.innovation_gate_sigma * math.sqrt(S):
            self.counters.rejected_measurements += 1
            raise ValueError(f'measurement rejected by the innovation gate: |{y:.2f}| K > '
                             f'{cfg.innovation_gate_sigma:g} sigma ({math.sqrt(S):.2f} K)')
        d2 = np.sum((self.positions[sl] - self.positions[k]) ** 2, axis=1)
        L = cfg.correlation_length_m
        rho = np.exp(-0.5 * d2 / (L * L)) if L > 0 else (d2 == 0).astype(float)
        rho[rho < 1e-3] = 0.0
        C = rho * np.sqrt(P * Pk)
        gain = C / S
        self.T[sl] = self.T[sl] + gain * y
        self.P[sl] = np.maximum(P - gain * C, cfg.min_variance_k2)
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
