"""Evaluation of every model on the held-out (odd) orbits: metrics, figures, a Markdown report.

For each data source in the dataset (``python``: HF recordings; ``td``: the
**synthetic TD-format dataset** written by the reference solver) the six
models of :data:`thermal_piml_ros.models.MODEL_NAMES` predict every held-out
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
that PIML uses (:func:`thermal_piml_ros.nodalization_gradient.dense_output`),
so that PIML's gain from adaptation can be told apart from its gain from the
output form.
"""
from __future__ import annotations

import pathlib
import statistics
import time
from dataclasses import dataclass

import numpy as np

from thermal_piml_ros.io_utils import atomic_path, to_jsonable, write_json_atomic
from thermal_piml_ros.models import MODEL_NAMES, ThermalModel, create_model
from thermal_piml_ros.physics import PhysicsSolver

from .dataset_format import Dataset

TD_LABEL = 'synthetic TD-format dataset'
PY_LABEL = 'python-sim data (HF recordings)'
TIMING_SAMPLES = 20


def source_label(source: str) -> str:
    return TD_LABEL if source == 'td' else PY_LABEL


class LfIncrementModel(ThermalModel):
    """3-node model with the increment output form (reference row, not a contract model)."""

    name = 'lf-increment'

    def __init__(self, physics: PhysicsSolver, n: int = 3):
        super().__init__(physics)
        from thermal_piml_ros.nodalization_gradient import BatchSolver
        lim = self.sc.node_limits
        self.nod = self.sc.uniform_nodalization(min(max(n, lim.min), lim.max))
        self._solver = BatchSolver
        self._cache = {}

    def predict_batch(self, T0, Q, horizon_s=None):
        steps = self.physics.n_steps(horizon_s)
        if steps not in self._cache:
            self._cache[steps] = self._solver(self.physics, steps * self.sc.solver.dt, True)
        T0 = np.atleast_2d(T0)
        return self._cache[steps].solve(T0, np.atleast_2d(Q), [self.nod] * len(T0)), \
            [self.nod] * len(T0)


# ----------------------------------------------------------------------------- metrics

@dataclass
class ModelResult:
    name: str
    pred: np.ndarray            # (S, N)
    nodes: np.ndarray           # (S, n_surfaces) int
    totals: np.ndarray          # (S,) node totals
    ms_per_sample: float

    def metrics(self, sc, target, orbit=None, in_range=None) -> dict:
        err = self.pred - target
        by = {name: float(np.mean(np.abs(err[:, sl])))
              for name, sl in zip(sc.surface_names, sc.dense_slices())}
        out = {'mae_K': float(np.mean(np.abs(err))),
               'rmse_K': float(np.sqrt(np.mean(err ** 2))),
               'mae_by_surface_K': by, 'median_nodes': float(np.median(self.totals)),
               'ms_per_sample': float(self.ms_per_sample)}
        if orbit is not None:
            out['mae_by_orbit_K'] = {str(int(o)): float(np.mean(np.abs(err[orbit == o])))
                                     for o in np.unique(orbit)}
        if in_range is not None and in_range.any():
            out['mae_in_training_beta_range_K'] = float(np.mean(np.abs(err[in_range])))
        return out


def time_model(model: ThermalModel, T0, Q, n: int = TIMING_SAMPLES) -> float:
    """Median wall time (ms) of one single-sample prediction, after warm-up.

    The warm-up predicts the same ``n`` samples once, so compiles and the one-time
    assembly of a nodalization's network (cached by the solver) are not timed.
    """
    k = min(n, len(T0))
    for i in range(k):
        model.predict(T0[i], Q[i])
    times = []
    for i in range(k):
        t = time.perf_counter()
        model.predict(T0[i], Q[i])
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def run_model(model: ThermalModel, test: Dataset, chunk: int = 256) -> ModelResult:
    sc = model.sc
    preds, nods = [], []
    for i in range(0, len(test), chunk):
        p, nod = model.predict_batch(test.T0[i:i + chunk], test.Q[i:i + chunk])
        preds.append(np.asarray(p))
        nods += [tuple(int(n) for n in r) for r in nod]
    nodes = np.array(nods, int)
    if model.name in ('ann', 'persistence'):     # no solver nodes
        totals = np.zeros(len(nodes))
    else:
        totals = np.array([sc.node_total(r) for r in nodes])
    ms = time_model(model, test.T0, test.Q)
    return ModelResult(model.name, np.concatenate(preds), nodes, totals, ms)


