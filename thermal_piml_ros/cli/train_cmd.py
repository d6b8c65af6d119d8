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
`thermal-piml train --model piml-a|piml-as|ann`: train a learned model, write its checkpoint.

Examples::

    thermal-piml train --model piml-a                       # data/dataset.npz, python source
    thermal-piml train --model piml-as --source td          # the synthetic TD-format dataset
    thermal-piml train --model piml-a --preset quick        # data/quick/dataset.npz, fast
    thermal-piml train --model piml-a --resume              # continue an interrupted run

The dataset defaults to ``data/dataset.npz`` (``data/quick/dataset.npz`` with
``--preset quick``) and is built first if missing (``generate``, ``reference``,
``dataset``). The checkpoint (default ``models/<model>.pt`` by the shipped
names of :mod:`thermal_piml_ros.models.checkpoints`) is written atomically, only when the
validation loss improves. See docs/learning.md.
"""
from __future__ import annotations

import pathlib

from thermal_piml_ros.cli.common import add_spacecraft_argument, resolve_dataset, spacecraft_from
from thermal_piml_ros.models.checkpoints import DEFAULT_FILES, SOURCE_FILES


def default_out(model: str, source: str) -> pathlib.Path:
    name = SOURCE_FILES.get((model, source), DEFAULT_FILES[model])
    return pathlib.Path('models') / name


def add_arguments(p) -> None:
    from thermal_piml_ros.models.names import LEARNED_MODELS
    from thermal_piml_ros.training.train_settings import PRESETS
    p.add_argument('--model', required=True, choices=LEARNED_MODELS, help='model to train')
    p.add_argument('--dataset', default=None, metavar='FILE',
                   help='sample file (default data/dataset.npz, or data/quick/dataset.npz with '
                        '--preset quick; built first if missing)')
    p.add_argument('--source', default=None, choices=('python', 'td'),
                   help='data source to train on (default: python; td for piml-as)')
    p.add_argument('--epochs', type=int, default=None, help='epochs (default: from the preset)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--out', default=None, metavar='FILE',
                   help='checkpoint to write (default by model and source: models/piml_a.pt, '
                        'piml_a_td.pt, piml_as.pt, ann_python.pt, ann_td.pt)')
    p.add_argument('--resume', action='store_true',
                   help='continue from the checkpoint at --out (model, optimizer, schedule)')
    p.add_argument('--preset', default='default', choices=tuple(PRESETS),
                   help='training size: quick, default (shipped models) or tiny (tests)')
    p.add_argument('--batch-size', type=int, default=None, help='samples per step')
    p.add_argument('--lr', type=float, default=None, help='peak learning rate')
    p.add_argument('--temperature-scale', default=None, metavar='K',
                   help="unit of the temperatures in L_m, K, or 'std' (default: see docs)")
    p.add_argument('--ann-residual', action='store_true',
                   help='ann: predict the change T - T0 instead of T (the reference variant)')
    p.add_argument('--augment', type=int, default=0, metavar='N',
                   help='add N perturbed python training samples (perturbed starts, '
                        'dissipation, load steps; HF targets; training/augmentation.py) '
                        '(default 0: none)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    add_spacecraft_argument(p)


def run(args) -> int:
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    from thermal_piml_ros.training.dataset_format import load_dataset
    from thermal_piml_ros.training.train import train_model
    from thermal_piml_ros.training.train_settings import settings_for
    source = args.source or ('td' if args.model == 'piml-as' else 'python')
    if args.epochs is not None and args.epochs < 1:
        raise ValueError(f'--epochs must be >= 1, got {args.epochs}')
    if args.batch_size is not None and args.batch_size < 1:
        raise ValueError(f'--batch-size must be >= 1, got {args.batch_size}')
    scale = args.temperature_scale
    if scale is not None and scale != 'std':
        try:
            scale = float(scale)
        except ValueError:
            raise ValueError(f"--temperature-scale must be a number or 'std', got {scale!r}") \
                from None
    settings = settings_for(args.model, args.preset, source=source, epochs=args.epochs,
                            seed=args.seed, batch_size=args.batch_size, lr=args.lr,
                            temperature_scale_K=scale,
                            ann_residual=True if args.ann_residual else None)
    sc = spacecraft_from(args.spacecraft)
    path = resolve_dataset(args.dataset, args.preset in ('quick', 'tiny'), args.spacecraft)
    ds = load_dataset(path)
    out = pathlib.Path(args.out) if args.out else default_out(args.model, source)
    physics = PhysicsSolver(sc)
    if args.augment:
        from thermal_piml_ros.training.augmentation import augment, SOURCE
        if source != SOURCE:
            raise ValueError(f'--augment: only the {SOURCE} source (HF targets); the {source} '
                             "source's targets come from its own exports")
        ds = augment(ds, physics, args.augment, seed=args.seed)
        print(f'{args.model}: {args.augment} augmented {SOURCE} training samples (seed '
              f'{args.seed})')
    res = train_model(ds, physics, settings, out, resume=args.resume,
                      progress=not args.no_progress)
    last = res.history[-1] if res.history else {}
    extra = ', '.join(f'{k} {v:.4g}' for k, v in last.items()
                      if k.startswith('val_') and isinstance(v, float))
    print(f'{args.model}: best validation loss {res.best_val_loss:.5g} ({extra}); '
          f'{res.steps} steps in {res.seconds:.0f} s -> {out}')
    return 0
