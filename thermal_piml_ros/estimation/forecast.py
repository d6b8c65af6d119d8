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
Forecasts along the orbit.

The core of ``~/forecast_temperatures`` and of ``thermal-piml forecast`` (both call
:func:`forecast`).

A forecast starts from a dense state at an orbit position (beta, orbit angle) and runs
``horizon_s`` ahead (up to :data:`MAX_ORBITS` orbits). The loads follow the orbit
(eclipse entry and exit where they fall) plus a **schedule** of extra dissipation: each
entry adds ``power_W`` to one surface from ``start_s`` to ``end_s`` (seconds after the
start), spread over the surface's dense nodes by area; overlapping entries add.

Models chain their own horizon in **segments**, loads held constant at their time
average over a segment (:func:`piece_loads`: the orbit loads with the segment split at
eclipse edges, plus the scheduled power times the part of the segment it covers):

* learned models (piml-a, piml-as, ann): segments of ``solver.horizon`` (50 s) from the
  start, the last one shorter; the transfer network picks one nodalization per segment.
  Output times inside a segment are states of the same segment solve
  (:meth:`PimlModel.chain_segments <thermal_piml_ros.models.piml.PimlModel.chain_segments>`,
  one XLA call per segment: :mod:`~thermal_piml_ros.physics.segment_solver`). The ann
  predicts 50 s only, so its output interval and horizon must be multiples of 50 s.
* fixed-nodalization physics models (hf, lf): segments of at most 50 s that also end at
  every eclipse entry / exit, every schedule start / end and every output time, so the
  loads step exactly there; the whole chain is one jitted ``lax.scan`` on the model's
  coarse state (:func:`chain_fixed`).

Reported per output time: per-surface min / max / mean; over every *piece* end (segment
ends and output times): per-surface extremes with their times and the first WARN and ERROR
crossing against the limits (:func:`~.limits.limit_level`). Every load vector and every
state is checked with :mod:`~thermal_piml_ros.physics.physical_bounds` before it is
used or returned. Bad input raises ``ValueError`` with one line naming the field.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import time
from typing import Callable, Mapping, Sequence

import jax
import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.validation import check_beta, check_orbit_angle
from thermal_piml_ros.estimation.limits import ERROR, limit_level, SurfaceLimits, WARN
from thermal_piml_ros.geometry.mesh import surface_node_areas
from thermal_piml_ros.geometry.orbit import eclipse_half_angle_deg, orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.models.base import ThermalModel
from thermal_piml_ros.models.error_bounds import bound_fields, NO_BOUNDS, with_floor_bounds
from thermal_piml_ros.models.names import PIML_MODELS
from thermal_piml_ros.models.physical import FixedNodalizationModel
from thermal_piml_ros.models.piml import PimlModel
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.embedded_model import (batch_surface_stats, coarse_inputs,
                                                     dense_output, PhysicsSolver)
from thermal_piml_ros.physics.physical_bounds import check_loads, check_temperatures

MAX_ORBITS = 3            # longest horizon, in orbit periods
MAX_OUTPUTS = 2000        # most output times (t = 0 included) a forecast returns
LEARNED_SEGMENT_MODELS = ('piml-a', 'piml-as', 'ann')
FIXED_HORIZON_MODELS = ('ann',)     # predict exactly one segment length, nothing shorter
PERIODIC_ORBITS = (12, 1)  # default initial state: lf orbits, then hf orbits (periodic_state)


@dataclass(frozen=True)
class ScheduleEntry:
    """Extra dissipation: ``power_w`` W on ``surface`` from ``start_s`` to ``end_s``."""

    surface: str
    start_s: float
    end_s: float
    power_w: float


