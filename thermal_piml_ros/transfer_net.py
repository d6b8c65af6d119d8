"""The transfer network: thermal loads (and state) in, nodalization (and shifts) out.

PIML-A ("adapt") outputs one continuous node count per surface; PIML-AS ("adapt
and shift") also outputs one temperature shift per surface, K, added to every
dense node of that surface after the solve (it absorbs a systematic offset
between the embedded solver and the solver that made the data).

Inputs (:class:`Featurizer`, all computed from the dense arrays of one sample;
every feature is standardized with the training set's mean / std, stored in
the network as buffers so a checkpoint is self-contained):

1. the dense loads ``Q`` (N_d values, W), as in the paper;
2. per surface: total absorbed power, mean and spatial standard deviation of
   the initial temperatures, spatial standard deviation of the loads
   (4 x S values);
3. per surface and per candidate count ``n`` (``min .. max-1``; ``max`` is the
   dense mesh, which loses nothing): how much of the initial temperature field
   and of the load pattern a coarse ``n``-node mesh cannot represent --
   ``log10`` of the RMS of ``x - U_n L_n x`` on that surface (``L_n`` the
   bilinear down-sampler, ``U_n`` the cubic-spline up-sampler of
   :mod:`resampling`; for loads ``L_n`` is the area-overlap average). On the
   50 s horizon the error of a coarse model is dominated by exactly this
   representation error, so these 2 x S x (max - min) values tell the net which
   surfaces need nodes for the given state and loads (2 x 11 x 8 = 176 values).

Outputs: ``nodes = min + (max - min) * sigmoid(z)`` (continuous, in [min, max];
rounded to integers at inference) and, for PIML-AS,
``shift = shift_max_K * tanh(shift_scale_K * z' / shift_max_K)``: linear for the small
offsets it learns, bounded for inputs far outside the training data.
The output layer starts at ``nodes = init_nodes`` everywhere and zero shift.

The default size is 3 hidden layers x 192 (SiLU); the paper used 5 x 1200 on a
much larger input -- this one keeps a checkpoint (weights + Adam state) < 5 MB.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from .resampling import linear_1d, overlap_1d, spline_1d
from .spacecraft import Spacecraft

LOG_FLOOR = 1e-6      # K or W: residuals below this count as "represented exactly"


@dataclass
class TransferConfig:
    """Everything needed to rebuild a transfer network (stored in the checkpoint)."""

    n_dense: int
    surface_is_2d: tuple
    dense_nodes: int = 10
    n_min: int = 2
    n_max: int = 10
    hidden: tuple = (192, 192, 192)
    shift: bool = False                 # PIML-AS
    dense_loads: bool = True
    init_nodes: float = 3.0
    shift_scale_K: float = 1.0
    shift_max_K: float = 5.0            # bound of the PIML-AS shift (soft, tanh)
    increment: bool = True              # solver output form (nodalization_gradient.dense_output)
    n_features: int = 0                 # filled in by default_config

    def to_dict(self) -> dict:
        d = asdict(self)
        d['surface_is_2d'] = [bool(b) for b in self.surface_is_2d]
        d['hidden'] = [int(h) for h in self.hidden]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> 'TransferConfig':
        d = dict(d)
        d['surface_is_2d'] = tuple(bool(b) for b in d['surface_is_2d'])
        d['hidden'] = tuple(int(h) for h in d['hidden'])
        return cls(**d)

    @property
    def n_surfaces(self) -> int:
        return len(self.surface_is_2d)

    @property
    def n_outputs(self) -> int:
        return self.n_surfaces * (2 if self.shift else 1)


def default_config(sc: Spacecraft, **overrides) -> TransferConfig:
    lim = sc.node_limits
    cfg = TransferConfig(n_dense=sc.n_dense, surface_is_2d=tuple(s.is_2d for s in sc.surfaces),
                         dense_nodes=lim.dense, n_min=lim.min, n_max=lim.max, **overrides)
    cfg.n_features = Featurizer(sc, cfg).n_features
    return cfg


@dataclass
class _Residuals:
    """Stacked (I - U_n L_n) blocks of one surface kind: (K * tau, tau) for K candidates."""

    temp: np.ndarray
    load: np.ndarray
    k: int
    tau: int

    def __post_init__(self):
        # (2, tau, K * tau): temperature and load residual operators, transposed for x @ M
        self.mats = torch.from_numpy(np.stack([self.temp.T, self.load.T]).copy())


def _residual_blocks(nd: int, candidates, two_d: bool) -> _Residuals:
    temp, load = [], []
    for n in candidates:
        s1 = spline_1d(n, nd)                      # (nd, n)
        t1 = s1 @ linear_1d(n, nd)                 # (nd, nd) temperature round trip
        ov = overlap_1d(n, nd)
        avg = ov / ov.sum(axis=1, keepdims=True)   # coarse cell average of dense values
        q1 = s1 @ avg
        if two_d:
            t1, q1 = np.kron(t1, t1), np.kron(q1, q1)
        eye = np.eye(t1.shape[0])
        temp.append(eye - t1)
        load.append(eye - q1)
    tau = nd * nd if two_d else nd
    return _Residuals(np.concatenate(temp), np.concatenate(load), len(candidates), tau)


class Featurizer:
    """Dense (T0, Q) -> the transfer network's raw input vector (numpy, float64)."""

    def __init__(self, sc: Spacecraft, cfg: TransferConfig):
        self.cfg = cfg
        self.slices = sc.dense_slices()
        self.is_2d = np.array([s.is_2d for s in sc.surfaces])
        cand = list(range(cfg.n_min, min(cfg.n_max, cfg.dense_nodes - 1) + 1))
        self.candidates = cand
        nd = cfg.dense_nodes
        off = sc.offsets(sc.dense_nodalization)

        def rows(mask):
            return np.stack([np.arange(off[s], off[s + 1]) for s in np.flatnonzero(mask)]) \
                if mask.any() else None
        self.idx2 = rows(self.is_2d)
        self.idx1 = rows(~self.is_2d)
        self.res2 = _residual_blocks(nd, cand, True) if cand and self.is_2d.any() else None
        self.res1 = _residual_blocks(nd, cand, False) if cand and (~self.is_2d).any() else None
        self.order = np.concatenate([np.flatnonzero(self.is_2d), np.flatnonzero(~self.is_2d)])
        self.inverse = np.argsort(self.order)
        S = len(sc.surfaces)
        self.n_features = (cfg.n_dense if cfg.dense_loads else 0) + 4 * S + 2 * S * len(cand)

    def __call__(self, T0, Q) -> np.ndarray:
        """T0, Q: (B, N_d) K and W. Returns (B, n_features) float64.

        Computed in torch (single-threaded at inference, see :mod:`learned`): numpy's
        BLAS threads contend badly with the solver's on a busy machine.
        """
        T0 = torch.from_numpy(np.atleast_2d(np.asarray(T0, np.float64)))
        Q = torch.from_numpy(np.atleast_2d(np.asarray(Q, np.float64)))
        B = T0.shape[0]
        S = len(self.slices)
        x = torch.stack([T0, Q])                                   # (2, B, N)
        stats, res_t, res_q = [], [], []
        for idx, res in ((self.idx2, self.res2), (self.idx1, self.res1)):
            if idx is None:
                continue
            blocks = x[:, :, torch.from_numpy(idx)]                  # (2, B, S_k, tau)
            stats.append(torch.stack([blocks[1].sum(-1), blocks[0].mean(-1),
                                      blocks[0].std(-1, unbiased=False),
                                      blocks[1].std(-1, unbiased=False)], dim=-1))
            if res is not None:
                r = (blocks @ res.mats[:, None]).reshape(2, B, len(idx), res.k, res.tau)
                rms = torch.sqrt(torch.mean(r * r, dim=-1))          # (2, B, S_k, K)
                res_t.append(rms[0])
                res_q.append(rms[1])
        inv = torch.from_numpy(self.inverse)
        feats = [Q] if self.cfg.dense_loads else []
        feats.append(torch.cat(stats, dim=1)[:, inv].reshape(B, 4 * S))
        if res_t:
            for part in (res_t, res_q):
                feats.append(torch.log10(torch.cat(part, dim=1)[:, inv] + LOG_FLOOR)
                             .reshape(B, -1))
        return torch.cat(feats, dim=1).numpy()


