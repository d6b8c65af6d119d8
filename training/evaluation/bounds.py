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
Fitting the error bounds (split conformal) and measuring their coverage.

**The split.** Training uses the even orbits; the odd (held-out) orbits are split again:
orbit number = 1 mod 4 is the *calibration* split (the bounds are fitted on it), orbit
number = 3 mod 4 the *coverage test* split (the coverage is measured on it, never fitted
on). In the default dataset the betas of the two interleave (every 7.8 deg each).

**Residuals** of a model against the truth of the data source (python: the recorded HF
states; td: the reference solver's export), per surface and quantity (min, max, mean;
:data:`~thermal_piml_ros.models.error_bounds.QUANTITIES`), per elapsed time:

* the one-step horizon (50 s): every sample, predicted from its T0 and loads (as
  ``~/predict_temperatures`` does) against its target;
* longer horizons (:data:`ROLLOUT_BINS_S`: 300, 900, 1800, 5400 s, rounded to whole
  sample intervals, 60.3 s in the default dataset): chained forecasts by
  :func:`thermal_piml_ros.estimation.forecast.forecast` (the code behind
  ``~/forecast_temperatures``) from every ``stride``-th sample of an orbit, with the
  orbit's loads, against the recorded state that many intervals later. The ann forecasts
  in whole 50 s segments only: its bins are the multiples of 300 s and its truth there is
  interpolated linearly in time between the two recorded states around it.

hf on the python source is the truth itself: bound 0 by construction (not fitted).

**The bound** per bin: :func:`~thermal_piml_ros.models.error_bounds.conformal_quantile`
of the calibration residuals, then made non-decreasing in elapsed time (running maximum
over the bins).
"""
from __future__ import annotations

import datetime
import math
import pathlib
import time

import numpy as np

from thermal_piml_ros.common.io_utils import to_jsonable, write_json_atomic
from thermal_piml_ros.estimation.forecast import FIXED_HORIZON_MODELS, forecast
from thermal_piml_ros.models.error_bounds import (BOUNDS_FORMAT, BOUNDS_VERSION,
                                                  conformal_quantile, DEFAULT_COVERAGE,
                                                  file_sha256, QUANTITIES, with_floor_bounds)
from thermal_piml_ros.models.names import LEARNED_MODELS
from thermal_piml_ros.physics.embedded_model import batch_surface_stats

ROLLOUT_BINS_S = (300.0, 900.0, 1800.0, 5400.0)
CALIBRATION_MOD, COVERAGE_TEST_MOD = 1, 3
SPLIT_TEXT = {'training': 'even orbit numbers',
              'calibration': 'odd orbit numbers with orbit % 4 == 1 (the bounds are fitted here)',
              'coverage_test': 'odd orbit numbers with orbit % 4 == 3 (coverage measured here)'}
DEFAULT_STRIDE = 3            # a rollout starts at every 3rd sample of an orbit


def heldout_halves(data):
    """Return (calibration, coverage test): the held-out orbits split by orbit number mod 4."""
    test = data.split('test')
    return (test.subset(test.orbit % 4 == CALIBRATION_MOD),
            test.subset(test.orbit % 4 == COVERAGE_TEST_MOD))


def one_step_residuals(model, data, chunk: int = 256) -> np.ndarray:
    """Return the (n, 3, S) |error| of each surface's min / max / mean, one horizon ahead."""
    sc = model.sc
    out = []
    for i in range(0, len(data), chunk):
        pred = np.asarray(model.predict_batch(data.T0[i:i + chunk], data.Q[i:i + chunk])[0])
        out.append(np.abs(batch_surface_stats(sc, pred) -
                          batch_surface_stats(sc, data.T_target[i:i + chunk])))
    return np.concatenate(out) if out else np.zeros((0, len(QUANTITIES), len(sc.surfaces)))


def _orbit_rows(data, orbit: int):
    sel = np.flatnonzero(data.orbit == orbit)
    sel = sel[np.argsort(data.time_s[sel])]
    t = data.time_s[sel]
    steps = np.diff(t)
    if len(sel) < 2 or not np.allclose(steps, steps[0], rtol=0, atol=1e-6):
        raise ValueError(f'orbit {orbit}: samples are not evenly spaced in time')
    return sel, float(steps[0])


def rollout_bins(model_name: str, cadence_s: float, seg_s: float, dt: float, bins_s) -> tuple:
    """
    Return (elapsed times (B,) s, output interval s) of the rollout bins of a model.

    Bins rounded to whole sample intervals (``cadence_s``); for a model that forecasts
    whole segments only (ann), to whole multiples of 300 s worth of segments.
    """
    if model_name in FIXED_HORIZON_MODELS:
        k = sorted({max(1, int(round(b / seg_s))) for b in bins_s})
        unit = seg_s
    else:
        k = sorted({max(1, int(round(b / cadence_s))) for b in bins_s})
        unit = cadence_s
    g = math.gcd(*k)
    times = np.round(np.asarray(k, float) * unit / dt) * dt
    return times, round(g * unit / dt) * dt