@dataclass
class ForecastResult:
    """One forecast. Arrays: T output times, S surfaces, M segments, N dense nodes."""

    model: str
    surface_names: list
    times_s: np.ndarray            # (T,)
    surface_min_k: np.ndarray      # (T, S)
    surface_max_k: np.ndarray      # (T, S)
    surface_mean_k: np.ndarray     # (T, S)
    extremes: dict                 # surface -> {min_K, min_at_s, max_K, max_at_s}
    first_warn_s: dict             # surface -> seconds or None
    first_error_s: dict            # surface -> seconds or None
    segment_end_s: np.ndarray      # (M,) end of every segment (loads and nodalization held)
    nodalizations: list            # M lists of S nodes per dimension, one per segment
    compute_time_s: float
    temperatures_k: np.ndarray | None = None     # (T, N) when asked
    message: str = 'ok'
    initial_state: str = 'given'   # 'given' or how the default state was made
    error_bounds_k: np.ndarray | None = None     # (T, 3, S) bounds on |error| of min/max/mean
    coverage: float = math.nan     # the stated coverage of error_bounds_k
    bounds_note: str = NO_BOUNDS   # 'ok' with bounds, else why there are none
    physics_floor: bool = False    # the physics floor served at least one segment
    floor_from_s: float | None = None  # start of the first segment the floor served

    def set_bounds(self, bounds, coverage: float, note: str = '') -> None:
        """Attach the (T, 3, S) error bounds at the output times (None: none, ``note`` why)."""
        self.error_bounds_k = None if bounds is None else np.asarray(bounds, float)
        self.coverage = float(coverage)
        self.bounds_note = 'ok' if bounds is not None else (note or NO_BOUNDS)

    def as_dict(self, dense: bool = False) -> dict:
        """Return the JSON of ``thermal-piml forecast`` (keys as the issue lists)."""
        out = {'model': self.model, 'times_s': [float(t) for t in self.times_s],
               'surface_names': list(self.surface_names),
               'surface_min_K': self.surface_min_k.tolist(),
               'surface_max_K': self.surface_max_k.tolist(),
               'surface_mean_K': self.surface_mean_k.tolist(),
               'extremes': self.extremes, 'first_warn_s': self.first_warn_s,
               'first_error_s': self.first_error_s,
               'nodalizations': [list(map(int, n)) for n in self.nodalizations],
               'compute_time_s': float(self.compute_time_s),
               'physics_floor': bool(self.physics_floor), 'message': self.message}
        out.update(bound_fields(self.error_bounds_k, self.coverage, self.bounds_note))
        if dense:
            out['temperatures_K'] = self.temperatures_k.tolist()
        return out


# ---------------------------------------------------------------------------- input checks
def max_horizon_s(sc: Spacecraft) -> float:
    return MAX_ORBITS * orbit_period_s(sc.environment)


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f'{name} must be a number, got {value!r}')
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return x


def _steps(name: str, seconds: float, dt: float) -> int:
    """``seconds`` as a whole number of solver steps (else ValueError naming ``name``)."""
    n = int(round(seconds / dt))
    if abs(n * dt - seconds) > 1e-6 * max(1.0, dt):
        raise ValueError(f'{name} must be a multiple of the solver step {dt:g} s, got {seconds:g}')
    return n


def check_schedule(sc: Spacecraft, schedule, horizon_s: float) -> list:
    """
    Return the schedule entries checked, as :class:`ScheduleEntry`.

    Entries are ScheduleEntry or dicts with surface/start_s/end_s/power_W; each must be
    inside [0, horizon_s], end after start, power finite and >= 0, surface known. The
    message names the entry: ``schedule[1].end_s: ...``.
    """
    out = []
    for i, e in enumerate(schedule or ()):
        where = f'schedule[{i}]'
        if isinstance(e, ScheduleEntry):
            vals = {'surface': e.surface, 'start_s': e.start_s, 'end_s': e.end_s,
                    'power_W': e.power_w}
        elif isinstance(e, Mapping):
            vals = dict(e)
            missing = [k for k in ('surface', 'start_s', 'end_s', 'power_W') if k not in vals]
            if missing:
                raise ValueError(f'{where}: missing "{missing[0]}"')
            extra = sorted(set(vals) - {'surface', 'start_s', 'end_s', 'power_W'})
            if extra:
                raise ValueError(f'{where}: unknown key "{extra[0]}" (keys: surface, start_s, '
                                 f'end_s, power_W)')
        else:
            raise ValueError(f'{where} must be an object with surface, start_s, end_s, power_W')
        surface = vals['surface']
        if not isinstance(surface, str) or surface not in sc.surface_names:
            raise ValueError(f'{where}.surface: unknown surface {surface!r} (surfaces: '
                             f'{", ".join(sc.surface_names)})')
        start = _number(f'{where}.start_s', vals['start_s'])
        end = _number(f'{where}.end_s', vals['end_s'])
        power = _number(f'{where}.power_W', vals['power_W'])
        if start < 0:
            raise ValueError(f'{where}.start_s must be >= 0 s, got {start:g}')
        if not end > start:
            raise ValueError(f'{where}.end_s ({end:g} s) must be after start_s ({start:g} s)')
        if end > horizon_s + 1e-9:
            raise ValueError(f'{where}.end_s ({end:g} s) is past the horizon ({horizon_s:g} s)')
        if power < 0:
            raise ValueError(f'{where}.power_W must be >= 0 W, got {power:g}')
        out.append(ScheduleEntry(surface, start, end, power))
    return out


