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
`thermal-piml evaluate`: every model on the held-out (odd) orbits, report + plots + JSON.

Examples::

    thermal-piml evaluate                                   # data/dataset.npz (built if missing)
    thermal-piml evaluate --source python --json metrics.json
    thermal-piml evaluate --report models/report            # report.md, PNGs, metrics.json
    thermal-piml evaluate --ood-only --json ood.json        # only the OOD suite (faster)
    thermal-piml evaluate --fit-novelty --models-dir models # add the physics floor's score
    thermal-piml evaluate --fit-novelty --keep-score        # add only the floor refinement
    thermal-piml evaluate --ood-only --no-floor             # the PIML networks alone

``--json`` writes ``{"models": {NAME: {"mae_K", "rmse_K", "mae_by_surface_K",
"median_nodes", "ms_per_sample", "bound_coverage", ...}}, "samples", "dataset", "ood":
{"cases": {CASE: {"description", "models": {NAME: {"mae_K", "rmse_K", "surface_max_err_K",
"surface_min_err_K", "bound_coverage"}}, "worse_than_lf", ...}}, "summary", ...}, ...}``
for the first evaluated source (python when present) and every source under ``sources``.
Every number of the ``td`` source is on the *synthetic TD-format dataset*. The
out-of-distribution suite (``ood``, training/evaluation/ood.py) runs by default;
``--no-ood`` skips it, ``--ood-only`` runs only it.

``--no-floor`` evaluates the PIML models without their physics floor (the networks
alone, as if the checkpoints had no novelty score; ``"physics_floor": false`` in the
JSON): what the floor protects against. The served models always have it.

``--fit-novelty`` evaluates nothing: it fits the novelty score of the physics floor
(:mod:`thermal_piml_ros.models.novelty`) and the floor's refinement
(:mod:`thermal_piml_ros.models.floor_refinement`) on the training split of each PIML
checkpoint's own source in the dataset and stores them in the checkpoint (atomic rewrite,
no retraining): the checkpoints given by ``--piml-a`` / ``--piml-as``, else every PIML
checkpoint of ``--models-dir`` (default: the shipped models/); ``--keep-score`` leaves a
checkpoint's novelty score as it is and adds only the refinement. ``thermal-piml train``
stores both by itself.