def rollout_residuals(model, data, orbit_loads, *, bins_s=ROLLOUT_BINS_S,
                      stride: int = DEFAULT_STRIDE, progress=None) -> dict:
    """
    Return {elapsed_s: (n, 3, S) |error|} of chained forecasts over every orbit of ``data``.

    See the module docstring. A start is every ``stride``-th sample; its forecast runs to
    the longest bin that the orbit's recording still covers.
    """
    sc = model.sc
    dt, seg = sc.solver.dt, sc.solver.horizon
    res = {}
    for orbit in np.unique(data.orbit):
        sel, cad = _orbit_rows(data, int(orbit))
        times, interval = rollout_bins(model.name, cad, seg, dt, bins_s)
        t_rec = data.time_s[sel] - data.time_s[sel[0]]
        truth_stats = batch_surface_stats(sc, data.T0[sel])               # (m, 3, S)
        for i in range(0, len(sel), stride):
            left = t_rec[-1] - t_rec[i] + 1e-6
            reach = times[times <= left]
            if len(reach) == 0:
                continue
            s = sel[i]
            fc = forecast(model, initial_temperatures_k=data.T0[s],
                          beta_deg=float(data.beta_deg[s]),
                          orbit_angle_deg=float(data.orbit_angle_deg[s]) % 360.0,
                          horizon_s=float(reach[-1]), output_interval_s=interval,
                          orbit_loads=orbit_loads, limits={})
            pred = np.stack([fc.surface_min_k, fc.surface_max_k, fc.surface_mean_k], axis=1)
            for b in reach:
                j = int(np.argmin(np.abs(fc.times_s - b)))
                tt = t_rec[i] + b
                truth = np.stack([np.interp(tt, t_rec, truth_stats[:, q, k])
                                  for q in range(len(QUANTITIES))
                                  for k in range(len(sc.surfaces))]).reshape(pred.shape[1:])
                res.setdefault(float(b), []).append(np.abs(pred[j] - truth))
        if progress:
            progress(f'{model.name}: rollouts of orbit {int(orbit)}')
    return {b: np.asarray(v) for b, v in sorted(res.items())}


def fit_table(residuals: dict, coverage: float = DEFAULT_COVERAGE) -> dict:
    """
    Return the bins, bounds (B, 3, S) and counts of {elapsed_s: (n, 3, S) residuals}.

    A bin with too few residuals for a finite bound is left out; the bounds are then made
    non-decreasing in elapsed time.
    """
    hs, bs, ns = [], [], []
    for h in sorted(residuals):
        q = conformal_quantile(residuals[h], coverage)
        if np.all(np.isfinite(q)):
            hs.append(float(h))
            bs.append(q)
            ns.append(int(len(residuals[h])))
    if len(hs) < 2:
        raise ValueError('too few calibration residuals for error bounds (fewer than 2 bins '
                         'with a finite bound)')
    return {'horizon_s': hs, 'bound_K': np.maximum.accumulate(np.asarray(bs), axis=0),
            'n': ns}


def coverage_report(bound_at, residuals: dict) -> dict:
    """
    Return the empirical coverage of the bounds on {elapsed_s: (n, 3, S) residuals}.

    ``bound_at(elapsed_s) -> (3, S)``. ``bound_coverage``: the fraction of |error| within
    the bound at the one-step (first) bin, over samples, surfaces and quantities; also per
    quantity and per bin, and over every bin.
    """
    if not residuals:
        return {}
    by_bin, by_q, inside_all, n_all = {}, {}, 0, 0
    first = min(residuals)
    for h in sorted(residuals):
        r = residuals[h]
        inside = r <= bound_at(h)[None] + 1e-12
        by_bin[f'{h:g}'] = {'coverage': float(inside.mean()), 'samples': int(len(r))}
        inside_all += int(inside.sum())
        n_all += inside.size
        if h == first:
            by_q = {q: float(inside[:, k].mean()) for k, q in enumerate(QUANTITIES)}
            head = float(inside.mean())
    return {'bound_coverage': head, 'by_quantity': by_q, 'by_horizon_s': by_bin,
            'all_horizons': float(inside_all / n_all)}