def output_times(horizon_s: float, interval_s: float, dt: float) -> np.ndarray:
    """0, interval, 2 interval, ... and the horizon itself (in whole solver steps), s."""
    n_h, n_i = int(round(horizon_s / dt)), int(round(interval_s / dt))
    steps = list(range(0, n_h + 1, n_i))
    if steps[-1] != n_h:
        steps.append(n_h)
    return np.asarray(steps, np.int64)


# ---------------------------------------------------------------------------- the loads
def eclipse_edges_s(sc: Spacecraft, beta_deg: float, angle0_deg: float, horizon_s: float):
    """Return the times (s after the start) of every eclipse entry and exit in (0, horizon_s)."""
    half = eclipse_half_angle_deg(sc.environment, beta_deg)
    if half <= 0.0:
        return np.zeros(0)
    period = orbit_period_s(sc.environment)
    edges = []
    for k in range(-1, int(horizon_s / period) + 2):
        for a in (180.0 - half, 180.0 + half):
            t = ((a + 360.0 * k) - angle0_deg) / 360.0 * period
            if 0.0 < t < horizon_s:
                edges.append(t)
    return np.sort(np.asarray(edges))


def surface_weights(sc: Spacecraft) -> np.ndarray:
    """(S, N): the fraction of a surface's power that each dense node gets (by area)."""
    W = np.zeros((len(sc.surfaces), sc.n_dense))
    for i, (s, sl) in enumerate(zip(sc.surfaces, sc.dense_slices())):
        a = surface_node_areas(s, sc.node_limits.dense)
        W[i, sl] = a / a.sum()
    return W


def piece_loads(sc: Spacecraft, bounds_s: np.ndarray, *, beta_deg: float, angle0_deg: float,
                schedule: Sequence[ScheduleEntry], orbit_loads: Callable) -> np.ndarray:
    """
    Return the (M, N) loads of each piece [bounds_s[k], bounds_s[k+1]].

    The time average of the orbit loads (the piece split at eclipse edges, each part at
    its midpoint) plus the scheduled power times the part of the piece it covers.
    """
    period = orbit_period_s(sc.environment)
    horizon = float(bounds_s[-1])
    edges = eclipse_edges_s(sc, beta_deg, angle0_deg, horizon)
    M = len(bounds_s) - 1
    Q = np.zeros((M, sc.n_dense))
    for k in range(M):
        a, b = float(bounds_s[k]), float(bounds_s[k + 1])
        cuts = [a, *edges[(edges > a) & (edges < b)], b]
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            angle = angle0_deg + 0.5 * (lo + hi) / period * 360.0
            Q[k] += (hi - lo) / (b - a) * np.asarray(orbit_loads(beta_deg, angle % 360.0)[0],
                                                     float)
    if schedule:
        W = surface_weights(sc)
        a, b = bounds_s[:-1], bounds_s[1:]
        for e in schedule:
            overlap = np.clip(np.minimum(b, e.end_s) - np.maximum(a, e.start_s), 0.0, None)
            Q += (e.power_w * overlap / (b - a))[:, None] * W[sc.surface_index(e.surface)]
    return Q


