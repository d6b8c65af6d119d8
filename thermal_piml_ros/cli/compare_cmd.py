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
`thermal-piml compare-sources`: the reference solver against the embedded solver.

Its systematic difference from the embedded solver, per surface.

For every TD sample of a dataset (the synthetic TD-format dataset written by
``reference``, or a real Thermal Desktop export: the title says which, from the dataset's
``synthetic_td`` metadata) the embedded HF solver is run from the sample's initial
temperatures with its loads held for the horizon, and compared with the sample's
target (the reference solver's own temperatures one horizon later)::

    d = T_target(reference) - T_HF(T0, Q)       per dense node and sample

Per surface: the mean offset (mean of d), the MAE (mean of |d|), the largest |d|,
and for scale the persistence MAE (mean |T_target - T0|). Output: a Markdown table
on stdout (or ``--table FILE``), a PNG plot (``--plot``, default next to the
dataset), optionally ``--json``.
"""
from __future__ import annotations

import pathlib
import time

import numpy as np

from thermal_piml_ros.cli.common import add_spacecraft_argument
from thermal_piml_ros.common.io_utils import (atomic_path, check_output_file, write_json_atomic,
                                              write_text_atomic)
from thermal_piml_ros.training.task_pool import progress

TITLE = ('Reference solver (synthetic TD-format dataset) minus embedded HF solver')
TITLE_TD = 'Thermal Desktop export minus embedded HF solver'


def title(meta: dict) -> str:
    """
    Return the title for a dataset, which says where its TD samples come from.

    From the reference solver (metadata ``synthetic_td``) or from a real Thermal Desktop
    export.
    """
    return TITLE if meta.get('synthetic_td') else TITLE_TD


def add_arguments(p) -> None:
    add_spacecraft_argument(p)
    p.add_argument('--dataset', default='data/dataset.npz', metavar='FILE',
                   help='sample file with TD samples (default: data/dataset.npz)')
    p.add_argument('--split', default='all', choices=('all', 'train', 'test'),
                   help='samples to compare (default: all)')
    p.add_argument('--plot', '--out', dest='plot', default=None, metavar='FILE.png',
                   help='PNG plot (default: <dataset>_compare_sources.png)')
    p.add_argument('--table', default=None, metavar='FILE.md',
                   help='also write the Markdown table here')
    p.add_argument('--json', default=None, metavar='FILE', help='also write the numbers as JSON')


def compare(ds, sc, hf, bar=None) -> dict:
    from thermal_piml_ros.training.dataset_builder import hf_targets
    td = ds.by_source('td')
    pred = hf_targets(hf, td.T0, td.Q, float(ds.meta.get('horizon_s', sc.solver.horizon)),
                      progress=None if bar is None else bar.update)
    d = td.T_target - pred
    rows = {}
    for name, sl in zip(sc.surface_names, sc.dense_slices()):
        rows[name] = {'mean_offset_K': float(d[:, sl].mean()),
                      'mae_K': float(np.abs(d[:, sl]).mean()),
                      'max_abs_K': float(np.abs(d[:, sl]).max()),
                      'persistence_mae_K': float(np.abs(td.T_target[:, sl] - td.T0[:, sl]).mean())}
    return {'samples': int(len(td)), 'surfaces': rows,
            'all': {'mean_offset_K': float(d.mean()), 'mae_K': float(np.abs(d).mean()),
                    'max_abs_K': float(np.abs(d).max()),
                    'persistence_mae_K': float(np.abs(td.T_target - td.T0).mean())},
            '_per_sample_mae': np.abs(d).mean(axis=1), '_angle': td.orbit_angle_deg,
            '_beta': td.beta_deg}


def table(result: dict, horizon: float) -> str:
    head = f'{result.get("title", TITLE)}, horizon {horizon:g} s, {result["samples"]} samples'
    lines = [head, '',
             '| surface | mean offset (K) | MAE (K) | max abs (K) | persistence MAE (K) |',
             '| --- | ---: | ---: | ---: | ---: |']
    for name, r in list(result['surfaces'].items()) + [('**all**', result['all'])]:
        lines.append(f'| {name} | {r["mean_offset_K"]:+.4f} | {r["mae_K"]:.4f} | '
                     f'{r["max_abs_K"]:.4f} | {r["persistence_mae_K"]:.4f} |')
    return '\n'.join(lines) + '\n'


def plot(result: dict, path, horizon: float) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = list(result['surfaces'])
    off = [result['surfaces'][n]['mean_offset_K'] for n in names]
    mae = [result['surfaces'][n]['mae_K'] for n in names]
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={'width_ratios': [3, 2]})
    x = np.arange(len(names))
    a.bar(x - 0.2, off, 0.4, label='mean offset')
    a.bar(x + 0.2, mae, 0.4, label='MAE')
    a.axhline(0.0, color='k', lw=0.6)
    a.set_xticks(x, names, rotation=45, ha='right')
    a.set_ylabel('K')
    a.set_title(f'per surface, horizon {horizon:g} s')
    a.legend()
    sc = b.scatter(result['_angle'], result['_per_sample_mae'], c=result['_beta'], s=6,
                   cmap='viridis')
    fig.colorbar(sc, ax=b, label='beta (deg)')
    b.set_xlabel('orbit angle (deg)')
    b.set_ylabel('sample MAE (K)')
    b.set_title('per sample')
    fig.suptitle(f'{result.get("title", TITLE)} ({result["samples"]} samples)', fontsize=10)
    fig.tight_layout()
    with atomic_path(path, suffix='.png') as tmp:
        fig.savefig(tmp, dpi=110, format='png')
    plt.close(fig)


def run(args) -> int:
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    from thermal_piml_ros.training.dataset_format import load_dataset
    t0 = time.perf_counter()
    for out in (args.plot, args.table, args.json):
        if out:
            check_output_file(out)
    ds = load_dataset(args.dataset)
    sc = load_spacecraft(args.spacecraft)
    sha = ds.meta.get('spacecraft_sha256')
    if sha and sha != sc.sha256:
        raise ValueError(f'dataset {args.dataset}: made for spacecraft '
                         f'{ds.meta.get("spacecraft_name", "?")} ({sha[:12]}), not {sc.name} '
                         f'({sc.sha256[:12]}); pass the matching --spacecraft')
    if ds.T0.shape[1] != sc.n_dense:
        raise ValueError(f'dataset {args.dataset}: {ds.T0.shape[1]} nodes per sample, the '
                         f'spacecraft has {sc.n_dense}')
    if args.split != 'all':
        ds = ds.split(args.split)
    if not np.any(ds.source == 'td'):
        raise ValueError(f'dataset {args.dataset}: no TD samples (build it with '
                         f'"thermal-piml dataset --td DIR")')
    horizon = float(ds.meta.get('horizon_s', sc.solver.horizon))
    bar = progress(int(np.sum(ds.source == 'td')), 'HF', 'sample')
    try:
        result = compare(ds, sc, PhysicsSolver(sc), bar)
    finally:
        bar.close()
    result['title'] = title(ds.meta)
    text = table(result, horizon)
    plot_path = pathlib.Path(args.plot) if args.plot else \
        pathlib.Path(args.dataset).with_name(pathlib.Path(args.dataset).stem
                                             + '_compare_sources.png')
    plot(result, plot_path, horizon)
    if args.table:
        write_text_atomic(args.table, text)
    if args.json:
        write_json_atomic(args.json, {'dataset': str(args.dataset),
                                      'horizon_s': horizon, 'split': args.split,
                                      **{k: v for k, v in result.items()
                                         if not k.startswith('_')}})
    print(text, end='')
    print(f'\nplot: {plot_path} ({time.perf_counter() - t0:.1f} s)')
    return 0
