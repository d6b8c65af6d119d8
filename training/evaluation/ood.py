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
The out-of-distribution suite of ``thermal-piml evaluate``: requests as a planner makes them.

The held-out odd orbits measure interpolation between training orbits. The suite asks
what a planner asks: a start far from any periodic orbit state, an instrument or a heater
switched on, a sudden load drop, a strong local load, horizons up to 30 min and a whole
orbit. Every case is a fixed formula (no random numbers), so two runs on one machine give
the same table; it is the measuring stick of later work on the learned models.

**The cases** (:data:`STEP_CASES`, :data:`ORBIT_CASES`; the start states, loads and
surfaces are written into each case's ``description``):

* step cases: one start state, loads held constant, and (``instrument_on``,
  ``heater_on``) a constant dissipation spread over one surface by area (the
  ``schedule`` of :mod:`thermal_piml_ros.estimation.forecast`), each run to every horizon
  of :data:`HORIZONS_S`; the case ``hot_start_300s`` is the step case ``hot_start`` at
  300 s;
* orbit cases: one orbit (:func:`orbit_horizon_s`: the largest multiple of the 50 s
  segment within the orbit period) with the loads following the orbit, outputs every
  50 s.

**How a model runs a case**: every model, truth included, runs through
:func:`thermal_piml_ros.estimation.forecast.forecast`, the code behind
``~/forecast_temperatures`` (step cases: with a loads callable that returns the case's
constant loads). Learned models (piml-a, piml-as, ann) chain their 50 s horizon; hf and
lf step to the horizon on their own mesh (no resampling in between).

**Truth**: source ``python``: the hf forecast (the package's model on the dense mesh),
so hf's own row is 0 by construction. Source ``td`` (the models trained on the synthetic
TD-format data): the reference solver (:mod:`thermal_piml_ros.training.reference_solver`:
BDF on the 2x finer mesh, reported as dense-cell means) from the same start, with the
same constant loads (step cases) or its continuous orbit-load table (orbit cases), plus
the same dissipation.

**Metrics** per case and model (:func:`case_metrics`), over every output row of the case
(one row for a step case, every 50 s for an orbit case) and every dense node: ``mae_K``,
``rmse_K``, ``surface_max_err_K`` (worst over surfaces and rows of |max pred - max
truth| on that surface: the figure a limit check uses), ``surface_min_err_K`` (the same
for minima). A model whose forecast fails (non-physical state, refused input) has
``failed`` with the one-line reason instead. ``worse_than_lf`` lists the models whose
MAE is above lf's by more than :data:`FLOAT_NOISE_K` (failures included): the physics
floor solves as LF does, in another order of the float sums.

**Outside the training distribution** (:func:`distribution_check`): the novelty score
of :mod:`thermal_piml_ros.models.novelty` (the one the PIML models' physics floor uses),
fitted on the source's training split: 44 features per state and loads (per surface the
min, max and mean start temperature and the total absorbed load), standardized and
whitened by the training covariance (a Mahalanobis distance). A case's
*training distance* is the distance of its features (start state, loads at the start,
dissipation included) to the nearest training sample; the yardstick is the largest such
distance among the held-out (odd-orbit) samples, which lie between training orbits. A
case is ``outside_training`` when its distance exceeds that yardstick, and
``above_floor_threshold`` when it exceeds the score's own threshold (the largest
leave-one-out distance within the training split), where the PIML models take the floor.
``loads_beyond_training_W`` adds how far a surface's total load lies outside that
surface's training range, the largest over surfaces (0: inside), and
``node_loads_beyond_training_W`` how far a dense node's load exceeds the largest that
node had in training.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.estimation.forecast import (forecast, periodic_state, ScheduleEntry,
                                                  surface_weights)
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.models.novelty import NoveltyScore
from thermal_piml_ros.physics.embedded_model import batch_surface_stats, PhysicsSolver
from thermal_piml_ros.physics.physical_bounds import check_loads, check_temperatures

