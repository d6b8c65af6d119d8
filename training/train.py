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
Training of the learned models: ``piml-a``, ``piml-as`` (transfer networks) and ``ann``.

PIML-A / PIML-AS are trained end to end through the embedded FD solver: the
transfer network proposes continuous node counts (and shifts); every sample is
solved at the bracketing integer nodalizations and the per-surface blend of
:mod:`thermal_piml_ros.learning.nodalization_relaxation` carries the gradient back (the JAX
part runs behind :mod:`thermal_piml_ros.learning.bridge`). The loss is
``L = L_m + L_c`` (:mod:`thermal_piml_ros.learning.losses`).

Temperatures in ``L_m`` are measured in units of ``temperature_scale_K`` (default
5 K): SPEC section 2 does not state the unit, and the unit sets the trade-off
between accuracy and the cost loss (docs/learning.md, "The loss").
``temperature_scale_K = 1`` gives the loss in K^2; ``'std'`` uses the standard
deviation of the training targets.

The ANN is trained on ``L_m`` alone (same weights and scale).

Validation uses held-out samples of the *training* orbits (a seeded
``val_fraction``; the odd orbits stay untouched for
:mod:`thermal_piml_ros.training.evaluation.evaluate`)
with the rounded, integer nodalization that inference uses. The checkpoint
(:func:`thermal_piml_ros.models.checkpoints.save_checkpoint`, atomic) is written only when
the validation loss improves; ``resume`` continues from it (model, optimizer,
LR schedule, epoch) -- the data order of every epoch is a function of
(seed, epoch), so a resumed run sees the same batches as an uninterrupted one.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
import pathlib
import sys
import time

import numpy as np
from thermal_piml_ros.learning.losses import PimlLoss
from thermal_piml_ros.learning.nodalization_relaxation import RelaxedNodalization
from thermal_piml_ros.models.ann import AnnConfig, AnnNet
from thermal_piml_ros.models.checkpoints import (add_novelty, build_network, check_checkpoint,
                                                 CheckpointError, read_checkpoint,
                                                 save_checkpoint)
from thermal_piml_ros.models.floor_refinement import FloorRefinement
from thermal_piml_ros.models.names import PIML_MODELS
from thermal_piml_ros.models.novelty import NoveltyScore
from thermal_piml_ros.models.piml import chosen_nodalizations, DEFAULT_FLOOR, floor_nodalization
from thermal_piml_ros.models.transfer_net import default_config, Featurizer, TransferNet
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.training.dataset_format import Dataset
from thermal_piml_ros.training.train_settings import TrainSettings
import torch


# ----------------------------------------------------------------------------- data

@dataclass
class Split:
    T0: np.ndarray
    Q: np.ndarray
    T: np.ndarray

    def __len__(self):
        return len(self.T0)


DATASET_META = ('created_by', 'created_at', 'augmented')     # kept in the checkpoint