With a bounds file (``error_bounds.json`` in ``--models-dir``, default the shipped
models/; written by ``thermal-piml bounds``), ``bound_coverage`` is the fraction of the
errors of each surface's min / max / mean within the model's error bound: on the held-out
orbits = 3 mod 4 (the half the bounds were not fitted on; at 50 s, with
``bound_coverage_by_quantity`` and ``bound_coverage_by_horizon_s`` for the chained
forecasts) and on every OOD case.
"""
from __future__ import annotations

import sys

from thermal_piml_ros.cli.common import add_spacecraft_argument, resolve_dataset, spacecraft_from
from thermal_piml_ros.models.names import LEARNED_MODELS


def add_arguments(p) -> None:
    p.add_argument('--dataset', default=None, metavar='FILE',
                   help='sample file (default data/dataset.npz, data/quick/dataset.npz with '
                        '--quick; built first if missing)')
    p.add_argument('--source', default=None, choices=('python', 'td'),
                   help='evaluate one data source (default: every source in the dataset)')
    p.add_argument('--json', default=None, metavar='FILE', help='write the metrics JSON here')
    p.add_argument('--report', default=None, metavar='DIR',
                   help='write report.md, metrics.json and the PNG figures into DIR')
    p.add_argument('--quick', action='store_true', help='use (or build) the quick dataset')
    p.add_argument('--models-dir', default=None, metavar='DIR',
                   help='take the learned checkpoints from DIR by their shipped names '
                        '(default: the shipped models/)')
    for name in LEARNED_MODELS:
        p.add_argument(f'--{name}', dest=name.replace('-', '_'), default=None, metavar='CKPT',
                       help=f'checkpoint of {name} (default: the shipped one'
                            + (', by source' if name == 'ann' else '') + ')')
    ood = p.add_mutually_exclusive_group()
    ood.add_argument('--no-ood', action='store_true',
                     help='skip the out-of-distribution suite')
    ood.add_argument('--ood-only', action='store_true',
                     help='run only the out-of-distribution suite (not the held-out orbits)')
    ood.add_argument('--fit-novelty', action='store_true',
                     help='evaluate nothing: fit the novelty score of the physics floor on the '
                          'training split of each PIML checkpoint and store it there')
    p.add_argument('--no-floor', action='store_true',
                   help='evaluate the PIML models without their physics floor (the networks '
                        'alone)')
    p.add_argument('--keep-score', action='store_true',
                   help='with --fit-novelty: keep the novelty score of a checkpoint that has '
                        'one, add only the floor refinement')
    add_spacecraft_argument(p)


def run(args) -> int:
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    from thermal_piml_ros.training.dataset_format import load_dataset
    from thermal_piml_ros.training.evaluation.evaluate import evaluate
    if args.keep_score and not args.fit_novelty:
        raise ValueError('--keep-score only goes with --fit-novelty')
    if args.no_floor and args.fit_novelty:
        raise ValueError('--no-floor does not go with --fit-novelty')
    sc = spacecraft_from(args.spacecraft)
    path = resolve_dataset(args.dataset, args.quick, args.spacecraft)
    ds = load_dataset(path)
    physics = PhysicsSolver(sc)
    ckpts = {k: getattr(args, k.replace('-', '_')) for k in LEARNED_MODELS}
    ckpts = {k: v for k, v in ckpts.items() if v is not None}
    if args.fit_novelty:
        return _fit_novelty(sc, ds, ckpts, args.models_dir, args.keep_score)

    def progress(msg):
        print(f'evaluate: {msg}', file=sys.stderr, flush=True)
    out = evaluate(physics, ds, str(path), sources=[args.source] if args.source else None,
                   checkpoints=ckpts, report_dir=args.report, json_path=args.json,
                   progress=progress, models_dir=args.models_dir,
                   in_distribution=not args.ood_only, ood=not args.no_ood,
                   floor=not args.no_floor)
    for source, res in out['sources'].items():
        if 'models' in res:
            print(f'{res["dataset_label"]}: {res["samples"]} held-out samples')
            for name, m in res['models'].items():
                cov = m.get('bound_coverage')
                print(f'  {name:12s} MAE {m["mae_K"]:.4f} K  RMSE {m["rmse_K"]:.4f} K  '
                      f'median nodes {m["median_nodes"]:.0f}  '
                      f'{m["ms_per_sample"]:.2f} ms/sample'
                      + ('' if cov is None else f'  bound coverage {cov:.3f}'))
        if 'ood' in res:
            ood = res['ood']
            print(f'{res["dataset_label"]}: out-of-distribution suite, {len(ood["cases"])} '
                  f'cases (truth: {ood["truth"]})')
            for name, m in ood['summary'].items():
                mean = '-' if m['mean_mae_K'] is None else f'{m["mean_mae_K"]:.4f}'
                print(f'  {name:12s} mean MAE {mean} K  worse than lf in {m["worse_than_lf"]} '
                      f'of {m["cases"] + m["failed"]} cases  failed {m["failed"]}')
        for name, why in res.get('unavailable', {}).items():
            print(f'  {name:12s} not evaluated: {why}')
    return 0


def _fit_novelty(sc, ds, ckpts: dict, models_dir, keep_score: bool = False) -> int:
    import pathlib

    from thermal_piml_ros.models.checkpoints import DEFAULT_FILES, SOURCE_FILES
    from thermal_piml_ros.models.names import PIML_MODELS
    from thermal_piml_ros.training.train import fit_novelty
    paths = [pathlib.Path(v) for k, v in ckpts.items() if k in PIML_MODELS]
    if not paths:
        from thermal_piml_ros.common.paths import shipped
        names = [DEFAULT_FILES[n] for n in PIML_MODELS] + \
            [f for (n, _), f in SOURCE_FILES.items() if n in PIML_MODELS]
        paths = [pathlib.Path(models_dir) / f if models_dir else shipped('models', f)
                 for f in names]
        paths = [p for p in paths if p.exists()]
    for path in paths:
        nov = fit_novelty(path, ds, sc, keep_score)
        print(f'{path}: novelty score ({"kept" if keep_score else "fitted"}) of '
              f'{nov.n_fit} training samples, threshold {nov.threshold:.4g}, shift whole up '
              f'to {nov.shift_full:.4g}; floor refinement fitted')
    return 0