FLOAT_NOISE_K = 1e-9     # MAE differences below this are float reassociation, not worse
HORIZONS_S = (50.0, 300.0, 900.0, 1800.0)
OUTPUT_INTERVAL_S = 50.0      # rows of an orbit case; also the learned models' segment
HOT_START_K = 330.0           # below the default spacecraft's hot equilibrium (about 382 K)
COLD_START_K = 230.0
BETA_DEG = 45.0               # the beta of a held-out orbit of the default dataset
INSTRUMENT_SURFACE = 'optical_bench'
INSTRUMENT_W = 20.0
HEATER_W = 5.0
LOCAL_LOAD_W = 30.0
LOCAL_PATCH = 2               # a LOCAL_PATCH x LOCAL_PATCH block of dense nodes (2D surface)


@dataclass(frozen=True)
class Start:
    """A start state: ``uniform`` at ``kelvin``, or the ``periodic`` orbit state."""

    kind: str                 # 'uniform' | 'periodic'
    kelvin: float = 0.0
    beta_deg: float = 0.0
    orbit_angle_deg: float = 0.0


@dataclass(frozen=True)
class CaseSpec:
    """
    One row of the suite's table (see the module docstring).

    ``loads_at``: (beta, orbit angle) of the orbit loads (held constant in a step case;
    the start of the orbit in an orbit case). ``dissipation_w``: a constant power spread
    by area over ``surface`` (``'coldest'``: the start state's coldest surface by mean).
    ``patch_w``: a power spread equally over a small block of ``surface``'s dense nodes.
    """

    name: str
    what: str
    start: Start
    loads_at: tuple
    surface: str | None = None
    dissipation_w: float = 0.0
    patch_w: float = 0.0


STEP_CASES = (
    CaseSpec('hot_start', f'uniform {HOT_START_K:g} K start; orbit loads of beta '
             f'{BETA_DEG:g} deg at orbit noon (sunlit) held', Start('uniform', HOT_START_K),
             (BETA_DEG, 0.0)),
    CaseSpec('cold_start', f'uniform {COLD_START_K:g} K start; orbit loads of beta '
             f'{BETA_DEG:g} deg at orbit midnight (eclipse) held',
             Start('uniform', COLD_START_K), (BETA_DEG, 180.0)),
    CaseSpec('instrument_on', f'periodic state of beta {BETA_DEG:g} deg at orbit angle 90 deg; '
             f'its orbit loads held plus {INSTRUMENT_W:g} W on {{surface}} spread by area '
             '(an instrument switched on)', Start('periodic', 0.0, BETA_DEG, 90.0),
             (BETA_DEG, 90.0), INSTRUMENT_SURFACE, dissipation_w=INSTRUMENT_W),
    CaseSpec('heater_on', f'periodic state of beta {BETA_DEG:g} deg at orbit midnight '
             f'(eclipse); its orbit loads held plus {HEATER_W:g} W on its coldest surface, '
             '{surface}, spread by area (a heater switched on)',
             Start('periodic', 0.0, BETA_DEG, 180.0), (BETA_DEG, 180.0), 'coldest',
             dissipation_w=HEATER_W),
    CaseSpec('load_drop', f'periodic state of beta {BETA_DEG:g} deg at orbit noon (sunlit); '
             'loads set to those of orbit midnight (eclipse) and held',
             Start('periodic', 0.0, BETA_DEG, 0.0), (BETA_DEG, 180.0)),
    CaseSpec('local_load', f'periodic state of beta {BETA_DEG:g} deg at orbit angle 90 deg; '
             f'its orbit loads held plus {LOCAL_LOAD_W:g} W on {{patch}} of {{surface}}',
             Start('periodic', 0.0, BETA_DEG, 90.0), (BETA_DEG, 90.0), INSTRUMENT_SURFACE,
             patch_w=LOCAL_LOAD_W),
)
ORBIT_CASES = (
    CaseSpec('orbit_hot_start', f'uniform {HOT_START_K:g} K start at orbit noon, beta '
             f'{BETA_DEG:g} deg; {{horizon}} with the loads following the orbit',
             Start('uniform', HOT_START_K), (BETA_DEG, 0.0)),
    CaseSpec('orbit_instrument', f'periodic state of beta {BETA_DEG:g} deg at orbit noon; '
             f'{{horizon}} with the loads following the orbit plus {INSTRUMENT_W:g} W '
             'on {surface} throughout', Start('periodic', 0.0, BETA_DEG, 0.0), (BETA_DEG, 0.0),
             INSTRUMENT_SURFACE, dissipation_w=INSTRUMENT_W),
)