def train_val_split(ds: Dataset, settings: TrainSettings):
    """(train, val) from the even (training) orbits; the odd orbits are not touched."""
    tr = ds.split('train')
    if len(tr) == 0:
        raise ValueError('dataset has no training samples (even orbits) for source '
                         f'{settings.source!r}')
    rng = np.random.default_rng(settings.seed)
    order = rng.permutation(len(tr))
    n_val = max(1, int(round(settings.val_fraction * len(tr)))) if len(tr) > 1 else 0
    val_idx, tr_idx = np.sort(order[:n_val]), np.sort(order[n_val:])
    if n_val == 0:
        val_idx = tr_idx
    if settings.max_train_samples and len(tr_idx) > settings.max_train_samples:
        tr_idx = np.sort(rng.choice(tr_idx, settings.max_train_samples, replace=False))
        val_idx = val_idx[:max(2, settings.max_train_samples // 3)]

    def take(idx):
        return Split(tr.T0[idx], tr.Q[idx], tr.T_target[idx])
    return take(tr_idx), take(val_idx)


def temperature_scale(settings: TrainSettings, train: Split) -> float:
    s = settings.temperature_scale_K
    if isinstance(s, str):
        if s != 'std':
            raise ValueError(f"temperature_scale_K must be 'std' or a number, got {s!r}")
        return float(np.std(train.T))
    s = float(s)
    if not s > 0:
        raise ValueError('temperature_scale_K must be > 0')
    return s


# ----------------------------------------------------------------------------- schedule

def lr_lambda(total_steps: int, warmup: int, min_fraction: float):
    """Linear warm-up, then cosine decay to ``min_fraction`` of the peak rate."""
    def f(step: int) -> float:
        if step < warmup:
            return (step + 1) / max(1, warmup)
        t = min(1.0, (step - warmup) / max(1, total_steps - warmup))
        return min_fraction + (1 - min_fraction) * 0.5 * (1 + math.cos(math.pi * t))
    return f


# ----------------------------------------------------------------------------- trainer

@dataclass
class TrainResult:
    path: pathlib.Path
    best_val_loss: float
    epochs_run: int
    steps: int
    seconds: float
    history: list = field(default_factory=list)


class _Task:
    """Model-specific pieces: build the net, one training loss, one validation loss."""

    def __init__(self, settings: TrainSettings, physics: PhysicsSolver, train: Split,
                 scale: float):
        self.s = settings
        self.physics = physics
        self.sc = physics.sc
        self.scale = scale
        self.loss = PimlLoss(self.sc)
        self.train = train

    def finalize(self, net) -> dict:
        """Extra checkpoint entries computed from the best network (none by default)."""
        return {}


class _PimlTask(_Task):
    def __init__(self, settings, physics, train, scale):
        super().__init__(settings, physics, train, scale)

    def build(self):
        s = self.s
        cfg = default_config(self.sc, hidden=tuple(s.hidden), shift=s.model == 'piml-as',
                             dense_loads=s.dense_loads, init_nodes=s.init_nodes,
                             shift_scale_K=s.shift_scale_K, increment=s.increment)
        net = TransferNet(cfg)
        self.featurizer = Featurizer(self.sc, cfg)
        return net, cfg.to_dict()

    def prepare(self, net, fresh: bool):
        self.gen = torch.Generator().manual_seed(self.s.seed + 7)
        self.relaxed = RelaxedNodalization(self.physics, increment=net.cfg.increment,
                                           n_groups=self.s.n_groups)
        self.featurizer = Featurizer(self.sc, net.cfg)
        self.f_train = self.featurizer(self.train.T0, self.train.Q)
        if fresh:
            net.set_normalization(self.f_train)
        self.f_train_t = torch.from_numpy(self.f_train)

    def step_loss(self, net, idx):
        tr = self.train
        nodes, shift = net(self.f_train_t[idx])
        nodes = nodes.to(torch.float64)
        solve_at = nodes
        if self.s.explore_nodes > 0:          # smooths the landscape over +- explore_nodes
            noise = (torch.rand(nodes.shape, generator=self.gen, dtype=torch.float64) * 2 - 1)
            solve_at = torch.clamp(nodes + self.s.explore_nodes * noise,
                                   float(self.sc.node_limits.min), float(self.sc.node_limits.max))
        pred = self.relaxed(solve_at, tr.T0[idx], tr.Q[idx], shift)
        target = torch.from_numpy(tr.T[idx])
        lm = self.loss.matching(pred / self.scale, target / self.scale)
        lc = self.loss.cost(nodes)
        return lm + lc, {'L_m': float(lm.detach()), 'L_c': float(lc.detach()),
                         'nodes': float(np.median(self._totals(nodes.detach())))}

    def finalize(self, net) -> dict:
        """Return the nodalizations the best network picks on the training split (for warm-up)."""
        nods, counts = chosen_nodalizations(net, self.f_train)
        return {'nodalizations': nods, 'nodalization_counts': counts}

    def _totals(self, nodes):
        is2 = self.loss.is_2d.numpy()
        n = nodes.numpy()
        return np.where(is2, n * n, n).sum(axis=1)

    @torch.no_grad()
    def validate(self, net, val: Split):
        feats = torch.from_numpy(self.featurizer(val.T0, val.Q))
        nodes, shift = net(feats)
        pred, nod = self.relaxed.rounded(nodes, val.T0, val.Q, shift)
        lm = self.loss.matching(torch.from_numpy(pred) / self.scale,
                                torch.from_numpy(val.T) / self.scale)
        lc = self.loss.cost(torch.from_numpy(nod.astype(float)))
        totals = [self.sc.node_total(r) for r in nod]
        return float(lm + lc), {'val_L_m': float(lm), 'val_L_c': float(lc),
                                'val_mae_K': float(np.mean(np.abs(pred - val.T))),
                                'val_nodes': float(np.median(totals))}


class _AnnTask(_Task):
    def build(self):
        cfg = AnnConfig(n_dense=self.sc.n_dense, hidden=tuple(self.s.ann_hidden),
                        horizon_s=float(self.sc.solver.horizon), residual=self.s.ann_residual)
        return AnnNet(cfg), cfg.to_dict()

    def prepare(self, net, fresh: bool):
        tr = self.train
        if fresh:
            net.set_normalization(tr.T0, tr.Q, tr.T)
        self.T0_t = torch.from_numpy(tr.T0)
        self.Q_t = torch.from_numpy(tr.Q)
        self.T_t = torch.from_numpy(tr.T)

    def step_loss(self, net, idx):
        pred = net(self.T0_t[idx], self.Q_t[idx])
        lm = self.loss.matching(pred / self.scale, self.T_t[idx] / self.scale)
        return lm, {'L_m': float(lm.detach())}

    @torch.no_grad()
    def validate(self, net, val: Split):
        pred = net(torch.from_numpy(val.T0), torch.from_numpy(val.Q))
        lm = self.loss.matching(pred / self.scale, torch.from_numpy(val.T) / self.scale)
        return float(lm), {'val_L_m': float(lm),
                           'val_mae_K': float(torch.mean(torch.abs(pred - torch.from_numpy(
                               val.T))))}


def train_model(ds: Dataset, physics: PhysicsSolver, settings: TrainSettings, out,
                resume: bool = False, progress: bool = True, on_step=None) -> TrainResult:
    """
    Train ``settings.model`` on ``ds`` (one source) and write the best checkpoint to ``out``.

    ``on_step(step)`` is called after every optimizer step (tests use it to interrupt).
    """
    sc = physics.sc
    out = pathlib.Path(out)
    if ds.meta.get('spacecraft_sha256') not in (None, sc.sha256):
        raise ValueError(f'dataset was made for spacecraft sha256 '
                         f'{str(ds.meta["spacecraft_sha256"])[:12]}, not {sc.sha256[:12]} '
                         f'({sc.name}); regenerate it or pass the matching --spacecraft')
    if ds.T0.shape[1] != sc.n_dense:
        raise ValueError(f'dataset has {ds.T0.shape[1]} dense nodes, the spacecraft {sc.n_dense}')
    ckpt = None
    if resume:
        if not out.exists():
            raise CheckpointError(f'checkpoint {out}: not found (nothing to resume)')
        ckpt = read_checkpoint(out)
        check_checkpoint(ckpt, out, sc, settings.model)
        stored = TrainSettings.from_dict(ckpt.get('train', {}))
        settings = dataclasses.replace(stored, epochs=max(settings.epochs, stored.epochs)
                                       if settings.epochs else stored.epochs)
    sub = ds.by_source(settings.source)
    if len(sub) == 0:
        raise ValueError(f'dataset has no samples of source {settings.source!r} '
                         f'(sources: {", ".join(sorted(set(ds.source.tolist())))})')
    train, val = train_val_split(sub, settings)
    scale = temperature_scale(settings, train) if ckpt is None else \
        float(ckpt['train_state']['temperature_scale'])

    torch.manual_seed(settings.seed)
    task_cls = _AnnTask if settings.model == 'ann' else _PimlTask
    task = task_cls(settings, physics, train, scale)
    if ckpt is None:
        net, cfg_dict = task.build()
    else:
        net = build_network(ckpt, out, sc)
        cfg_dict = ckpt['config']
    net.train()
    task.prepare(net, fresh=ckpt is None)

    bs = max(1, min(settings.batch_size, len(train)))
    steps_per_epoch = max(1, len(train) // bs)
    total_steps = steps_per_epoch * settings.epochs
    opt = torch.optim.AdamW(net.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lr_lambda(total_steps, settings.warmup_steps, settings.lr_min_fraction))
    start_epoch, step, best = 0, 0, float('inf')
    history = []
    if ckpt is not None:
        opt.load_state_dict(ckpt['optimizer_state'])
        sched.load_state_dict(ckpt['scheduler_state'])
        start_epoch = int(ckpt['epoch']) + 1
        step = int(ckpt['step'])
        best = float(ckpt['best_val_loss'])
        history = list(ckpt.get('history', []))

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total_steps, initial=min(step, total_steps), unit='step',
                   desc=f'train {settings.model}', file=sys.stderr, dynamic_ncols=True)
    t_start = time.perf_counter()
    epochs_run = 0
    for epoch in range(start_epoch, settings.epochs):
        gen = torch.Generator().manual_seed(settings.seed * 100003 + epoch)
        order = torch.randperm(len(train), generator=gen).numpy()
        net.train()
        stats = {}
        for b in range(steps_per_epoch):
            idx = np.sort(order[b * bs:(b + 1) * bs])
            loss, stats = task.step_loss(net, idx)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), settings.grad_clip)
            opt.step()
            sched.step()
            step += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix({k: f'{v:.3g}' for k, v in stats.items()}, refresh=False)
            if on_step is not None:
                on_step(step)
        epochs_run += 1
        if (epoch + 1) % settings.val_every == 0 or epoch + 1 == settings.epochs:
            net.eval()
            val_loss, vstats = task.validate(net, val)
            history.append({'epoch': epoch, 'step': step, 'val_loss': val_loss, **vstats,
                            **{k: float(v) for k, v in stats.items()}})
            if bar is not None:
                bar.set_postfix({'val': f'{val_loss:.4g}',
                                 **{k: f'{v:.3g}' for k, v in vstats.items()}})
            if val_loss < best:
                best = val_loss
                save_checkpoint(out, {
                    'model': settings.model, 'config': cfg_dict,
                    'model_state': net.state_dict(), 'optimizer_state': opt.state_dict(),
                    'scheduler_state': sched.state_dict(), 'step': step, 'epoch': epoch,
                    'best_val_loss': best, 'spacecraft_sha256': sc.sha256,
                    'spacecraft_name': sc.name, 'source': settings.source,
                    'train': settings.to_dict(), 'history': history,
                    'train_state': {'temperature_scale': scale, 'n_train': len(train),
                                    'n_val': len(val)},
                    'dataset': {k: ds.meta.get(k) for k in DATASET_META if k in ds.meta}})
    if bar is not None:
        bar.close()
    if not out.exists():
        raise RuntimeError(f'training produced no checkpoint at {out} (validation loss '
                           'never finite)')
    # Entries derived from the best weights (also added when resuming a finished run).
    best_ckpt = read_checkpoint(out)
    extra = task.finalize(build_network(best_ckpt, out, sc))
    if settings.model in PIML_MODELS:
        extra['novelty'] = training_novelty(sub, sc).to_dict()
        extra['floor_refinement'] = training_floor_refinement(sub, sc).to_dict()
    if any(best_ckpt.get(k) != v for k, v in extra.items()):
        save_checkpoint(out, {**best_ckpt, **extra})
    return TrainResult(out, best, epochs_run, step, time.perf_counter() - t_start, history)


