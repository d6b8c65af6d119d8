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
`thermal-piml bounds`: fit the error bounds of every model (split conformal), write the JSON.

Examples::

    thermal-piml bounds                                   # models/error_bounds.json
    thermal-piml bounds --dataset data/dataset.npz --models-dir models --stride 3

Fitted on the calibration half of the held-out orbits (orbit % 4 == 1), coverage measured
on the other half (orbit % 4 == 3); see training/evaluation/bounds.py. The file goes
next to the checkpoints (``--models-dir``, default the shipped models/), where
``thermal-piml predict``/``forecast``, ``evaluate`` and the node look for it.
"""
from __future__ import annotations

import pathlib
import sys

from thermal_piml_ros.cli.common import add_spacecraft_argument, resolve_dataset, spacecraft_from
from thermal_piml_ros.common.io_utils import check_output_file
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.models.error_bounds import BOUNDS_FILE, DEFAULT_COVERAGE, QUANTITIES
from thermal_piml_ros.models.names import LEARNED_MODELS, MODEL_NAMES


def add_arguments(p) -> None:
    p.add_argument('--dataset', default=None, metavar='FILE',
                   help='sample file (default data/dataset.npz, data/quick/dataset.npz with '
                        '--quick; built first if missing)')
    p.add_argument('--quick', action='store_true', help='use (or build) the quick dataset')
    p.add_argument('--source', default=None, choices=('python', 'td'),
                   help='fit one data source (default: every source in the dataset)')
    p.add_argument('--models-dir', default=None, metavar='DIR',
                   help='checkpoints by their shipped names (default: the shipped models/)')
    p.add_argument('--out', default=None, metavar='FILE',
                   help=f'bounds file (default: {BOUNDS_FILE} in the models directory)')
    p.add_argument('--coverage', type=float, default=DEFAULT_COVERAGE,
                   help=f'stated coverage, in (0, 1) (default {DEFAULT_COVERAGE})')
    p.add_argument('--stride', type=int, default=None, metavar='N',
                   help='a rollout starts at every N-th sample of an orbit (default 3)')
    p.add_argument('--model', action='append', default=None, choices=MODEL_NAMES,
                   help='fit only this model (repeatable; default: every model)')
    for name in LEARNED_MODELS:
        p.add_argument(f'--{name}', dest=name.replace('-', '_'), default=None, metavar='CKPT',
                       help=f'checkpoint of {name} (default: the shipped one, by source)')
    add_spacecraft_argument(p)


def run(args) -> int:
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    from thermal_piml_ros.radiation.beta_grid import BetaGrid
    from thermal_piml_ros.training.dataset_format import load_dataset
    from thermal_piml_ros.training.evaluation.bounds import DEFAULT_STRIDE, fit_bounds, \
        write_bounds
    if not 0 < args.coverage < 1:
        raise ValueError(f'--coverage must be within (0, 1), got {args.coverage:g}')
    stride = DEFAULT_STRIDE if args.stride is None else args.stride
    if stride < 1:
        raise ValueError(f'--stride must be >= 1, got {stride}')
    out = pathlib.Path(args.out) if args.out else (
        pathlib.Path(args.models_dir) / BOUNDS_FILE if args.models_dir
        else shipped('models', BOUNDS_FILE))
    check_output_file(out)
    sc = spacecraft_from(args.spacecraft)
    path = resolve_dataset(args.dataset, args.quick, args.spacecraft)
    ds = load_dataset(path)
    physics = PhysicsSolver(sc)
    BetaGrid(sc).install()     # the loads the node and the CLI forecasts use
    ckpts = {k: getattr(args, k.replace('-', '_')) for k in LEARNED_MODELS}
    ckpts = {k: v for k, v in ckpts.items() if v is not None}

    def progress(msg):
        print(f'bounds: {msg}', file=sys.stderr, flush=True)
    data = fit_bounds(physics, ds, str(path), sources=[args.source] if args.source else None,
                      checkpoints=ckpts, models_dir=args.models_dir, coverage=args.coverage,
                      stride=stride, progress=progress, models=args.model)
    write_bounds(out, data)
    print(f'{out}: coverage {data["coverage"]:g}, {len(data["entries"])} tables, '
          f'{data["runtime_s"]:.0f} s')
    for e in data['entries']:
        test = e.get('coverage_test') or {}
        got = test.get('bound_coverage')
        worst = ', '.join(f'{q} {float(max(max(b[k]) for b in e["bound_K"])):.3g} K'
                          for k, q in enumerate(QUANTITIES))
        print(f'  {e["source"]:6s} {e["model"]:12s} coverage on the test half: '
              f'{"-" if got is None else f"{got:.3f}"}  largest bounds: {worst}')
    return 0