@dataclass
class Case:
    """A step or orbit scenario made concrete: arrays of the dense mesh (N nodes)."""

    name: str
    description: str
    T0: np.ndarray            # (N,) K
    base_loads: np.ndarray    # (N,) W: step case: held; orbit case: None
    beta_deg: float
    orbit_angle_deg: float
    schedule: tuple           # ScheduleEntry over the whole horizon
    horizon_s: float
    rows_s: tuple             # output times whose states are compared
    scenario: str = ''        # the step case's name without the horizon
    orbit: bool = False

    def start_loads(self, sc: Spacecraft, orbit_loads: Callable) -> np.ndarray:
        """Return the (N,) loads at t = 0 (W): base or orbit loads plus the dissipation."""
        Q = self.base_loads if self.base_loads is not None else \
            np.asarray(orbit_loads(self.beta_deg, self.orbit_angle_deg)[0], float)
        return Q + schedule_power(sc, self.schedule)


def orbit_horizon_s(sc: Spacecraft) -> float:
    """Return the largest multiple of the 50 s segment within one orbit period, s."""
    seg = sc.solver.horizon
    return math.floor(orbit_period_s(sc.environment) / seg + 1e-9) * seg


def schedule_power(sc: Spacecraft, schedule) -> np.ndarray:
    """Return the (N,) dense power (W) of constant schedule entries (spread by area)."""
    W = surface_weights(sc)
    Q = np.zeros(sc.n_dense)
    for e in schedule:
        Q += e.power_w * W[sc.surface_index(e.surface)]
    return Q


def pick_surface(sc: Spacecraft, preferred: str, T0=None) -> str:
    """
    Return the surface a case acts on.

    ``'coldest'``: the surface of lowest mean in ``T0``; a name the spacecraft has: that
    one; otherwise the surface of the largest area (any spacecraft file runs the suite).
    """
    if preferred == 'coldest':
        return sc.surface_names[int(np.argmin(batch_surface_stats(sc, T0[None])[0, 2]))]
    if preferred in sc.surface_names:
        return preferred
    return sc.surfaces[int(np.argmax([s.area for s in sc.surfaces]))].name


def patch_nodes(sc: Spacecraft, surface: str) -> tuple:
    """
    Return (dense node indices, text) of the local-load patch of ``surface``.

    A 2D surface: the LOCAL_PATCH x LOCAL_PATCH block at cells i, j = 1 .. LOCAL_PATCH
    (next to a corner, off the edge); a 1D surface: LOCAL_PATCH nodes from the second.
    """
    j = sc.surface_index(surface)
    s, sl = sc.surfaces[j], sc.dense_slices()[j]
    n = sc.node_limits.dense
    lo = 1 if n > LOCAL_PATCH else 0
    idx = np.arange(lo, min(lo + LOCAL_PATCH, n))
    if s.is_2d:
        local = (idx[:, None] * n + idx[None, :]).ravel()
        text = f'the {len(idx)} x {len(idx)} block of dense nodes at cells {idx[0]}..{idx[-1]}'
    else:
        local = idx
        text = f'dense nodes {idx[0]}..{idx[-1]}'
    return sl.start + local, text


def _start_state(physics: PhysicsSolver, start: Start, orbit_loads: Callable,
                 periodic: Callable) -> np.ndarray:
    if start.kind == 'uniform':
        return np.full(physics.sc.n_dense, float(start.kelvin))
    return np.asarray(periodic(physics, start.beta_deg, start.orbit_angle_deg, orbit_loads),
                      float)


