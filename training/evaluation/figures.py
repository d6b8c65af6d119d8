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

"""The PNG figures of the evaluation report (matplotlib, Agg backend)."""
from __future__ import annotations

import numpy as np

from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.training.dataset_format import Dataset
from thermal_piml_ros.training.evaluation.report import TD_LABEL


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
