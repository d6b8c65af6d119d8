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
The thermal state estimator (no ROS): :class:`ThermalEstimator`, the dense estimate.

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

*Stamps.* Every input (reading, loads, orbit state) is applied at its stamp, the clock
time it describes (``header.stamp``: for ``sensor_msgs/Temperature`` when the temperature
was measured), by one rule (:meth:`ThermalEstimator.input_time`):

* a zero stamp (unset) means the time of receipt;
* a stamp later than the receipt by at most ``max_clock_skew_s`` (default 0.5 s) is
  clock skew between the machines: the input is applied at the receipt time; later than
  that it is refused (counted in ``rejected_future_stamp``);
* a stamp before the estimate's time (a late input) is applied *at its stamp* when it
  is at most ``max_delay_s`` (default 5 s) old: the estimator rolls back to the snapshot
  before the stamp in its short history (:mod:`.input_history`), applies the input there
  and replays the later propagations and inputs up to the current time (counted in
  ``late_inputs``, the solver steps of the replays in ``replayed_steps``). Older: refused
  (``rejected_too_late``). A late input thus costs at most ``max_delay_s`` of
  re-propagation (50 solver steps of 0.1 s at the defaults) plus the later readings;
  the history holds one state snapshot per ``max(dt, max_delay_s / 50)`` of clock time.
  ``max_delay_s`` 0 turns the history off (inputs older than the estimate are refused).

The result does not depend on the order of arrival: the history applies inputs in the
order of (stamp, kind, reading), so a reading delivered late gives the same estimate as
the same reading delivered on time. The receipt time is kept only for staleness
(:meth:`ThermalEstimator.last_input_s`, the input age in /diagnostics). A clock that goes
back or jumps beyond ``max_gap_s``, and :meth:`~ThermalEstimator.reset`, clear the
history. Counters count each input once, at its delivery (a replay does not count the
inputs it re-applies again).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.validation import check_beta, check_orbit_angle
from thermal_piml_ros.estimation.covariance import SurfaceCovariance
from thermal_piml_ros.estimation.input_history import InputHistory
from thermal_piml_ros.estimation.model_set import default_orbit_loads
from thermal_piml_ros.estimation.sensor_table import SensorTable
from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.embedded_model import surface_stats
from thermal_piml_ros.physics.physical_bounds import (check_loads, check_temperatures,
                                                      physical_bounds)

DIVERGENCE_FACTOR = 2.0     # a propagated node above this times max_k: divergent, not clamped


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
    max_clock_skew_s: float = 0.5            # stamps this far ahead of receipt: applied now
    max_delay_s: float = 5.0                 # late inputs this old are applied at their stamp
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
    rejected_future_stamp: int = 0    # inputs stamped beyond max_clock_skew_s in the future
    rejected_too_late: int = 0        # inputs stamped more than max_delay_s before the estimate
    late_inputs: int = 0              # inputs applied at their stamp by a replay
    replayed_steps: int = 0           # solver steps those replays re-ran
    last_error: str = ''
    errors: int = 0                   # propagation errors (= resets)