def piece_bounds(sc: Spacecraft, model_name: str, *, horizon_steps: int, outputs: np.ndarray,
                 beta_deg: float, angle0_deg: float, schedule: Sequence[ScheduleEntry],
                 fixed: bool) -> np.ndarray:
    """
    Return the piece boundaries in solver steps, 0 ... horizon_steps.

    Every multiple of the segment length, every output time and, for ``fixed`` models,
    every eclipse and schedule edge (then pieces and segments are the same).
    """
    dt = sc.solver.dt
    seg = int(round(sc.solver.horizon / dt))
    cuts = set(range(0, horizon_steps + 1, seg)) | {int(o) for o in outputs}
    cuts.add(horizon_steps)
    if fixed:
        edges = eclipse_edges_s(sc, beta_deg, angle0_deg, horizon_steps * dt)
        cuts |= {int(round(t / dt)) for t in edges}
        for e in schedule:
            cuts |= {int(round(e.start_s / dt)), int(round(e.end_s / dt))}
    b = np.asarray(sorted(c for c in cuts if 0 <= c <= horizon_steps), np.int64)
    if model_name in FIXED_HORIZON_MODELS and np.any(np.diff(b) != seg):
        raise ValueError(f'output_interval_s and horizon_s must be multiples of '
                         f'{sc.solver.horizon:g} s for the {model_name} model (it predicts '
                         f'{sc.solver.horizon:g} s ahead only)')
    return b


# ---------------------------------------------------------------------------- the solves
def _pow2(n: int) -> int:
    p = 8
    while p < n:
        p *= 2
    return p


@jax.jit
def _chain(op, T0, Q_seq, n_steps):
    """Pieces k = 0..M-1 of ``n_steps[k]`` explicit steps with loads Q_seq[k] held; (M, P)."""
    def piece(T, x):
        T = solver.rollout(op, T, x[0], x[1])
        return T, T
    return jax.lax.scan(piece, T0, (Q_seq, n_steps))[1]


def chain_fixed(physics: PhysicsSolver, nod: tuple, T0, Q_seq, n_steps) -> np.ndarray:
    """
    Return the dense states (M, N) at the end of each piece.

    One jitted scan on the coarse state of the fixed nodalization ``nod``. The piece count
    is padded to a power of two (padding pieces have 0 steps), so few shapes compile.
    """
    sc = physics.sc
    net = physics.network(nod, 'fixed')
    M = len(n_steps)
    P = _pow2(M)
    Q_pad = np.concatenate([Q_seq, np.repeat(Q_seq[-1:], P - M, axis=0)])
    steps = np.concatenate([np.asarray(n_steps, np.int64), np.zeros(P - M, np.int64)])
    T0c, Qc = coarse_inputs(sc, nod, T0, Q_pad)
    physics.check_stable(net, T0)
    out = _chain(net.op, net.to_internal(T0c, 1.0), net.to_internal(Qc), steps)
    return dense_output(sc, nod, T0, T0c, net.to_external(np.asarray(out)[:M]))


def _chain_model(model: ThermalModel, T0, Q_seg, bounds, seg_bounds):
    """
    Chain ``model.predict`` over the pieces, each with the loads of its segment.

    Returns (dense states (M, N) at the piece ends, the nodalization of every segment).
    """
    T = np.asarray(T0, float)
    out, nods = np.empty((len(bounds) - 1, T.size)), []
    seg_of = np.searchsorted(seg_bounds, bounds[:-1], side='right') - 1
    dt = model.sc.solver.dt
    for k in range(len(bounds) - 1):
        pred = model.predict(T, Q_seg[seg_of[k]], (bounds[k + 1] - bounds[k]) * dt)
        T = np.asarray(pred.temperatures_K, float)
        out[k] = T
        if bounds[k] in seg_bounds:
            nods.append(list(pred.nodalization))
    return out, nods