def model_residuals(model, data, orbit_loads, source: str, *, stride: int, progress=None,
                    rollouts: bool = True) -> dict:
    """Return {elapsed_s: residuals} of ``model`` on ``data`` (one step + rollouts)."""
    res = {float(model.sc.solver.horizon): one_step_residuals(model, data)}
    if rollouts:
        res.update(rollout_residuals(model, data, orbit_loads, stride=stride,
                                     progress=progress))
    return res


def checkpoint_of(name: str, source: str, checkpoints=None, models_dir=None):
    """Return the checkpoint path a learned model of ``source`` is evaluated with (else None)."""
    from thermal_piml_ros.models.checkpoints import default_checkpoint
    if name not in LEARNED_MODELS:
        return None
    return (checkpoints or {}).get(name) or default_checkpoint(name, source, models_dir)


def fit_bounds(physics, ds, dataset_path: str, *, sources=None, checkpoints=None,
               models_dir=None, coverage: float = DEFAULT_COVERAGE,
               stride: int = DEFAULT_STRIDE, orbit_loads=None, progress=None,
               models=None) -> dict:
    """
    Fit the bounds of every model of every source; return the bounds file's JSON.

    Each entry also carries the coverage measured on the coverage-test split. ``models``:
    restrict to these model names.
    """
    from thermal_piml_ros.estimation.model_set import default_orbit_loads
    from thermal_piml_ros.training.evaluation.models import build_models
    t_start = time.perf_counter()
    sc = physics.sc
    if ds.meta.get('spacecraft_sha256') not in (None, sc.sha256):
        raise ValueError('dataset was made for another spacecraft (sha256 '
                         f'{str(ds.meta["spacecraft_sha256"])[:12]}, not {sc.sha256[:12]})')
    orbit_loads = orbit_loads or default_orbit_loads(sc)
    present = [s for s in ('python', 'td') if np.any(ds.source == s)]
    sources = present if sources is None else list(sources)
    entries, orbits = [], {}
    for source in sources:
        if source not in present:
            raise ValueError(f'dataset has no samples of source {source!r}')
        cal, cov = heldout_halves(ds.by_source(source))
        if len(cal) == 0 or len(cov) == 0:
            raise ValueError(f'source {source}: no held-out orbits with orbit % 4 == 1 and 3')
        orbits[source] = {'calibration': sorted(int(o) for o in np.unique(cal.orbit)),
                          'coverage_test': sorted(int(o) for o in np.unique(cov.orbit))}
        built, _ = build_models(physics, source, checkpoints, models_dir)
        for name, model in built.items():
            if models is not None and name not in models:
                continue
            if progress:
                progress(f'{source}: {name}')
            ckpt = checkpoint_of(name, source, checkpoints, models_dir)
            entry = {'model': name, 'source': source, 'regime': 'learned',
                     'checkpoint': '' if ckpt is None else pathlib.Path(ckpt).name,
                     'checkpoint_sha256': '' if ckpt is None else file_sha256(ckpt)}
            if name == 'hf' and source == 'python':
                h = [float(sc.solver.horizon), *ROLLOUT_BINS_S]
                entry.update(horizon_s=h, n=[0] * len(h), by_construction=True,
                             bound_K=np.zeros((len(h), len(QUANTITIES), len(sc.surfaces))))
                entries.append(entry)
                continue
            fitted = fit_table(model_residuals(model, cal, orbit_loads, source, stride=stride,
                                               progress=progress), coverage)
            entry.update(fitted)
            bound = table_from_entry(entry, coverage)
            entry['coverage_test'] = coverage_report(
                bound.at, model_residuals(model, cov, orbit_loads, source, stride=stride))
            entries.append(entry)
    return to_jsonable({
        'format': BOUNDS_FORMAT, 'version': BOUNDS_VERSION, 'coverage': coverage,
        'method': 'split conformal: per model, surface, quantity (min, max, mean) and elapsed '
                  'time; k-th smallest |error| of n calibration residuals, k = ceil((n + 1) '
                  'coverage); non-decreasing in time',
        'spacecraft_sha256': sc.sha256, 'spacecraft_name': sc.name,
        'surface_names': list(sc.surface_names), 'quantities': list(QUANTITIES),
        'dataset': str(dataset_path), 'dataset_created_at': ds.meta.get('created_at'),
        'dataset_sources': sources, 'split': SPLIT_TEXT, 'orbits': orbits,
        'rollout_stride_samples': stride,
        'created_at': datetime.datetime.now(datetime.timezone.utc).isoformat(
            timespec='seconds'),
        'runtime_s': round(time.perf_counter() - t_start, 1), 'entries': entries})