def build_cases(physics: PhysicsSolver, orbit_loads: Callable, *, horizons=HORIZONS_S,
                step_cases=STEP_CASES, orbit_cases=ORBIT_CASES,
                periodic: Callable = periodic_state, orbit_horizon: float | None = None) -> tuple:
    """
    Return (cases, skipped): the concrete :class:`Case` list and {name: one-line reason}.

    :param orbit_loads: (beta_deg, orbit_angle_deg) -> ((N,) loads W, in_eclipse).
    :param horizons: the step cases' horizons, s: multiples of the 50 s segment.
    :param periodic: (physics, beta, angle, orbit_loads) -> (N,) start state
        (default :func:`~thermal_piml_ros.estimation.forecast.periodic_state`).
    :param orbit_horizon: the orbit cases' horizon, s (default :func:`orbit_horizon_s`).

    A case the spacecraft cannot take (a state or load outside its physical bounds) is
    skipped with the reason, not run.
    """
    sc = physics.sc
    seg = sc.solver.horizon
    horizons = tuple(float(h) for h in horizons)
    h_orbit = orbit_horizon_s(sc) if orbit_horizon is None else float(orbit_horizon)
    for h in horizons + ((h_orbit,) if orbit_cases else ()):
        if not (0 < h <= orbit_period_s(sc.environment) and
                abs(h / seg - round(h / seg)) < 1e-9):
            raise ValueError(f'OOD horizons must be multiples of the {seg:g} s segment '
                             f'within one orbit, got {h:g}')
    starts = {}
    cases, skipped = [], {}
    for spec, is_orbit in [(c, False) for c in step_cases] + [(c, True) for c in orbit_cases]:
        try:
            if spec.start not in starts:
                starts[spec.start] = _start_state(physics, spec.start, orbit_loads, periodic)
            T0 = check_temperatures(f'OOD case {spec.name} start', starts[spec.start], sc)
            surface = pick_surface(sc, spec.surface, T0) if spec.surface else None
            schedule = ()
            if spec.dissipation_w:
                schedule = (ScheduleEntry(surface, 0.0, h_orbit if is_orbit else max(horizons),
                                          float(spec.dissipation_w)),)
            patch_text = ''
            base = None
            if not is_orbit:
                base = np.array(orbit_loads(*spec.loads_at)[0], float)
                if spec.patch_w:
                    nodes, patch_text = patch_nodes(sc, surface)
                    base[nodes] += spec.patch_w / len(nodes)
                check_loads(f'OOD case {spec.name} loads', base + schedule_power(sc, schedule),
                            sc)
            span = f'one orbit ({h_orbit:g} s)' if h_orbit == orbit_horizon_s(sc) else \
                f'{h_orbit:g} s of the orbit'
            text = spec.what.format(surface=surface, patch=patch_text, horizon=span)
        except ValueError as exc:
            skipped[spec.name] = one_line(exc)
            continue
        beta, angle = (float(x) for x in spec.loads_at)
        if is_orbit:
            n_rows = int(round(h_orbit / OUTPUT_INTERVAL_S))
            cases.append(Case(spec.name, text, T0, None, beta, angle, schedule, h_orbit,
                              tuple(OUTPUT_INTERVAL_S * (k + 1) for k in range(n_rows)),
                              spec.name, orbit=True))
        else:
            for h in horizons:
                cases.append(Case(f'{spec.name}_{h:g}s', f'{text}; {h:g} s ahead', T0, base,
                                  beta, angle, schedule, h, (h,), spec.name))
    return cases, skipped


# ---------------------------------------------------------------------------- metrics
def case_metrics(sc: Spacecraft, pred, truth) -> dict:
    """
    Return the errors of ``pred`` against ``truth`` (R rows, N dense nodes; K).

    ``mae_K``, ``rmse_K`` over every row and node; ``surface_max_err_K``: the worst over
    rows and surfaces of |max pred - max truth| on the surface; ``surface_min_err_K``: the
    same for minima.
    """
    pred, truth = np.atleast_2d(np.asarray(pred, float)), np.atleast_2d(np.asarray(truth, float))
    err = pred - truth
    sp, st = batch_surface_stats(sc, pred), batch_surface_stats(sc, truth)   # (R, 3, S)
    return {'mae_K': float(np.mean(np.abs(err))), 'rmse_K': float(np.sqrt(np.mean(err ** 2))),
            'surface_max_err_K': float(np.max(np.abs(sp[:, 1] - st[:, 1]))),
            'surface_min_err_K': float(np.max(np.abs(sp[:, 0] - st[:, 0])))}


