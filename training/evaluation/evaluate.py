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
Evaluation of every model on the held-out (odd) orbits: metrics, figures, a Markdown report.

For each data source in the dataset (``python``: HF recordings; ``td``: the
**synthetic TD-format dataset** written by the reference solver) the six
models of :data:`thermal_piml_ros.models.names.MODEL_NAMES` predict every held-out
sample one horizon ahead. Metrics per model: MAE and RMSE over all dense nodes
and samples (K), MAE per surface, the median node count per sample and the
median wall time per single-sample prediction (ms, after warm-up).

Figures (PNG, as in the paper): per-surface MAE of every model; histograms of
the nodalizations PIML chose per surface (with LF's error per surface, to show
where the nodes went); the error over one orbit near beta = 45 deg (median and
95 % interval over the dense nodes, per sample); HF-vs-predicted temperatures of
every surface for one unseen sample (2D maps; 1D surfaces as line plots); and,
beyond the paper, the error of a full-orbit rollout that chains 50 s
predictions (python source: against the HF orbit rollout).

Also beyond the contract, as references in ``reference_models`` (not in
``models``): ``lf-increment`` -- the 3-node model in the increment output form
that PIML uses (:func:`thermal_piml_ros.physics.embedded_model.dense_output`),
so that PIML's gain from adaptation can be told apart from its gain from the
output form.