def build_models(physics: PhysicsSolver, source: str, checkpoints: dict | None = None,
                 models_dir=None):
    """{name: model} for every contract model that can be built; {name: reason} for the rest.

    Learned models come from ``checkpoints[name]`` or else the shipped file for ``source``
    (in ``models_dir`` when given, see :func:`thermal_piml_ros.learned.default_checkpoint`).
    """
    from thermal_piml_ros.learned import LEARNED, default_checkpoint
    checkpoints = dict(checkpoints or {})
    models, missing = {}, {}
    for name in MODEL_NAMES:
        ckpt = checkpoints.get(name)
        if ckpt is None and name in LEARNED:
            ckpt = default_checkpoint(name, source, models_dir)
        try:
            models[name] = create_model(name, physics, checkpoint=ckpt)
        except (ValueError, OSError) as exc:
            missing[name] = str(exc).splitlines()[0]
    return models, missing


# ----------------------------------------------------------------------------- rollout

def pick_orbit(test: Dataset, beta: float = 45.0) -> int:
    """The held-out orbit whose beta is nearest to ``beta``."""
    orbits = np.unique(test.orbit)
    betas = np.array([test.beta_deg[test.orbit == o][0] for o in orbits])
    return int(orbits[np.argmin(np.abs(betas - beta))])