# ---------------------------------------------------------------------------- running
def _constant_loads(Q: np.ndarray) -> Callable:
    Q = np.asarray(Q, float)

    def loads(beta_deg, orbit_angle_deg):
        return Q, False
    return loads


def run_case(model, case: Case, orbit_loads: Callable) -> np.ndarray:
    """
    Return the model's dense states (R, N) at ``case.rows_s``, by the shared forecast.

    Step cases: ``case.base_loads`` held (plus the schedule); orbit cases: ``orbit_loads``.
    """
    return forecast_case(model, case, orbit_loads)[0]


def forecast_case(model, case: Case, orbit_loads: Callable) -> tuple:
    """Return (:func:`run_case`'s states, the time the physics floor took over or None)."""
    loads = orbit_loads if case.orbit else _constant_loads(case.base_loads)
    horizon = max(case.rows_s)
    res = forecast(model, initial_temperatures_k=case.T0, beta_deg=case.beta_deg,
                   orbit_angle_deg=case.orbit_angle_deg, horizon_s=horizon,
                   output_interval_s=OUTPUT_INTERVAL_S, orbit_loads=loads, limits={},
                   schedule=clipped_schedule(case.schedule, horizon), want_dense=True)
    at = np.searchsorted(np.round(res.times_s, 6), np.round(case.rows_s, 6))
    return res.temperatures_k[at], res.floor_from_s


def clipped_schedule(schedule, horizon_s: float) -> tuple:
    """Return the entries of ``schedule`` ending at ``horizon_s`` at the latest (constant)."""
    return tuple(ScheduleEntry(e.surface, e.start_s, min(e.end_s, horizon_s), e.power_w)
                 for e in schedule if e.start_s < horizon_s)


class HfTruth:
    """Truth of the python source: the hf forecast (dense mesh)."""

    label = 'hf (the embedded FD solver on the dense mesh)'

    def __init__(self, physics: PhysicsSolver):
        from thermal_piml_ros.models.registry import create_model
        self.model = create_model('hf', physics)

    def states(self, case: Case, orbit_loads: Callable) -> np.ndarray:
        return run_case(self.model, case, orbit_loads)


class ReferenceTruth:
    """Truth of the td source: the reference solver (fine mesh, BDF) from the case's start."""

    label = 'the reference solver (synthetic TD-format truth: BDF on the 2x finer mesh)'

    def __init__(self, sc: Spacecraft, view_factors, refine: int = 2):
        from thermal_piml_ros.training.reference_solver import ReferenceSolver
        self.sc = sc
        self.ref = ReferenceSolver(sc, view_factors, refine=refine)

    def states(self, case: Case, orbit_loads: Callable) -> np.ndarray:
        from thermal_piml_ros.training import reference_solver as R
        sc, fine = self.sc, self.ref.fine
        extra = schedule_power(sc, case.schedule)
        P = orbit_period_s(sc.environment)
        if case.orbit:
            table = R.load_table(sc, case.beta_deg)
            table = R.LoadTable(table.angles_deg, table.loads + extra[None], table.eclipse,
                                table.period_s, table.edges_deg)
            t0 = case.orbit_angle_deg / 360.0 * P
        else:
            table = R.LoadTable.constant(case.base_loads + extra, P)
            t0 = 0.0
        rows = t0 + np.asarray(case.rows_s, float)
        out, _ = R.integrate(fine, fine.to_fine(case.T0), table, t0, float(rows[-1]),
                             t_eval=rows)
        return check_temperatures(f'reference solver, OOD case {case.name}',
                                  fine.to_dense(out), sc)