# ---------------------------------------------------------------------------- the forecast
def forecast(model: ThermalModel, *, initial_temperatures_k, beta_deg, orbit_angle_deg,
             horizon_s, output_interval_s, orbit_loads: Callable,
             limits: Mapping[str, SurfaceLimits], schedule=(), want_dense: bool = False,
             model_name: str | None = None, error_bounds=None) -> ForecastResult:
    """
    Forecast ``horizon_s`` ahead with ``model`` (see the module docstring).

    :param initial_temperatures_k: (N,) dense K at the start.
    :param beta_deg: the orbit's beta angle.
    :param orbit_angle_deg: the orbit angle at the start.
    :param horizon_s: in (0, MAX_ORBITS periods], a multiple of the solver step.
    :param output_interval_s: in (0, horizon_s], a multiple of the solver step; at most
        MAX_OUTPUTS output times.
    :param orbit_loads: (beta_deg, orbit_angle_deg) -> ((N,) loads W, in_eclipse).
    :param limits: surface -> SurfaceLimits (surfaces without limits get no crossings).
    :param schedule: ScheduleEntry or dicts (see :func:`check_schedule`).
    :param model_name: the name reported (default ``model.name``).
    :param error_bounds: a :class:`~thermal_piml_ros.models.error_bounds.ServedBounds` or
        None: the result carries the bounds of the model ``model_name`` at the output
        times, and a surface is at WARN also where its bound reaches past a limit
        (max + bound > max_k or min - bound < min_k).

    Raises ValueError with a one-line message naming the bad field.
    """
    t_start = time.perf_counter()
    physics = model.physics
    sc = physics.sc
    dt = sc.solver.dt
    name = model_name or model.name
    beta = check_beta(beta_deg)
    angle0 = check_orbit_angle(orbit_angle_deg)
    h = _number('horizon_s', horizon_s)
    h_max = max_horizon_s(sc)
    if not 0 < h <= h_max + 1e-9:
        raise ValueError(f'horizon_s must be within (0, {h_max:.1f}] s ({MAX_ORBITS} orbits), '
                         f'got {h:g}')
    h_steps = _steps('horizon_s', h, dt)
    interval = _number('output_interval_s', output_interval_s)
    if not 0 < interval <= h:
        raise ValueError(f'output_interval_s must be within (0, horizon_s = {h:g}] s, '
                         f'got {interval:g}')
    i_steps = _steps('output_interval_s', interval, dt)
    n_out = h_steps // i_steps + 1 + (1 if h_steps % i_steps else 0)
    if n_out > MAX_OUTPUTS:
        raise ValueError(f'output_interval_s: {interval:g} s over {h:g} s gives {n_out} output '
                         f'times, more than the cap of {MAX_OUTPUTS}')
    entries = check_schedule(sc, schedule, h)
    T0 = check_temperatures('initial_temperatures_k', np.asarray(
        initial_temperatures_k, float).reshape(-1), sc)
    outputs = output_times(h, interval, dt)
    fixed = isinstance(model, FixedNodalizationModel)
    bounds = piece_bounds(sc, name, horizon_steps=h_steps, outputs=outputs, beta_deg=beta,
                          angle0_deg=angle0, schedule=entries, fixed=fixed)
    bounds_s = bounds * dt

    def loads(b):
        what = 'loads (orbit + schedule)' if entries else 'orbit loads'
        return check_loads(what, piece_loads(
            sc, b * dt, beta_deg=beta, angle0_deg=angle0, schedule=entries,
            orbit_loads=orbit_loads), sc)
    floor_log = []
    if fixed:
        seg_bounds = bounds
        states = chain_fixed(physics, model.nodalization, T0, loads(bounds), np.diff(bounds))
        nods = [list(model.nodalization)] * (len(bounds) - 1)
    else:
        seg = int(round(sc.solver.horizon / dt))
        seg_bounds = np.unique(np.concatenate([np.arange(0, h_steps, seg), [h_steps]]))
        if isinstance(model, PimlModel):
            chain = functools.partial(model.chain_segments, floor_log=floor_log)
        else:
            chain = functools.partial(_chain_model, model)
        states, nods = chain(T0, loads(seg_bounds), bounds, seg_bounds)
    states = check_temperatures(f'{name} forecast', states, sc)
    all_states = np.concatenate([T0[None], states])          # at bounds (t = 0 included)
    stats = batch_surface_stats(sc, all_states)                      # (M+1, 3, S)
    at_out = np.searchsorted(bounds, outputs)
    names = sc.surface_names
    floor_from_s = seg_bounds[floor_log[0][0]] * dt if floor_log else None
    err, coverage, note = (None, math.nan, '') if error_bounds is None else \
        forecast_bounds(error_bounds, name, bounds_s, floor_from_s)  # (M+1, 3, S) K
    extremes, warn, error = {}, {}, {}
    for j, s in enumerate(names):
        lo, hi = stats[:, 0, j], stats[:, 1, j]
        i_lo, i_hi = int(np.argmin(lo)), int(np.argmax(hi))
        extremes[s] = {'min_K': float(lo[i_lo]), 'min_at_s': float(bounds_s[i_lo]),
                       'max_K': float(hi[i_hi]), 'max_at_s': float(bounds_s[i_hi])}
        warn[s] = error[s] = None
        lim = limits.get(s)
        if lim is None:
            continue
        for i in range(len(bounds)):
            level = limit_level(float(lo[i]), float(hi[i]), lim)[0]
            if level < WARN and err is not None and (hi[i] + err[i, 1, j] > lim.max_k or
                                                     lo[i] - err[i, 0, j] < lim.min_k):
                level = WARN                 # within the error bound of a limit
            if level >= WARN and warn[s] is None:
                warn[s] = float(bounds_s[i])
            if level == ERROR:
                error[s] = float(bounds_s[i])
                break
    result = ForecastResult(
        model=name, surface_names=list(names), times_s=outputs * dt,
        surface_min_k=stats[at_out, 0], surface_max_k=stats[at_out, 1],
        surface_mean_k=stats[at_out, 2], extremes=extremes, first_warn_s=warn,
        first_error_s=error, segment_end_s=seg_bounds[1:] * dt, nodalizations=nods,
        compute_time_s=time.perf_counter() - t_start,
        temperatures_k=all_states[at_out] if want_dense else None,
        message=floor_summary(model, floor_log, len(seg_bounds) - 1, nods) or 'ok',
        physics_floor=bool(floor_log), floor_from_s=floor_from_s)
    if error_bounds is not None:
        result.set_bounds(None if err is None else err[at_out], coverage, note)
    return result