Beyond the held-out orbits, the out-of-distribution suite (:mod:`.ood`, ``ood`` in the
JSON and its own section of the report): planner-like requests (hot and cold starts,
dissipation steps, a load drop, a strong local load, horizons to 30 min, whole orbits)
against HF (python) or the reference solver (td). ``in_distribution=False`` runs only
the suite, ``ood=False`` only the held-out orbits.
"""
from __future__ import annotations

import pathlib

import numpy as np

from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.io_utils import to_jsonable, write_json_atomic, write_text_atomic
from thermal_piml_ros.models.piml import PimlModel
from thermal_piml_ros.models.registry import model_from_checkpoint
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.training.dataset_format import Dataset
from thermal_piml_ros.training.evaluation.bounds import (heldout_coverage, load_for_evaluation,
                                                         ood_coverage)
from thermal_piml_ros.training.evaluation.figures import (fig_contours, fig_histograms,
                                                          fig_orbit_error, fig_rollout,
                                                          fig_surface_mae)
from thermal_piml_ros.training.evaluation.metrics import run_model
from thermal_piml_ros.training.evaluation.models import (build_models, LfIncrementModel,
                                                         residual_ann_checkpoint)
from thermal_piml_ros.training.evaluation.ood import run_ood
from thermal_piml_ros.training.evaluation.report import markdown_report, source_label
from thermal_piml_ros.training.evaluation.rollouts import orbit_rollout, pick_orbit


def evaluate_source(physics: PhysicsSolver, ds: Dataset, source: str, checkpoints=None,
                    report_dir=None, rollout: bool = True, progress=None,
                    models_dir=None, in_distribution: bool = True, ood: bool = True,
                    orbit_loads=None, ood_suite=None, floor: bool = True) -> dict:
    """
    Metrics (and figures, when ``report_dir`` is given) for one data source.

    ``in_distribution``: the held-out orbits (``models``, ...); ``ood``: the
    out-of-distribution suite (``ood``, :mod:`.ood`; ``orbit_loads`` and ``ood_suite``,
    the keyword arguments of :func:`.ood.build_cases`, go to it); ``floor``: as in
    :func:`evaluate`.
    """
    data = ds.by_source(source)
    test = data.split('test')
    if len(test) == 0:
        raise ValueError(f'dataset has no held-out (odd-orbit) samples of source {source!r}')
    models, missing = build_models(physics, source, checkpoints, models_dir)
    if not floor:
        for model in models.values():
            if isinstance(model, PimlModel):
                model.novelty = None            # no score: no floor (and no refinement)
    out = {'source': source, 'dataset_label': source_label(source), 'unavailable': missing,
           'physics_floor': bool(floor)}
    bounds, out['error_bounds'] = load_for_evaluation(physics.sc, models_dir)
    if in_distribution:
        out.update(held_out_metrics(physics, ds, source, models, report_dir, rollout, progress,
                                    models_dir, bounds=bounds, checkpoints=checkpoints,
                                    orbit_loads=orbit_loads))
    if ood:
        out['ood'] = run_ood(physics, data, source, models, orbit_loads=orbit_loads,
                             suite=ood_suite, progress=progress,
                             bound_coverage=None if bounds is None else ood_coverage(
                                 bounds, source, checkpoints, models_dir))
    return out


def held_out_metrics(physics: PhysicsSolver, ds: Dataset, source: str, models: dict,
                     report_dir=None, rollout: bool = True, progress=None,
                     models_dir=None, bounds=None, checkpoints=None, orbit_loads=None) -> dict:
    """
    Metrics of ``models`` on the held-out orbits of ``source`` (and the figures).

    With ``bounds`` (an ErrorBounds), each model's ``bound_coverage`` on the coverage-test
    half of the held-out orbits (:func:`.bounds.heldout_coverage`; rollouts when
    ``rollout``).
    """
    sc = physics.sc
    test = ds.by_source(source).split('test')
    label = source_label(source)
    results = {}
    for name, model in models.items():
        if progress:
            progress(f'{source}: {name}')
        results[name] = run_model(model, test)
    train_betas = ds.by_source(source).split('train').beta_deg
    in_range = np.ones(len(test), bool) if len(train_betas) == 0 else \
        (test.beta_deg >= train_betas.min() - 1e-9) & (test.beta_deg <= train_betas.max() + 1e-9)
    metrics = {n: r.metrics(sc, test.T_target, test.orbit, in_range) for n, r in results.items()}
    if bounds is not None:
        if orbit_loads is None:
            from thermal_piml_ros.estimation.model_set import default_orbit_loads
            orbit_loads = default_orbit_loads(sc)
        cov = heldout_coverage(bounds, models, {n: r.pred for n, r in results.items()}, test,
                               source, orbit_loads, checkpoints=checkpoints,
                               models_dir=models_dir, rollouts=rollout, progress=progress)
        for n, rep in cov.items():
            metrics[n].update(bound_coverage=rep['bound_coverage'],
                              bound_coverage_by_quantity=rep['by_quantity'],
                              bound_coverage_by_horizon_s=rep['by_horizon_s'])
    ref = {'lf-increment': run_model(LfIncrementModel(physics), test).metrics(
        sc, test.T_target, test.orbit, in_range)}
    residual = residual_ann_checkpoint(source, models_dir)
    if residual.exists():
        ref['ann-residual'] = run_model(model_from_checkpoint('ann', physics, residual),
                                        test).metrics(sc, test.T_target, test.orbit, in_range)
    out = {'models': metrics, 'reference_models': ref, 'samples': int(len(test)),
           'samples_in_training_beta_range': int(in_range.sum()),
           'training_beta_range_deg': [float(train_betas.min()), float(train_betas.max())]
           if len(train_betas) else None,
           'orbits': sorted(int(o) for o in np.unique(test.orbit))}
    roll = None
    if rollout and source == 'python':
        try:
            roll = orbit_rollout(physics, models, test, pick_orbit(test))
        except Exception as exc:       # loads unavailable for a spacecraft: report, go on
            out['rollout_error'] = one_line(exc)
        if roll is not None:
            out['rollout'] = {'orbit': roll['orbit'], 'beta_deg': roll['beta_deg'],
                              'steps': int(len(roll['time_s'])),
                              'horizon_s': float(sc.solver.horizon),
                              'mae_K': {n: float(np.mean(np.abs(s - roll['truth'])))
                                        for n, s in roll.items()
                                        if n not in ('time_s', 'truth', 'beta_deg', 'orbit')},
                              'final_mae_K': {n: float(np.mean(np.abs(s[-1] - roll['truth'][-1])))
                                              for n, s in roll.items()
                                              if n not in ('time_s', 'truth', 'beta_deg',
                                                           'orbit')}}
    if report_dir is not None:
        d = pathlib.Path(report_dir)
        tag = source
        figs = {}
        figs['surface_mae'] = f'{tag}_surface_mae.png'
        fig_surface_mae(d / figs['surface_mae'], sc, metrics, label)
        if any(n.startswith('piml') for n in results):
            figs['nodalization_histogram'] = f'{tag}_nodalization_histogram.png'
            fig_histograms(d / figs['nodalization_histogram'], sc, results, metrics.get('lf'),
                           label)
        orbit = pick_orbit(test)
        figs['orbit_error'] = f'{tag}_orbit_error_beta45.png'
        fig_orbit_error(d / figs['orbit_error'], test, orbit, results, label)
        best = 'piml-as' if source == 'td' and 'piml-as' in results else \
            ('piml-a' if 'piml-a' in results else next(iter(results)))
        in_orbit = np.flatnonzero(test.orbit == orbit)
        idx = int(in_orbit[len(in_orbit) // 2])
        figs['contours'] = f'{tag}_contours_{best}.png'
        fig_contours(d / figs['contours'], sc, test, idx, results[best].pred[idx], best, label)
        if roll is not None:
            figs['rollout'] = f'{tag}_orbit_rollout.png'
            fig_rollout(d / figs['rollout'], roll, label)
        out['figures'] = figs
    return out


def evaluate(physics: PhysicsSolver, ds: Dataset, dataset_path: str, sources=None,
             checkpoints=None, report_dir=None, json_path=None, progress=None,
             rollout: bool = True, models_dir=None, in_distribution: bool = True,
             ood: bool = True, orbit_loads=None, ood_suite=None, floor: bool = True) -> dict:
    """
    Evaluate every source: the held-out orbits and (``ood``) the out-of-distribution suite.

    ``floor``: False evaluates the PIML models without their physics floor (the networks
    alone); the JSON records it as ``physics_floor``.

    Returns (and writes to ``json_path``) the first source's ``models`` and ``ood`` at the
    top level and every source under ``sources``.
    """
    sc = physics.sc
    if ds.meta.get('spacecraft_sha256') not in (None, sc.sha256):
        raise ValueError('dataset was made for another spacecraft (sha256 '
                         f'{str(ds.meta["spacecraft_sha256"])[:12]}, not {sc.sha256[:12]})')
    present = [s for s in ('python', 'td') if np.any(ds.source == s)]
    sources = present if sources is None else list(sources)
    for s in sources:
        if s not in present:
            raise ValueError(f'dataset has no samples of source {s!r} '
                             f'(has: {", ".join(present) or "none"})')
    if not (in_distribution or ood):
        raise ValueError('nothing to evaluate: both the held-out orbits and the OOD suite are '
                         'off')
    results = {s: evaluate_source(physics, ds, s, checkpoints, report_dir, rollout=rollout,
                                  progress=progress, models_dir=models_dir,
                                  in_distribution=in_distribution, ood=ood,
                                  orbit_loads=orbit_loads, ood_suite=ood_suite, floor=floor)
               for s in sources}
    main = results[sources[0]]
    out = {'dataset': str(dataset_path), 'source': sources[0],
           'dataset_label': main['dataset_label'], 'spacecraft_sha256': sc.sha256,
           'physics_floor': bool(floor), 'sources': results}
    if in_distribution:
        out.update(models=main['models'], samples=main['samples'])
    if ood:
        out['ood'] = main['ood']
    out = to_jsonable(out)
    if report_dir is not None:
        d = pathlib.Path(report_dir)
        write_text_atomic(d / 'report.md', markdown_report(results, dataset_path, sc))
        write_json_atomic(d / 'metrics.json', out)
    if json_path is not None:
        write_json_atomic(json_path, out)
    return out