def run_suite(physics: PhysicsSolver, models: dict, orbit_loads: Callable, truth, *,
              cases=None, skipped=None, train=None, heldout=None, progress=None,
              bound_coverage=None) -> dict:
    """
    Run every model of ``models`` ({name: ThermalModel}) on the suite; return the JSON part.

    :param truth: :class:`HfTruth` or :class:`ReferenceTruth`.
    :param cases: from :func:`build_cases` (default: the whole suite).
    :param train, heldout: the source's training and held-out :class:`Dataset` for
        :func:`distribution_check` (skipped when not given).
    :param bound_coverage: (model, sc, pred, truth, rows_s) -> dict or None: the coverage
        of the model's error bounds, added to its metrics
        (:func:`thermal_piml_ros.training.evaluation.bounds.ood_coverage`).

    A step scenario's horizons share one forecast (and one truth) to the longest horizon.
    """
    sc = physics.sc
    if cases is None:
        cases, skipped = build_cases(physics, orbit_loads)
    groups = {}
    for case in cases:
        groups.setdefault(case.scenario, []).append(case)
    out_cases = {}
    for scenario, group in groups.items():
        if progress:
            progress(f'OOD {scenario}')
        full = merged_case(group)
        rows = np.round(full.rows_s, 6)
        T_true = truth.states(full, orbit_loads)
        states, floor_from = {}, {}
        for name, model in models.items():
            try:
                states[name], floor_from[name] = forecast_case(model, full, orbit_loads)
            except ValueError as exc:      # e.g. a chained state left the physical bounds
                states[name] = f'forecast failed: {one_line(exc)}'
        for case in group:
            sel = np.searchsorted(rows, np.round(case.rows_s, 6))
            entry = {}
            for name, pred in states.items():
                entry[name] = {'failed': pred} if isinstance(pred, str) else \
                    case_metrics(sc, pred[sel], T_true[sel])
                if bound_coverage is not None and not isinstance(pred, str):
                    entry[name].update(bound_coverage(
                        name, sc, pred[sel], T_true[sel], np.asarray(case.rows_s, float),
                        floor_from.get(name)) or {})
            lf = entry.get('lf', {}).get('mae_K')
            worse = [] if lf is None else sorted(
                n for n, m in entry.items()
                if n != 'lf' and ('failed' in m or m['mae_K'] > lf + FLOAT_NOISE_K))
            out_cases[case.name] = {'description': case.description, 'scenario': scenario,
                                    'horizon_s': float(max(case.rows_s)),
                                    'rows': len(case.rows_s), 'orbit': case.orbit,
                                    'models': entry, 'worse_than_lf': worse}
    out = {'truth': truth.label, 'cases': out_cases, 'skipped': dict(skipped or {}),
           'horizons_s': sorted({float(max(c.rows_s)) for c in cases if not c.orbit}),
           'output_interval_s': OUTPUT_INTERVAL_S, 'summary': summarize(out_cases, list(models))}
    if train is not None and heldout is not None and len(train) and len(heldout):
        check = distribution_check(sc, train, heldout, cases, orbit_loads)
        for name, c in check.pop('cases').items():
            out_cases[name].update(c)
        out['distribution_check'] = check
    return out


def merged_case(group) -> Case:
    """Return one case with every row of ``group`` (the cases of one scenario)."""
    first = group[0]
    if len(group) == 1:
        return first
    rows = tuple(sorted({r for c in group for r in c.rows_s}))
    return Case(first.scenario, first.description, first.T0, first.base_loads, first.beta_deg,
                first.orbit_angle_deg, first.schedule, max(rows), rows, first.scenario,
                first.orbit)


def summarize(cases: dict, names) -> dict:
    """Per model: mean and worst MAE over the cases, cases worse than lf, worst extremes."""
    out = {}
    for n in names:
        ok = [c['models'][n] for c in cases.values() if 'failed' not in c['models'].get(n, {
            'failed': ''})]
        failed = sum(1 for c in cases.values() if 'failed' in c['models'].get(n, {}))
        worse = sum(1 for c in cases.values() if n in c['worse_than_lf'])
        out[n] = {'cases': len(ok), 'failed': failed, 'worse_than_lf': worse,
                  'mean_mae_K': float(np.mean([m['mae_K'] for m in ok])) if ok else None,
                  'max_mae_K': float(np.max([m['mae_K'] for m in ok])) if ok else None,
                  'max_surface_max_err_K': float(np.max([m['surface_max_err_K'] for m in ok]))
                  if ok else None,
                  'max_surface_min_err_K': float(np.max([m['surface_min_err_K'] for m in ok]))
                  if ok else None}
    return out


