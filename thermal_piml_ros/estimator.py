"""The thermal state estimator, the prediction service core and the limit checks (no ROS).

The ROS node (:mod:`thermal_piml_ros.node.estimator_node`) is a thin shell over
the three pieces in this module, which are plain Python and tested without ROS:

* :class:`ModelSet` -- every model of :data:`~thermal_piml_ros.models.MODEL_NAMES`,
  built once and warmed up; a learned model whose checkpoint is missing or
  corrupt is replaced by a physics *fallback* model and the reason is kept.
* :func:`run_prediction` -- one ``~/predict_temperatures`` request: validate,
  fill in the defaults (node default model and horizon, the current estimate,
  orbit-derived loads) and predict. Bad input raises ``ValueError`` with a
  one-line message that names the field.
* :class:`ThermalEstimator` -- the dense temperature estimate.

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

Limit checks (:func:`check_limits`): per surface, ERROR when any node is
outside ``[min_k, max_k]``, WARN when any node is within ``warn_margin_k`` of a
limit, OK otherwise (REP-107 levels).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from .models import LEARNED_MODELS, MODEL_NAMES, create_model
from .physics import MAX_HORIZON_S, PhysicsSolver, surface_stats
from .spacecraft import Spacecraft

# REP-107 / diagnostic_msgs levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}

PHYSICS_MODELS = ('hf', 'lf', 'persistence')
KELVIN_OFFSET = 273.15


# ============================================================================ limits

@dataclass(frozen=True)
class SurfaceLimits:
    """Operating limits of one surface, K."""

    min_k: float
    max_k: float
    warn_margin_k: float = 0.0

    def problem(self) -> str | None:
        """Why these limits are invalid, or None."""
        vals = (self.min_k, self.max_k, self.warn_margin_k)
        if not all(math.isfinite(v) for v in vals):
            return 'limits must be finite'
        if self.min_k < 0:
            return f'min_k must be >= 0 K, got {self.min_k:g}'
        if not self.max_k > self.min_k:
            return f'max_k ({self.max_k:g} K) must be > min_k ({self.min_k:g} K)'
        if self.warn_margin_k < 0:
            return f'warn_margin_k must be >= 0, got {self.warn_margin_k:g}'
        if 2 * self.warn_margin_k >= self.max_k - self.min_k:
            return (f'warn_margin_k ({self.warn_margin_k:g} K) must be less than half of '
                    f'max_k - min_k ({self.max_k - self.min_k:g} K)')
        return None


@dataclass(frozen=True)
class LimitCheck:
    """Result of the limit check of one surface."""

    surface: str
    level: int
    message: str
    min_k: float
    max_k: float
    mean_k: float
    limits: SurfaceLimits


def limit_level(t_min: float, t_max: float, lim: SurfaceLimits) -> tuple:
    """(level, message) of a surface whose nodes span [t_min, t_max] K."""
    if not (math.isfinite(t_min) and math.isfinite(t_max)):
        return ERROR, 'non-finite temperature in the estimate'
    if t_max > lim.max_k:
        return ERROR, f'above max limit: {t_max:.2f} K > {lim.max_k:.2f} K'
    if t_min < lim.min_k:
        return ERROR, f'below min limit: {t_min:.2f} K < {lim.min_k:.2f} K'
    if t_max > lim.max_k - lim.warn_margin_k:
        return WARN, (f'within {lim.warn_margin_k:g} K of max limit: {t_max:.2f} K '
                      f'(max {lim.max_k:.2f} K)')
    if t_min < lim.min_k + lim.warn_margin_k:
        return WARN, (f'within {lim.warn_margin_k:g} K of min limit: {t_min:.2f} K '
                      f'(min {lim.min_k:.2f} K)')
    return OK, f'within limits: {t_min:.2f}..{t_max:.2f} K in [{lim.min_k:.2f}, {lim.max_k:.2f}] K'


def check_limits(names: Sequence[str], mins, maxs, means,
                 limits: Mapping[str, SurfaceLimits]) -> list:
    """One :class:`LimitCheck` per surface (surfaces without limits are skipped)."""
    out = []
    for name, lo, hi, mean in zip(names, mins, maxs, means):
        lim = limits.get(name)
        if lim is None:
            continue
        level, msg = limit_level(float(lo), float(hi), lim)
        out.append(LimitCheck(name, level, msg, float(lo), float(hi), float(mean), lim))
    return out


# ============================================================================ models

def default_orbit_loads(sc: Spacecraft) -> Callable:
    """``f(beta_deg, orbit_angle_deg) -> (loads_W (N,), in_eclipse)`` from the precompute module.

    Raises ValueError (one line) at call time when the module is not available.
    """
    def orbit_loads(beta_deg: float, orbit_angle_deg: float):
        try:
            from .precompute import loads_at
        except ImportError as exc:
            raise ValueError(f'orbit-derived loads are not available ({exc}); send loads_w '
                             f'explicitly') from None
        Q, eclipse = loads_at(sc, float(beta_deg), float(orbit_angle_deg))
        return np.asarray(Q, float), bool(eclipse)
    return orbit_loads


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0]}' if text else type(exc).__name__


class ModelSet:
    """Every model of :data:`MODEL_NAMES`, each built and warmed up once.

    ``checkpoints`` maps learned model names to checkpoint paths (None: the
    loader's default). A learned model that cannot be built or warmed up is
    served by ``fallback`` (a physics model); :attr:`fallback_reasons` says why.
    """

    def __init__(self, physics: PhysicsSolver, checkpoints: Mapping[str, object] | None = None,
                 fallback: str = 'lf', factory: Callable = create_model, warm_up: bool = True,
                 warm_buckets: bool = True):
        if fallback not in PHYSICS_MODELS:
            raise ValueError(f'fallback model must be one of {", ".join(PHYSICS_MODELS)}, '
                             f'got {fallback!r}')
        self.physics = physics
        self.fallback = fallback
        self.models: dict = {}
        self.fallback_reasons: dict = {}
        self.warm_up_s: dict = {}
        checkpoints = dict(checkpoints or {})
        for name in PHYSICS_MODELS:
            self.models[name] = self._build(factory, name, None, warm_up)
        for name in LEARNED_MODELS:
            ckpt = checkpoints.get(name)
            try:
                self.models[name] = self._build(factory, name, ckpt, warm_up)
            except Exception as exc:   # noqa: BLE001 -- any loader failure means: fall back
                where = f'checkpoint {ckpt}: ' if ckpt else ''
                self.fallback_reasons[name] = f'{where}{_one_line(exc)}'
                self.models[name] = self.models[fallback]
        if warm_up and warm_buckets and any(n in self.models and n not in self.fallback_reasons
                                            for n in ('piml-a', 'piml-as')):
            # Variable nodalizations run in padded buckets: compile every bucket now, so that
            # no request pays for a compile (documented in physics.py).
            t = time.perf_counter()
            physics.warm_up(padded=bucket_nodalizations(physics.sc))
            self.warm_up_s['padding buckets'] = time.perf_counter() - t

    def _build(self, factory, name, checkpoint, warm_up):
        model = factory(name, self.physics, checkpoint=checkpoint)
        if warm_up:
            t = time.perf_counter()
            try:
                model.warm_up()
            except ValueError:
                # A model bound to its trained horizon (ann) refuses the one-step warm-up:
                # warm it up at the spacecraft's horizon instead.
                sc = self.physics.sc
                model.predict(np.full(sc.n_dense, 290.0), np.zeros(sc.n_dense),
                              sc.solver.horizon)
            self.warm_up_s[name] = time.perf_counter() - t
        return model

    def get(self, name: str):
        """(model, note) for ``name``; note is '' or says which fallback answers and why."""
        if name not in MODEL_NAMES:
            raise ValueError(f'unknown model {name!r} (choose from {", ".join(MODEL_NAMES)})')
        if name in self.fallback_reasons:
            return self.models[name], (f'{name} unavailable ({self.fallback_reasons[name]}); '
                                       f'answered by fallback model {self.fallback}')
        return self.models[name], ''

    def in_use(self, name: str) -> str:
        """Name of the model that actually answers for ``name``."""
        return self.fallback if name in self.fallback_reasons else name


def bucket_nodalizations(sc: Spacecraft) -> list:
    """One nodalization (within the node limits) per padding bucket of the solver that
    variable-nodalization models can reach, from the fewest nodes up."""
    from .solver import BUCKETS, bucket_size
    lim = sc.node_limits
    out, seen = [], set()
    nod = [lim.min] * len(sc.surfaces)
    top = sc.node_total([lim.max] * len(sc.surfaces))
    targets = sorted({bucket_size(t) for t in (*BUCKETS, top) if t <= bucket_size(top)})
    for target in targets:
        # Grow the nodalization (largest step that stays within the bucket) into it.
        while bucket_size(sc.node_total(nod)) < target:
            steps = []
            for i in range(len(nod)):
                if nod[i] < lim.max:
                    trial = nod[:i] + [nod[i] + 1] + nod[i + 1:]
                    total = sc.node_total(trial)
                    if bucket_size(total) <= target:
                        steps.append((total, i))
            if not steps:
                break
            nod[max(steps)[1]] += 1
        b = bucket_size(sc.node_total(nod))
        if b == target and b not in seen:
            seen.add(b)
            out.append(tuple(nod))
    return out


# ============================================================================ requests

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


def _dense(physics: PhysicsSolver, name: str, values, *, kelvin: bool) -> np.ndarray:
    x = np.asarray(values, dtype=float).reshape(-1)
    return physics.check_dense(name, x, kelvin=kelvin)


def run_prediction(models: ModelSet, *, model: str, horizon_s: float, initial_temperatures_k,
                   loads_w, beta_deg: float, orbit_angle_deg: float,
                   default_model: str, default_horizon_s: float,
                   current_estimate: Callable, orbit_loads: Callable) -> PredictionResult:
    """Serve one prediction request (SPEC section 8 semantics).

    Args:
      model: a name of MODEL_NAMES, or '' for ``default_model``.
      horizon_s: seconds ahead, 0 for ``default_horizon_s``.
      initial_temperatures_k: (N,) dense K, or empty for ``current_estimate()``.
      loads_w: (N,) dense W, or empty for ``orbit_loads(beta_deg, orbit_angle_deg)[0]``.
      current_estimate: () -> (N,) the estimator's current dense temperatures.
      orbit_loads: (beta_deg, orbit_angle_deg) -> ((N,) loads W, in_eclipse).

    Raises ValueError with a one-line message naming the bad field.
    """
    physics = models.physics
    name = model.strip() if isinstance(model, str) else model
    name = name or default_model
    mdl, note = models.get(name)
    h = float(horizon_s)
    if not math.isfinite(h) or h < 0 or h > MAX_HORIZON_S:
        raise ValueError(f'horizon_s must be within (0, {MAX_HORIZON_S:g}] s '
                         f'(0 = node default {default_horizon_s:g} s), got {horizon_s!r}')
    h = h or float(default_horizon_s)
    if len(initial_temperatures_k) == 0:
        T0 = np.array(current_estimate(), dtype=float)
    else:
        T0 = _dense(physics, 'initial_temperatures_k', initial_temperatures_k, kelvin=True)
    if len(loads_w) == 0:
        b, a = float(beta_deg), float(orbit_angle_deg)
        if not math.isfinite(b) or abs(b) > 90.0:
            raise ValueError(f'beta_deg must be within [-90, 90] deg, got {beta_deg!r}')
        if not math.isfinite(a):
            raise ValueError(f'orbit_angle_deg must be finite, got {orbit_angle_deg!r}')
        Q = np.asarray(orbit_loads(b, a % 360.0)[0], float)
    else:
        Q = _dense(physics, 'loads_w', loads_w, kelvin=False)
    pred = mdl.predict(T0, Q, h)
    T = np.asarray(pred.temperatures_K, float)
    if not np.all(np.isfinite(T)):
        raise ValueError(f'model {models.in_use(name)} produced non-finite temperatures')
    mins, maxs, means = surface_stats(physics.sc, T)
    return PredictionResult(model=models.in_use(name), temperatures_k=T,
                            nodalization=tuple(int(n) for n in pred.nodalization),
                            surface_min_k=mins, surface_max_k=maxs, surface_mean_k=means,
                            compute_time_s=float(pred.compute_time_s), message=note or 'ok')


# ============================================================================ estimator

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


def orbit_period_s(sc: Spacecraft) -> float:
    """Period of the spacecraft's circular orbit, s."""
    try:
        from .orbit import orbit_period_s as period
        return float(period(sc.environment))
    except ImportError:
        a = (sc.environment.earth_radius_km + sc.environment.altitude_km) * 1e3
        return float(2.0 * math.pi * math.sqrt(a ** 3 / 3.986004418e14))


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
                 initial_temperature_k: float = 290.0, orbit_loads: Callable | None = None,
                 positions: np.ndarray | None = None):
        self.sc = sc
        self.model = model
        self.config = config or EstimatorConfig()
        self.n = sc.n_dense
        self.dt = float(sc.solver.dt)
        self.orbit_loads = orbit_loads or default_orbit_loads(sc)
        self.period_s = orbit_period_s(sc)
        if positions is None:
            from .mesh import dense_mesh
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
        x = np.asarray(x, float).reshape(-1)
        if x.shape[0] != self.n:
            raise ValueError(f'{what}: expected {self.n} values (one per dense node), '
                             f'got {x.shape[0]}')
        if not np.all(np.isfinite(x)):
            raise ValueError(f'{what}: non-finite value at dense node '
                             f'{int(np.flatnonzero(~np.isfinite(x))[0])}')
        if kelvin and np.any(x < 0):
            raise ValueError(f'{what}: negative kelvin temperature at dense node '
                             f'{int(np.flatnonzero(x < 0)[0])}')
        return x

    def set_loads(self, loads_w, stamp_s: float) -> None:
        """Dense absorbed loads (W) received at clock time ``stamp_s``."""
        self.Q = self._check(loads_w, 'loads_w', kelvin=False).copy()
        self.loads_stamp_s = float(stamp_s)
        self.loads_source = 'loads'

    @staticmethod
    def check_orbit(beta_deg: float, orbit_angle_deg: float) -> tuple:
        """Validated (beta, orbit angle in [0, 360)) in degrees; raises ValueError."""
        b, a = float(beta_deg), float(orbit_angle_deg)
        if not math.isfinite(b) or abs(b) > 90.0:
            raise ValueError(f'beta_deg must be within [-90, 90] deg, got {beta_deg!r}')
        if not math.isfinite(a):
            raise ValueError(f'orbit_angle_deg must be finite, got {orbit_angle_deg!r}')
        return b, a % 360.0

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


@dataclass
class DeadlineMonitor:
    """Counts periodic ticks that overran their period or came late (clock time)."""

    period_s: float
    overruns: int = 0
    late: int = 0
    ticks: int = 0
    last_duration_s: float = 0.0
    max_duration_s: float = 0.0
    _last_tick_s: float | None = field(default=None, repr=False)

    def record(self, clock_s: float, duration_s: float) -> None:
        self.ticks += 1
        self.last_duration_s = duration_s
        self.max_duration_s = max(self.max_duration_s, duration_s)
        if duration_s > self.period_s:
            self.overruns += 1
        if self._last_tick_s is not None and clock_s - self._last_tick_s > 2.0 * self.period_s:
            self.late += 1
        self._last_tick_s = clock_s

    @property
    def misses(self) -> int:
        return self.overruns + self.late