def table_from_entry(entry: dict, coverage: float):
    """Return the :class:`~thermal_piml_ros.models.error_bounds.BoundTable` of one entry."""
    from thermal_piml_ros.models.error_bounds import BoundTable
    return BoundTable(entry['model'], entry['source'], entry['regime'], coverage,
                      np.asarray(entry['horizon_s'], float), np.asarray(entry['bound_K'], float))


def write_bounds(path, data: dict) -> None:
    """Write a bounds file atomically."""
    write_json_atomic(path, data)


# ---------------------------------------------------------------------------- in evaluate
def load_for_evaluation(sc, models_dir=None):
    """
    Return (ErrorBounds or None, info): the bounds file ``evaluate`` measures.

    ``error_bounds.json`` in ``models_dir`` (default the shipped models/); info names the
    file and, when it is missing or cannot be used, why.
    """
    from thermal_piml_ros.models.error_bounds import BOUNDS_FILE, bounds_path, ErrorBounds
    path = pathlib.Path(models_dir) / BOUNDS_FILE if models_dir else bounds_path(None)
    if not path.exists():
        return None, {'file': str(path), 'error': 'no bounds file'}
    try:
        b = ErrorBounds.load(path, sc)
    except (ValueError, OSError) as exc:
        from thermal_piml_ros.common.errors import one_line
        return None, {'file': str(path), 'error': one_line(exc)}
    return b, {'file': str(path), 'coverage': b.coverage, 'split': b.meta.get('split')}


def table_for(bounds, name: str, source: str, checkpoints=None, models_dir=None):
    """Return the table of model ``name`` as ``evaluate`` runs it on ``source`` (or None)."""
    if bounds is None:
        return None
    ckpt = checkpoint_of(name, source, checkpoints, models_dir)
    sha = ''
    if ckpt is not None:
        try:
            sha = file_sha256(ckpt)
        except OSError:
            return None
    return bounds.find(name, sha, source=source)


def heldout_coverage(bounds, models: dict, preds: dict, test, source: str, orbit_loads, *,
                     checkpoints=None, models_dir=None, rollouts: bool = True,
                     stride: int = DEFAULT_STRIDE, progress=None) -> dict:
    """
    Return {model: coverage report} on the coverage-test half of the held-out orbits.

    ``preds``: {model: (len(test), N) one-step predictions of ``test``} (reused); the
    rollouts (``rollouts``) are run here.
    """
    sc = next(iter(models.values())).sc if models else None
    half = (test.orbit % 4 == COVERAGE_TEST_MOD)
    cov = test.subset(half)
    out = {}
    for name, model in models.items():
        table = table_for(bounds, name, source, checkpoints, models_dir)
        if table is None or name not in preds:
            continue
        res = {float(sc.solver.horizon): np.abs(
            batch_surface_stats(sc, np.asarray(preds[name])[half]) -
            batch_surface_stats(sc, cov.T_target))}
        if rollouts and not table.by_construction:
            if progress:
                progress(f'{source}: {name} bound coverage (rollouts)')
            res.update(rollout_residuals(model, cov, orbit_loads, stride=stride))
        rep = coverage_report(table.at, res)
        rep['stated'] = table.coverage
        if table.by_construction:
            rep['note'] = 'bound 0 by construction (the truth is this model)'
        out[name] = rep
    return out


def ood_coverage(bounds, source: str, checkpoints=None, models_dir=None):
    """
    Return the OOD suite's hook: the coverage of a model's bounds on one case (or None).

    The hook takes (model, pred (R, N), truth (R, N), rows_s, floor_from_s). Its dict:
    ``bound_coverage`` (fraction of |error| of each surface's min / max / mean within the
    bound at that row's elapsed time) and ``bound_coverage_by_quantity``. The
    bound is the one the service attaches: from ``floor_from_s`` on (the physics floor
    served the forecast from there) the larger of the model's and lf's (same source).
    """
    tables = {}

    def table(name):
        if name not in tables:
            tables[name] = table_for(bounds, name, source, checkpoints, models_dir)
        return tables[name]

    def coverage(name, sc, pred, truth, rows_s, floor_from_s=None):
        own = table(name)
        if own is None:
            return None
        rows_s = np.asarray(rows_s, float)
        bound = own.at(rows_s)
        if floor_from_s is not None:
            floor = table('lf')
            if floor is None:
                return None
            bound = with_floor_bounds(bound, floor.at(rows_s), rows_s, floor_from_s)
        r = np.abs(batch_surface_stats(sc, np.atleast_2d(pred)) -
                   batch_surface_stats(sc, np.atleast_2d(truth)))
        inside = r <= bound + 1e-12
        return {'bound_coverage': float(inside.mean()),
                'bound_coverage_by_quantity': {q: float(inside[:, k].mean())
                                               for k, q in enumerate(QUANTITIES)}}
    return coverage