# ---------------------------------------------------------------------------- distribution
def distribution_check(sc: Spacecraft, train, heldout, cases, orbit_loads: Callable) -> dict:
    """
    Return how far each case's start lies from the training split (module docstring).

    ``train``, ``heldout``: :class:`~thermal_piml_ros.training.dataset_format.Dataset`.
    The distance is the :class:`~thermal_piml_ros.models.novelty.NoveltyScore` fitted on
    ``train`` (the score the PIML models' physics floor uses); ``above_floor_threshold``
    says whether a case's start takes the floor.
    """
    novelty = NoveltyScore.fit(sc, train.T0, train.Q)
    d_held = novelty.score(heldout.T0, heldout.Q)
    yardstick = float(d_held.max())
    off = sc.dense_offsets
    q_train = np.add.reduceat(train.Q, off[:-1], axis=1)
    q_lo, q_hi = q_train.min(axis=0), q_train.max(axis=0)
    node_hi = train.Q.max(axis=0)
    out = {}
    for case in cases:
        Q0 = case.start_loads(sc, orbit_loads)
        d = float(novelty.score(case.T0, Q0)[0])
        q = np.add.reduceat(Q0, off[:-1])
        beyond = np.maximum(q - q_hi, 0.0) + np.maximum(q_lo - q, 0.0)
        out[case.name] = {'training_distance': d, 'outside_training': bool(d > yardstick),
                          'above_floor_threshold': bool(d > novelty.threshold),
                          'loads_beyond_training_W': float(beyond.max()),
                          'node_loads_beyond_training_W': float(np.max(np.maximum(
                              Q0 - node_hi, 0.0)))}
    return {'method': 'Mahalanobis distance to the nearest training sample in per-surface '
                      'features (min, max, mean start temperature; total load); outside when '
                      'farther than every held-out sample', 'heldout_max_distance': yardstick,
            'heldout_median_distance': float(np.median(d_held)),
            'floor_threshold': novelty.threshold, 'shift_full_distance': novelty.shift_full,
            'heldout_above_floor_threshold': float(np.mean(d_held > novelty.threshold)),
            'training_samples': int(len(train)), 'heldout_samples': int(len(heldout)),
            'cases': out}


# ---------------------------------------------------------------------------- entry point
def reference_view_factors(sc: Spacecraft) -> tuple:
    """Return the (F, F_space) the reference solver of the TD-format data is built from."""
    from thermal_piml_ros.radiation.cache import view_factors
    vf = view_factors(sc)
    return vf.F, vf.F_space


def run_ood(physics: PhysicsSolver, data, source: str, models: dict, *, orbit_loads=None,
            suite=None, progress=None, view_factors=None, bound_coverage=None) -> dict:
    """
    Run the suite for one data source of ``evaluate`` (``ood`` of its JSON).

    :param data: the source's :class:`Dataset` (its training and held-out splits feed
        :func:`distribution_check`).
    :param orbit_loads: default: the cached orbit loads of the spacecraft.
    :param suite: keyword arguments of :func:`build_cases` (a reduced suite).
    :param view_factors: of the reference solver (source ``td``; default
        :func:`reference_view_factors`).
    :param bound_coverage: the error bounds' coverage hook of :func:`run_suite`.
    """
    sc = physics.sc
    if orbit_loads is None:
        from thermal_piml_ros.estimation.model_set import default_orbit_loads
        orbit_loads = default_orbit_loads(sc)
    if source == 'td':
        truth = ReferenceTruth(sc, reference_view_factors(sc) if view_factors is None
                               else view_factors)
    else:
        truth = HfTruth(physics)
    cases, skipped = build_cases(physics, orbit_loads, **dict(suite or {}))
    out = run_suite(physics, models, orbit_loads, truth, cases=cases, skipped=skipped,
                    train=data.split('train'), heldout=data.split('test'), progress=progress,
                    bound_coverage=bound_coverage)
    out['source'] = source
    return out