def floor_summary(model, floor_log: list, n_segments: int, nods=()) -> str:
    """
    Return '' or the one-line note of the forecast segments served by the physics floor.

    ``nods``: every segment's nodalization; floor segments refined beyond the floor
    nodalization are named with their surfaces.
    """
    if not floor_log:
        return ''
    top = max(score for _, score in floor_log)
    base = np.asarray(model.floor_nodalization)
    refined = [np.asarray(nods[k]) != base for k, _ in floor_log if k < len(nods)]
    refined = [r for r in refined if r.any()]
    more = ''
    if refined:
        names = [model.sc.surface_names[j] for j in np.flatnonzero(np.any(refined, axis=0))]
        more = (f'; dense mesh on {", ".join(names)} in {len(refined)} of them: load beyond '
                'training')
    return (f'{model.name}: input outside training data in {len(floor_log)} of {n_segments} '
            f'segments (novelty up to {top:.3g} > {model.novelty.threshold:.3g}): physics '
            f'floor ({model.floor_kind} nodalization, no shift) there{more}')


def forecast_bounds(error_bounds, name: str, elapsed_s, floor_from_s=None):
    """
    Return (bounds (M, 3, S), coverage, note) of a forecast at ``elapsed_s``.

    The model's own table; from ``floor_from_s`` on (the start of the first segment the
    physics floor served) the larger of it and the floor's (lf's) table, since the
    floor's errors stay in the state the later segments start from.
    """
    err, coverage, note = error_bounds.lookup(name, elapsed_s)
    if floor_from_s is None or err is None:
        return err, coverage, note
    floor_err = error_bounds.lookup(name, elapsed_s, regime='fallback')[0]
    if floor_err is None:
        return None, math.nan, f'{NO_BOUNDS} (none fitted for the physics floor)'
    return with_floor_bounds(err, floor_err, elapsed_s, floor_from_s), coverage, note


# ---------------------------------------------------------------------------- default state
@functools.lru_cache(maxsize=32)
def _periodic(physics: PhysicsSolver, beta: float, angle: float, orbit_loads: Callable):
    from thermal_piml_ros.models.registry import create_model
    sc = physics.sc
    period = orbit_period_s(sc.environment)
    T = np.full(sc.n_dense, DEFAULT_TEMPERATURE_K)
    h = round(period / sc.solver.dt) * sc.solver.dt
    for name, n_orbits in zip(('lf', 'hf'), PERIODIC_ORBITS):
        model = create_model(name, physics)
        for _ in range(n_orbits):
            res = forecast(model, initial_temperatures_k=T, beta_deg=beta, orbit_angle_deg=angle,
                           horizon_s=h, output_interval_s=h, orbit_loads=orbit_loads,
                           limits={}, want_dense=True)
            T = res.temperatures_k[-1]
    T.setflags(write=False)
    return T