class ThermalEstimator:
    """
    Dense temperature estimate, propagated with a model and corrected by point sensors.

    Not thread-safe: the caller serialises access (the node holds a lock).

    Arguments (in order):

    * ``sc``: the spacecraft;
    * ``model``: object with ``predict(T0 (N,), Q (N,), horizon_s) -> Prediction``;
    * ``config``: :class:`EstimatorConfig`;
    * ``initial_temperature_k``: uniform initial estimate, K (within the physical bounds);
    * ``orbit_loads``: (beta_deg, orbit_angle_deg) -> ((N,) loads W, in_eclipse); default
      from the precompute module;
    * ``positions``: (N, 3) dense node centres (default: the spacecraft's dense mesh);
    * ``sensors``: the sensor table (:mod:`.sensor_table`; default: none, frames
      ``<surface>/<index>`` only).
    """

    def __init__(self, sc: Spacecraft, model, config: EstimatorConfig | None = None,
                 initial_temperature_k: float = DEFAULT_TEMPERATURE_K,
                 orbit_loads: Callable | None = None, positions: np.ndarray | None = None,
                 sensors: SensorTable | None = None):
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
        self.sensors = sensors or SensorTable(self.surface_names, self.slices)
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
        self.last_receipt_s: float | None = None
        self.history = InputHistory()
        self._seq = 0
        self.history.clear(None, None)

    @property
    def P(self) -> np.ndarray:
        """(N,) variance of every node, K^2 (the diagonal of the covariance)."""
        return self.cov.diagonal()

    # ------------------------------------------------------------------ inputs
    def _check_state(self, T, what: str) -> np.ndarray:
        """Return a dense state within [min_measurement_k, max_k] (else ValueError)."""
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
        self._clear_history()

    def set_loads(self, loads_w, stamp_s: float) -> None:
        """
        Set dense absorbed loads (W) received at clock time ``stamp_s``.

        Loads outside the physical bounds raise ValueError and are counted in
        ``rejected_loads``.
        """
        try:
            Q = check_loads('loads_w', np.asarray(loads_w, float).reshape(-1), self.sc)
        except ValueError:
            self.counters.rejected_loads += 1
            raise
        self._set_loads(Q.copy(), float(stamp_s))
        self._clear_history()

    def _set_loads(self, Q: np.ndarray, stamp_s: float) -> None:
        self.Q = Q
        self.loads_stamp_s = stamp_s
        self.loads_source = 'loads'

    def check_orbit(self, beta_deg: float, orbit_angle_deg: float) -> tuple:
        """
        Validate (beta, orbit angle in [0, 360)) in degrees.

        Raises ValueError and counts it in ``rejected_orbit``.
        """
        try:
            return check_beta(beta_deg), check_orbit_angle(orbit_angle_deg)
        except (ValueError, TypeError, OverflowError) as exc:
            self.counters.rejected_orbit += 1
            raise ValueError(one_line(exc)) from None

    def set_orbit(self, beta_deg: float, orbit_angle_deg: float, stamp_s: float,
                  orbit_number: int = 0, in_eclipse: bool = False, loads_w=None) -> None:
        """
        Set the orbit state at clock time ``stamp_s``.

        ``loads_w``: its loads if already evaluated (``orbit_loads(beta, angle)[0]``);
        otherwise they are evaluated here (slow on the first call for a new beta).
        """
        fix, Q = self._orbit_input(beta_deg, orbit_angle_deg, stamp_s, orbit_number,
                                   in_eclipse, loads_w)
        self._set_orbit(fix, Q)
        self._clear_history()

    def _orbit_input(self, beta_deg, orbit_angle_deg, stamp_s, orbit_number, in_eclipse,
                     loads_w) -> tuple:
        """Return the validated (OrbitFix, its loads); refusals count in rejected_orbit."""
        b, a = self.check_orbit(beta_deg, orbit_angle_deg)
        Q = self.orbit_loads(b, a)[0] if loads_w is None else loads_w
        try:
            Q = check_loads('orbit loads', np.asarray(Q, float), self.sc)
        except ValueError:
            self.counters.rejected_orbit += 1
            raise
        return OrbitFix(float(stamp_s), int(orbit_number), b, a, bool(in_eclipse)), Q

    def _set_orbit(self, fix: OrbitFix, Q: np.ndarray) -> None:
        self._orbit_Q = Q
        self.orbit = fix

    def orbit_angle_at(self, t_s: float) -> float:
        """Orbit angle (deg) of the latest orbit state propagated to clock time ``t_s``."""
        if self.orbit is None:
            raise ValueError('no orbit state received')
        return (self.orbit.orbit_angle_deg
                + 360.0 * (t_s - self.orbit.stamp_s) / self.period_s) % 360.0

    def loads_at(self, t_s: float) -> tuple:
        """Return (loads (N,), source) used to propagate at clock time ``t_s``."""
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
        """
        Return the clock time of the latest input (None: none yet).

        Loads, orbit state or measurement: the receipt time of inputs given to the
        ``receive_*`` methods (their stamps may be older), the stamp of those set directly.
        """
        stamps = [s for s in (self.loads_stamp_s,
                              self.orbit.stamp_s if self.orbit else None,
                              self.last_measurement_s, self.last_receipt_s) if s is not None]
        return max(stamps) if stamps else None

    # ------------------------------------------------------------------ propagation
    def propagate_to(self, t_s: float) -> int:
        """
        Advance the estimate to clock time ``t_s`` (s); return the solver steps taken.

        A divergent propagation (module docstring) leaves the estimate at the last good
        one and is counted (``resets``, ``errors``, ``last_error``); it does not raise.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f'clock time {t_s!r} is not finite')
        if self.time_s is not None and t_s == self.time_s:
            return 0
        if (self.time_s is None or not self._history_on() or t_s < self.time_s
                or t_s - self.time_s > self.config.max_gap_s):
            n = self._propagate(t_s)
            self._clear_history()
            return n
        if self.history.base is None:           # the history was off until now
            self._clear_history()
        entry = self.history.append(InputHistory.key(t_s, ('propagate', t_s), 0),
                                    ('propagate', t_s))
        n = self._propagate(t_s)
        if self.history.wants_snapshot(t_s, self._snapshot_interval_s()):
            self.history.keep_snapshot(entry, self._save())
        self.history.prune(t_s, self.config.max_delay_s)
        return n

    def _propagate(self, t_s: float) -> int:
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
        """Return the propagated state clamped to the bounds (ValueError: divergent)."""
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
        """
        Raise ValueError when the model cannot propagate the estimate by ``horizon_s``.

        A start-up check: one propagation of the initial estimate under zero loads.
        """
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
        """
        Return the dense node index of the sensor of a reading's ``frame_id``.

        The sensor table first (:mod:`.sensor_table`), else the fallback
        ``'<surface>/<index within the surface>'`` (strict: the surface name as in the
        spacecraft file, one '/', and the index in ASCII digits without sign, '_', spaces
        or leading zeros). Refusals are counted.
        """
        try:
            return self.sensors.node_of(frame_id)
        except ValueError:
            self.counters.rejected_frames += 1
            self.counters.rejected_measurements += 1
            raise

    def _reject(self, counter: str, message: str):
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self.counters.rejected_measurements += 1
        return ValueError(message)

    def correct(self, node: int, value_k: float, variance_k2: float = 0.0,
                stamp_s: float | None = None) -> float:
        """
        Kalman-update the estimate with measurement ``value_k`` (K) of dense node ``node``.

        Returns the innovation (K). Raises ValueError (counted) for a reading outside the
        physical bounds, an invalid variance or a gated outlier.
        """
        z, v = self._check_reading(value_k, variance_k2)
        try:
            y = self._correct(int(node), z, v)
        finally:
            self._clear_history()       # a direct update is not in the history
        if stamp_s is not None:
            self.last_measurement_s = float(stamp_s)
        return y

    def _check_reading(self, value_k, variance_k2) -> tuple:
        """(value K, variance K^2) of a valid reading; ValueError (counted) otherwise."""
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
        return z, v

    def _correct(self, k: int, z: float, v: float) -> float:
        cfg = self.config
        R = v if v > 0 else cfg.measurement_variance_k2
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
        return y

    # ------------------------------------------------------------------ stamped inputs
    def input_time(self, stamp_s: float, receipt_s: float) -> float:
        """
        Return the clock time at which an input is applied (the stamp rule).

        The input is stamped ``stamp_s`` and received at ``receipt_s`` (the rule of the
        module docstring); ValueError when it is refused (the caller counts it against its
        input kind).
        """
        cfg = self.config
        stamp, receipt = float(stamp_s), float(receipt_s)
        if not math.isfinite(stamp) or not math.isfinite(receipt):
            raise ValueError(f'stamp {stamp!r} s or receipt time {receipt!r} s is not finite')
        if stamp == 0.0:
            return receipt
        if stamp > receipt:
            if stamp - receipt > cfg.max_clock_skew_s:
                self.counters.rejected_future_stamp += 1
                raise ValueError(f'future_stamp: stamped {stamp - receipt:.3g} s after its '
                                 f'receipt (max_clock_skew_s {cfg.max_clock_skew_s:g} s)')
            return receipt
        if self.time_s is not None and stamp < self.time_s:
            start = self.history.start_s() if self._history_on() else self.time_s
            if (self.time_s - stamp > cfg.max_delay_s or start is None or stamp < start):
                self.counters.rejected_too_late += 1
                raise ValueError(f'too_late: stamped {self.time_s - stamp:.3g} s before the '
                                 f'estimate (max_delay_s {cfg.max_delay_s:g} s)')
        return stamp

    def receive_measurement(self, node: int, value_k: float, variance_k2: float,
                            stamp_s: float, receipt_s: float) -> float:
        """
        Apply a reading measured at ``stamp_s`` (a Kalman update at its stamp).

        See :meth:`correct` and the module docstring, "Stamps"; returns the innovation (K).
        Refusals raise ValueError and are counted.
        """
        try:
            t = self.input_time(stamp_s, receipt_s)
        except ValueError:
            self.counters.rejected_measurements += 1
            raise
        z, v = self._check_reading(value_k, variance_k2)
        y = self._apply_at(t, ('measure', int(node), z, v))
        self.last_measurement_s = t
        self.last_receipt_s = float(receipt_s)
        return y

    def receive_loads(self, loads_w, stamp_s: float, receipt_s: float) -> None:
        """
        Apply dense loads (W) that hold from clock time ``stamp_s`` on.

        The stamp rule of the module docstring; refusals raise ValueError, counted in
        ``rejected_loads``.
        """
        try:
            t = self.input_time(stamp_s, receipt_s)
            Q = check_loads('loads_w', np.asarray(loads_w, float).reshape(-1), self.sc)
        except ValueError:
            self.counters.rejected_loads += 1
            raise
        self._apply_at(t, ('loads', Q.copy(), t))
        self.last_receipt_s = float(receipt_s)

    def receive_orbit(self, beta_deg: float, orbit_angle_deg: float, stamp_s: float,
                      receipt_s: float, orbit_number: int = 0, in_eclipse: bool = False,
                      loads_w=None) -> None:
        """
        Apply the orbit state at clock time ``stamp_s``.

        The stamp rule; see :meth:`set_orbit`. Refusals raise ValueError, counted in
        ``rejected_orbit``.
        """
        try:
            t = self.input_time(stamp_s, receipt_s)
        except ValueError:
            self.counters.rejected_orbit += 1
            raise
        fix, Q = self._orbit_input(beta_deg, orbit_angle_deg, t, orbit_number, in_eclipse,
                                   loads_w)
        self._apply_at(t, ('orbit', fix, Q))
        self.last_receipt_s = float(receipt_s)

    def _history_on(self) -> bool:
        return self.config.max_delay_s > 0

    def _snapshot_interval_s(self) -> float:
        return max(self.dt, self.config.max_delay_s / 50.0)

    def _apply(self, op: tuple):
        kind = op[0]
        if kind == 'propagate':
            return self._propagate(op[1])
        if kind == 'loads':
            return self._set_loads(op[1], op[2])
        if kind == 'orbit':
            return self._set_orbit(op[1], op[2])
        return self._correct(op[1], op[2], op[3])

    def _apply_at(self, t: float, op: tuple):
        """Apply ``op`` at clock time ``t`` (already checked by :meth:`input_time`)."""
        if self.time_s is None:
            self.propagate_to(t)
        if not self._history_on():
            if t > self.time_s:
                self.propagate_to(t)
            return self._apply(op)
        if self.history.base is None:           # the history was off until now
            self._clear_history()
        self._seq += 1
        key = InputHistory.key(t, op, self._seq)
        if t > self.time_s or (t == self.time_s and self.history.is_last(key)):
            self.propagate_to(t)
            self.history.append(key, op)
            return self._apply(op)
        return self._replay_with(key, op)

    def _replay_with(self, key: tuple, op: tuple):
        """Insert a late ``op`` in the history, roll back and replay to the current time."""
        first, new = self.history.insert(key, op)
        j, snap = self.history.rollback_point(first)
        self._restore(snap)
        real, scratch = self.counters, EstimatorCounters()
        result, error = None, None
        try:
            for entry in self.history.entries[j + 1:]:
                self.counters = real if entry is new else scratch
                try:
                    out = self._apply(entry.op)
                except ValueError as exc:
                    if entry is new:
                        error = exc
                    continue
                if entry is new:
                    result = out
                if entry.snapshot is not None:
                    entry.snapshot = self._save()
        finally:
            self.counters = real
        real.late_inputs += 1
        real.replayed_steps += scratch.steps
        if error is not None:
            raise error
        return result

    def _save(self) -> tuple:
        """Everything an input or a propagation changes (a snapshot of the history)."""
        return (self.T.copy(), [b.copy() for b in self.cov.blocks], self.Q, self.time_s,
                self._carry_s, self.loads_stamp_s, self.loads_source, self.orbit,
                self._orbit_Q, {k: list(v) for k, v in self._gated.items()},
                self.nodalization, self.last_measurement_s)

    def _restore(self, snap: tuple) -> None:
        (T, blocks, self.Q, self.time_s, self._carry_s, self.loads_stamp_s,
         self.loads_source, self.orbit, self._orbit_Q, gated, self.nodalization,
         self.last_measurement_s) = snap
        self.T = T.copy()
        self.cov.blocks = [b.copy() for b in blocks]
        self._gated = {k: list(v) for k, v in gated.items()}

    def _clear_history(self) -> None:
        """
        Start the history afresh from the current state.

        After a direct update, a reset or a clock jump: what came before cannot be replayed.
        """
        if self._history_on() and self.time_s is not None:
            self.history.clear(self._save(), self.time_s)
        else:
            self.history.clear(None, None)

    # ------------------------------------------------------------------ output
    def stats(self) -> tuple:
        """Per-surface (mins, maxs, means) of the estimate, K."""
        return surface_stats(self.sc, self.T)

    def snapshot(self) -> dict:
        mins, maxs, means = self.stats()
        return {'temperatures_k': self.T.copy(), 'nodalization': self.nodalization,
                'surface_min_k': mins, 'surface_max_k': maxs, 'surface_mean_k': means,
                'time_s': self.time_s, 'loads_source': self.loads_source}