def training_novelty(ds: Dataset, sc) -> NoveltyScore:
    """
    Return the novelty score (the physics floor's) fitted on the training split of ``ds``.

    ``ds``: one source's samples; the training split is its even orbits (validation
    samples included, the odd held-out orbits not).
    """
    tr = ds.split('train')
    if len(tr) < 2:
        raise ValueError(f'novelty score: the training split has {len(tr)} samples (at least '
                         '2 needed)')
    return NoveltyScore.fit(sc, tr.T0, tr.Q)


def training_floor_refinement(ds: Dataset, sc) -> FloorRefinement:
    """Return the physics floor's refinement fitted on the training split of ``ds``."""
    tr = ds.split('train')
    return FloorRefinement.fit(sc, floor_nodalization(sc, None, DEFAULT_FLOOR), tr.Q)


def fit_novelty(path, ds: Dataset, sc, keep_score: bool = False) -> NoveltyScore:
    """
    Add the physics floor's data to the PIML checkpoint ``path`` without retraining.

    The novelty score and the floor refinement are fitted on the training split of the
    checkpoint's own ``source`` in ``ds`` (atomic write). ``keep_score``: the checkpoint's
    novelty score stays as it is (only the refinement is added); returns the score stored.
    """
    ckpt = read_checkpoint(path)
    check_checkpoint(ckpt, path, sc)
    source = ckpt.get('source')
    sub = ds.by_source(source)
    if len(sub) == 0:
        raise ValueError(f'checkpoint {path}: trained on source {source!r}, which the dataset '
                         f'does not hold (sources: {", ".join(sorted(set(ds.source.tolist())))})')
    refinement = training_floor_refinement(sub, sc)
    if keep_score and ckpt.get('novelty') is not None:
        add_novelty(path, sc, None, refinement)
        return NoveltyScore.from_dict(ckpt['novelty'], sc)
    novelty = training_novelty(sub, sc)
    add_novelty(path, sc, novelty, refinement)
    return novelty