def periodic_state(physics: PhysicsSolver, beta_deg: float, orbit_angle_deg: float,
                   orbit_loads: Callable) -> np.ndarray:
    """
    Return the orbit's (near-)periodic dense state at ``orbit_angle_deg``.

    From a uniform DEFAULT_TEMPERATURE_K (290 K), PERIODIC_ORBITS[0] orbits of lf (the
    slow modes settle) then PERIODIC_ORBITS[1] of hf (the fine structure), orbit loads
    only. A further hf orbit moves it by at most 0.2 K (0.4 K after two; beta 0 and
    60 deg, orbit angle 90 deg). Cached in memory per spacecraft, beta, angle and loads
    callable.
    """
    return _periodic(physics, check_beta(beta_deg), check_orbit_angle(orbit_angle_deg),
                     orbit_loads).copy()


def run_forecast(models, *, model: str, default_model: str, initial_temperatures_k,
                 current_estimate: Callable, schedule_surface=(), schedule_start_s=(),
                 schedule_end_s=(), schedule_power_w=(), **kwargs) -> ForecastResult:
    """
    Serve one ``~/forecast_temperatures`` request with a ModelSet.

    The models come from a :class:`~thermal_piml_ros.estimation.model_set.ModelSet`:
    ``model`` '' is ``default_model``, an empty ``initial_temperatures_k`` is
    ``current_estimate()``, the schedule comes as parallel arrays; the rest goes to
    :func:`forecast`. The result names the model that actually answered and carries the
    fallback note and the physics-floor note (:func:`floor_summary`) as its message.
    """
    name = (model.strip() if isinstance(model, str) else model) or default_model
    mdl, note = models.get(name)
    n = len(schedule_surface)
    if not len(schedule_start_s) == len(schedule_end_s) == len(schedule_power_w) == n:
        raise ValueError(f'schedule: schedule_surface, schedule_start_s, schedule_end_s and '
                         f'schedule_power_w must have one element per entry, got {n}, '
                         f'{len(schedule_start_s)}, {len(schedule_end_s)}, '
                         f'{len(schedule_power_w)}')
    schedule = [ScheduleEntry(str(s), float(a), float(b), float(p)) for s, a, b, p in
                zip(schedule_surface, schedule_start_s, schedule_end_s, schedule_power_w)]
    T0 = np.asarray(initial_temperatures_k, float).reshape(-1)
    if T0.size == 0:
        T0 = np.asarray(current_estimate(), float)
    res = forecast(mdl, initial_temperatures_k=T0, schedule=schedule,
                   model_name=models.in_use(name), **kwargs)
    floor = res.message if res.physics_floor else ''
    if res.physics_floor:
        models.count_floor(models.in_use(name))
    res.message = '; '.join(m for m in (note, floor) if m) or 'ok'
    return res


def warm_up_forecast(models, names=('lf',), pieces=(128, 256), segment_pieces=(2,)) -> float:
    """
    Compile the forecast chains; return the seconds taken.

    The chain of the fixed-nodalization models ``names`` of ``models`` (a ModelSet) is
    compiled for the padded piece counts ``pieces`` (a one-orbit forecast at 60 s outputs
    has 182 pieces: 256). The PIML segment solve (one compile per padding bucket and padded
    piece count) is compiled for the buckets of the served PIML models' checkpoint
    nodalizations at the padded piece counts ``segment_pieces`` (at output intervals of one
    segment or more a segment has 1 or 2 pieces: 2); another bucket or piece count compiles
    on its first forecast (about 0.7 s); so are the physics floor's runs of segments.
    """
    t = time.perf_counter()
    physics = models.physics
    sc = physics.sc
    T0 = np.full(sc.n_dense, DEFAULT_TEMPERATURE_K)
    Q = np.zeros((1, sc.n_dense))
    for name in names:
        model, _ = models.get(name)
        for P in pieces:
            chain_fixed(physics, model.nodalization, T0, np.repeat(Q, P, 0), [1] * P)
    done = set()
    for name in PIML_MODELS:
        model = models.models.get(name)
        if name in models.fallback_reasons or not isinstance(model, PimlModel):
            continue
        todo = {}
        for nod in model.nodalizations:
            key = (solver.bucket_size(sc.node_total(nod)), model.cfg.increment)
            if key not in done:
                done.add(key)
                todo[key] = nod
        model.warm_up_segments(list(todo.values()), segment_pieces)
        if model.novelty is not None and (model.floor_nodalization, 'floor') not in done:
            done.add((model.floor_nodalization, 'floor'))
            model.warm_up_floor_runs(segment_pieces)
    return time.perf_counter() - t