class TransferNet(nn.Module):
    """MLP: standardized features -> (nodes (B, S) in [n_min, n_max], shift (B, S) K or None)."""

    def __init__(self, cfg: TransferConfig):
        super().__init__()
        self.cfg = cfg
        F = cfg.n_features
        self.register_buffer('feat_mean', torch.zeros(F))
        self.register_buffer('feat_std', torch.ones(F))
        layers, width = [], F
        for h in cfg.hidden:
            layers += [nn.Linear(width, h), nn.SiLU()]
            width = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(width, cfg.n_outputs)
        nn.init.normal_(self.head.weight, std=1e-3)
        with torch.no_grad():
            span = cfg.n_max - cfg.n_min
            if span > 0:
                frac = min(max((cfg.init_nodes - cfg.n_min) / span, 1e-3), 1 - 1e-3)
                bias = math.log(frac / (1 - frac))
            else:
                bias = 0.0
            self.head.bias.zero_()
            self.head.bias[:cfg.n_surfaces] = bias

    def set_normalization(self, features: np.ndarray) -> None:
        """Standardize with the mean / std of the training features (F columns)."""
        f = np.asarray(features, float)
        std = f.std(axis=0)
        with torch.no_grad():
            self.feat_mean.copy_(torch.as_tensor(f.mean(axis=0)))
            self.feat_std.copy_(torch.as_tensor(np.where(std > 1e-12, std, 1.0)))

    def forward(self, features: torch.Tensor):
        x = (features.to(self.feat_mean.dtype) - self.feat_mean) / self.feat_std
        z = self.head(self.body(x))
        S = self.cfg.n_surfaces
        nodes = self.cfg.n_min + (self.cfg.n_max - self.cfg.n_min) * torch.sigmoid(z[:, :S])
        shift = None
        if self.cfg.shift:
            bound = self.cfg.shift_max_K
            shift = bound * torch.tanh(self.cfg.shift_scale_K * z[:, S:] / bound)
        return nodes, shift


def n_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


__all__ = ['TransferConfig', 'default_config', 'Featurizer', 'TransferNet', 'n_parameters']