def orbit_rollout(physics: PhysicsSolver, models: dict, test: Dataset, orbit: int,
                  max_steps: int | None = None) -> dict | None:
    """Chain 50 s predictions over one orbit from the orbit's first sample; truth: HF rollout.

    Returns {'time_s': (M,), 'truth': (M, N), name: (M, N) predictions} or None when the
    orbit loads cannot be computed.
    """
    from thermal_piml_ros.precompute import orbit_loads, orbit_period_s
    sc = physics.sc
    sel = np.flatnonzero(test.orbit == orbit)
    first = sel[np.argmin(test.time_s[sel])]
    beta = float(test.beta_deg[first])
    period = orbit_period_s(sc.environment)
    h = sc.solver.horizon
    m = int(period // h) if max_steps is None else min(int(period // h), max_steps)
    angles = (float(test.orbit_angle_deg[first]) + np.arange(m) * h / period * 360.0) % 360.0
    Q_seq = np.asarray(orbit_loads(sc, beta, angles).loads_W)
    T0 = test.T0[first]
    truth = physics.solve_orbit(T0, Q_seq, segment_s=h)
    out = {'time_s': (np.arange(m) + 1) * h, 'truth': truth, 'beta_deg': beta, 'orbit': orbit}
    for name, model in models.items():
        if name == 'hf':
            continue
        T = T0.copy()
        seq = []
        for k in range(m):
            T = np.asarray(model.predict_batch(T[None], Q_seq[k][None])[0][0])
            seq.append(T)
        out[name] = np.array(seq)
    return out


# ----------------------------------------------------------------------------- figures

def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def fig_surface_mae(path, sc, metrics: dict, label: str) -> None:
    plt = _plt()
    names = list(metrics)
    x = np.arange(len(sc.surfaces))
    w = 0.8 / max(1, len(names))
    fig, ax = plt.subplots(figsize=(12, 4.5))
    for k, name in enumerate(names):
        vals = [metrics[name]['mae_by_surface_K'][s] for s in sc.surface_names]
        ax.bar(x + (k - (len(names) - 1) / 2) * w, vals, w, label=name)
    ax.set_xticks(x, sc.surface_names, rotation=30, ha='right')
    ax.set_ylabel('MAE (K)')
    ax.set_yscale('log')
    ax.set_title(f'Per-surface MAE on held-out orbits -- {label}')
    ax.legend(ncol=3, fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def fig_histograms(path, sc, results: dict, lf_metrics: dict | None, label: str) -> None:
    plt = _plt()
    piml = [r for n, r in results.items() if n.startswith('piml')]
    if not piml:
        return
    lim = sc.node_limits
    counts = np.arange(lim.min, lim.max + 1)
    S = len(sc.surfaces)
    cols = 4
    rows = -(-S // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for s in range(S):
        ax = axes[s // cols][s % cols]
        w = 0.8 / len(piml)
        for k, r in enumerate(piml):
            h = np.array([(r.nodes[:, s] == c).sum() for c in counts])
            ax.bar(counts + (k - (len(piml) - 1) / 2) * w, h, w, label=r.name)
        title = sc.surface_names[s]
        if lf_metrics is not None:
            title += f'\n(LF MAE {lf_metrics["mae_by_surface_K"][sc.surface_names[s]]:.3f} K)'
        ax.set_title(title, fontsize=8)
        ax.set_xticks(counts)
        ax.tick_params(labelsize=7)
        if s == 0:
            ax.legend(fontsize=7)
    for s in range(S, rows * cols):
        axes[s // cols][s % cols].axis('off')
    fig.suptitle(f'Nodes per dimension chosen per surface (held-out samples) -- {label}',
                 fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def fig_orbit_error(path, test: Dataset, orbit: int, results: dict, label: str) -> None:
    plt = _plt()
    sel = np.flatnonzero(test.orbit == orbit)
    sel = sel[np.argsort(test.orbit_angle_deg[sel])]
    ang = test.orbit_angle_deg[sel]
    names = [n for n in results if n != 'hf' or label == TD_LABEL]
    cols = 3
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False,
                             sharey=True)
    for k, name in enumerate(names):
        ax = axes[k // cols][k % cols]
        err = np.abs(results[name].pred[sel] - test.T_target[sel])
        med = np.median(err, axis=1)
        lo, hi = np.percentile(err, 2.5, axis=1), np.percentile(err, 97.5, axis=1)
        ax.fill_between(ang, lo, hi, alpha=0.3, label='95 % interval')
        ax.plot(ang, med, lw=1.2, label='median')
        ax.set_title(name, fontsize=9)
        ax.set_yscale('symlog', linthresh=1e-2)
        ax.set_xlabel('orbit angle (deg)', fontsize=8)
        if k % cols == 0:
            ax.set_ylabel('|error| over dense nodes (K)', fontsize=8)
        if k == 0:
            ax.legend(fontsize=7)
    for k in range(len(names), rows * cols):
        axes[k // cols][k % cols].axis('off')
    beta = test.beta_deg[sel[0]]
    fig.suptitle(f'Error over held-out orbit {orbit} (beta {beta:.1f} deg) -- {label}',
                 fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def fig_contours(path, sc, test: Dataset, idx: int, pred: np.ndarray, name: str,
                 label: str) -> None:
    plt = _plt()
    S = len(sc.surfaces)
    cols = 4
    rows = -(-S // cols)
    fig, axes = plt.subplots(rows * 2, cols, figsize=(3.3 * cols, 2.6 * rows * 2),
                             squeeze=False)
    truth_name = 'reference (TD)' if label == TD_LABEL else 'HF'
    n = sc.node_limits.dense
    for s, sl in enumerate(sc.dense_slices()):
        r, c = 2 * (s // cols), s % cols
        t, p = test.T_target[idx, sl], pred[sl]
        lo, hi = min(t.min(), p.min()), max(t.max(), p.max())
        if sc.surfaces[s].is_2d:
            for rr, field, what in ((r, t, truth_name), (r + 1, p, name)):
                im = axes[rr][c].imshow(field.reshape(n, n), vmin=lo, vmax=hi, cmap='inferno',
                                        origin='lower')
                axes[rr][c].set_title(f'{sc.surface_names[s]}: {what}', fontsize=7)
                axes[rr][c].set_xticks([])
                axes[rr][c].set_yticks([])
                cb = fig.colorbar(im, ax=axes[rr][c], fraction=0.046)
                cb.formatter.set_useOffset(False)
                cb.update_ticks()
        else:
            x = (np.arange(len(t)) + 0.5) / len(t)
            axes[r][c].plot(x, t, 'k-', label=truth_name)
            axes[r][c].plot(x, p, 'r--', label=name)
            axes[r][c].set_title(f'{sc.surface_names[s]} (1D)', fontsize=7)
            axes[r][c].legend(fontsize=6)
            axes[r][c].tick_params(labelsize=6)
            axes[r + 1][c].plot(x, p - t, 'b-')
            axes[r + 1][c].set_title(f'{sc.surface_names[s]}: error (K)', fontsize=7)
            axes[r + 1][c].tick_params(labelsize=6)
    for s in range(S, rows * cols):
        r, c = 2 * (s // cols), s % cols
        axes[r][c].axis('off')
        axes[r + 1][c].axis('off')
    fig.suptitle(f'{truth_name} vs {name}, unseen sample {idx} (orbit {int(test.orbit[idx])}, '
                 f'beta {test.beta_deg[idx]:.1f} deg, angle {test.orbit_angle_deg[idx]:.0f} deg, '
                 f'K) -- {label}', fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    _save(fig, path)


def fig_rollout(path, roll: dict, label: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    t = roll['time_s'] / 60.0
    for name, seq in roll.items():
        if name in ('time_s', 'truth', 'beta_deg', 'orbit'):
            continue
        ax.plot(t, np.mean(np.abs(seq - roll['truth']), axis=1), label=name)
    ax.set_xlabel('time since start of rollout (min)')
    ax.set_ylabel('MAE vs HF rollout (K)')
    ax.set_yscale('log')
    ax.set_title(f'Full-orbit rollout chaining 50 s predictions (orbit {roll["orbit"]}, '
                 f'beta {roll["beta_deg"]:.1f} deg) -- {label}', fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path) -> None:
    with atomic_path(path, suffix='.png') as tmp:
        fig.savefig(tmp, dpi=110, format='png')
    import matplotlib.pyplot as plt
    plt.close(fig)


# ----------------------------------------------------------------------------- driver

def residual_ann_checkpoint(source: str, models_dir=None) -> pathlib.Path:
    """The ANN that predicts T - T0 (a reference row beyond the paper), if shipped."""
    from thermal_piml_ros.paths import shipped
    name = f'ann_residual_{source}.pt'
    return pathlib.Path(models_dir) / name if models_dir else shipped('models', name)


def evaluate_source(physics: PhysicsSolver, ds: Dataset, source: str, checkpoints=None,
                    report_dir=None, rollout: bool = True, progress=None,
                    models_dir=None) -> dict:
    """Metrics (and figures, when ``report_dir`` is given) for one data source."""
    sc = physics.sc
    test = ds.by_source(source).split('test')
    if len(test) == 0:
        raise ValueError(f'dataset has no held-out (odd-orbit) samples of source {source!r}')
    label = source_label(source)
    models, missing = build_models(physics, source, checkpoints, models_dir)
    results = {}
    for name, model in models.items():
        if progress:
            progress(f'{source}: {name}')
        results[name] = run_model(model, test)
    train_betas = ds.by_source(source).split('train').beta_deg
    in_range = np.ones(len(test), bool) if len(train_betas) == 0 else \
        (test.beta_deg >= train_betas.min() - 1e-9) & (test.beta_deg <= train_betas.max() + 1e-9)
    metrics = {n: r.metrics(sc, test.T_target, test.orbit, in_range) for n, r in results.items()}
    ref = {'lf-increment': run_model(LfIncrementModel(physics), test).metrics(
        sc, test.T_target, test.orbit, in_range)}
    residual = residual_ann_checkpoint(source, models_dir)
    if residual.exists():
        from thermal_piml_ros.learned import model_from_checkpoint
        ref['ann-residual'] = run_model(model_from_checkpoint('ann', physics, residual),
                                        test).metrics(sc, test.T_target, test.orbit, in_range)
    out = {'models': metrics, 'reference_models': ref, 'unavailable': missing,
           'samples': int(len(test)), 'source': source, 'dataset_label': label,
           'samples_in_training_beta_range': int(in_range.sum()),
           'training_beta_range_deg': [float(train_betas.min()), float(train_betas.max())]
           if len(train_betas) else None,
           'orbits': sorted(int(o) for o in np.unique(test.orbit))}
    roll = None
    if rollout and source == 'python':
        try:
            roll = orbit_rollout(physics, models, test, pick_orbit(test))
        except Exception as exc:       # loads unavailable for a spacecraft: report, go on
            out['rollout_error'] = str(exc).splitlines()[0]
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


def markdown_report(results: dict, dataset_path: str, sc) -> str:
    lines = ['# thermal_piml_ros evaluation', '',
             f'Dataset: `{dataset_path}`; spacecraft `{sc.name}` (sha256 {sc.sha256[:12]}); '
             f'held-out odd orbits; horizon {sc.solver.horizon:g} s.', '']
    for source, res in results.items():
        label = res['dataset_label']
        lines += [f'## {label} ({res["samples"]} held-out samples, orbits '
                  f'{", ".join(map(str, res["orbits"]))})', '']
        if source == 'td':
            lines += ['All numbers and figures in this section are on the **synthetic '
                      'TD-format dataset** (the package\'s reference solver, not Thermal '
                      'Desktop).', '']
        rng = res.get('training_beta_range_deg')
        lines += ['| model | MAE (K) | RMSE (K) | MAE inside the training beta range (K) | '
                  'median nodes | ms / sample |', '| --- | --- | --- | --- | --- | --- |']
        rows = list(res['models'].items()) + [(f'{k} (reference)', v)
                                              for k, v in res.get('reference_models',
                                                                  {}).items()]
        for name, m in rows:
            inr = m.get('mae_in_training_beta_range_K')
            inr = f'{inr:.4f}' if inr is not None else '-'
            lines.append(f'| {name} | {m["mae_K"]:.4f} | {m["rmse_K"]:.4f} | {inr} | '
                         f'{m["median_nodes"]:.0f} | {m["ms_per_sample"]:.2f} |')
        if rng:
            n_in = res['samples_in_training_beta_range']
            lines += ['', f'"Inside the training beta range": the {n_in} held-out samples whose '
                      f'beta lies within the training orbits\' [{rng[0]:g}, {rng[1]:g}] deg '
                      '(the others are an extrapolation in beta).']
        if res.get('unavailable'):
            why = '; '.join(f'{k}: {v}' for k, v in res['unavailable'].items())
            lines += ['', f'Not evaluated: {why}']
        lines += ['', '### MAE per surface (K)', '',
                  '| surface | ' + ' | '.join(res['models']) + ' |',
                  '| --- | ' + ' | '.join('---' for _ in res['models']) + ' |']
        for s in sc.surface_names:
            lines.append(f'| {s} | ' + ' | '.join(f'{m["mae_by_surface_K"][s]:.4f}'
                                                  for m in res['models'].values()) + ' |')
        if 'rollout' in res:
            r = res['rollout']
            lines += ['', f'### Full-orbit rollout (beyond the paper): {r["steps"]} chained '
                      f'{r["horizon_s"]:g} s predictions over orbit {r["orbit"]} '
                      f'(beta {r["beta_deg"]:.1f} deg), against the HF rollout', '',
                      '| model | mean MAE over the orbit (K) | MAE at the end (K) |',
                      '| --- | --- | --- |']
            for n, v in r['mae_K'].items():
                lines.append(f'| {n} | {v:.4f} | {r["final_mae_K"][n]:.4f} |')
        if res.get('figures'):
            lines += ['']
            captions = {'surface_mae': 'Per-surface MAE of every model',
                        'nodalization_histogram': 'Nodalizations chosen per surface',
                        'orbit_error': 'Error over one held-out orbit near beta 45 deg',
                        'contours': 'Predicted vs truth per surface, one unseen sample',
                        'rollout': 'Full-orbit rollout error'}
            for key, fname in res['figures'].items():
                lines += [f'![{captions.get(key, key)} -- {label}]({fname})', '']
        lines.append('')
    lines += ['Timing: median wall time of one single-sample prediction after warm-up on '
              'this machine (the physics models include down/up-sampling).', '']
    return '\n'.join(lines)


def evaluate(physics: PhysicsSolver, ds: Dataset, dataset_path: str, sources=None,
             checkpoints=None, report_dir=None, json_path=None, progress=None,
             rollout: bool = True, models_dir=None) -> dict:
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
    results = {s: evaluate_source(physics, ds, s, checkpoints, report_dir, rollout=rollout,
                                  progress=progress, models_dir=models_dir) for s in sources}
    main = results[sources[0]]
    out = {'models': main['models'], 'samples': main['samples'], 'dataset': str(dataset_path),
           'source': sources[0], 'dataset_label': main['dataset_label'],
           'spacecraft_sha256': sc.sha256, 'sources': results}
    out = to_jsonable(out)
    if report_dir is not None:
        d = pathlib.Path(report_dir)
        from thermal_piml_ros.io_utils import write_text_atomic
        write_text_atomic(d / 'report.md', markdown_report(results, dataset_path, sc))
        write_json_atomic(d / 'metrics.json', out)
    if json_path is not None:
        write_json_atomic(json_path, out)
    return out


__all__ = ['evaluate', 'evaluate_source', 'markdown_report', 'LfIncrementModel', 'TD_LABEL',
           'orbit_rollout', 'pick_orbit']
