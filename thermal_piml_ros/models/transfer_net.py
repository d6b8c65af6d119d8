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
The transfer network: thermal loads (and state) in, nodalization (and shifts) out.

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
   :mod:`~.physics.resampling`; for loads ``L_n`` is the area-overlap average). On the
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

from dataclasses import asdict, dataclass
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics.resampling import linear_1d, overlap_1d, spline_1d
import torch
from torch import nn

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
    increment: bool = True              # solver output form (physics.embedded_model.dense_output)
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


def round_trips(nd: int, candidates) -> tuple:
    """
    (temperature, load) 1D round trips ``U_n L_n`` on ``nd`` dense nodes, (K, nd, nd) each.

    Temperatures: bilinear down-sampling then cubic-spline up-sampling; loads: coarse cell
    average (area overlap) then the same up-sampling. On a 2D surface the round trip is
    the Kronecker product of two 1D ones, i.e. ``X -> R X R^T`` on the (nd, nd) node grid.
    """
    temp, load = [], []
    for n in candidates:
        s1 = spline_1d(n, nd)                      # (nd, n)
        temp.append(s1 @ linear_1d(n, nd))
        ov = overlap_1d(n, nd)
        load.append(s1 @ (ov / ov.sum(axis=1, keepdims=True)))
    return np.stack(temp), np.stack(load)


def _surface_stats(blocks):
    """(2, B, S_k, tau) [T0, Q] blocks -> (B, S_k, 4): total Q, mean T0, std T0, std Q."""
    return jnp.stack([blocks[1].sum(-1), blocks[0].mean(-1), blocks[0].std(-1),
                      blocks[1].std(-1)], axis=-1)


class Featurizer:
    """
    Dense (T0, Q) -> the transfer network's raw input vector (numpy, float64).

    One jitted JAX function per batch size (runs on the calling thread, see
    :mod:`~.physics.explicit_solver`): at inference the whole featurization is one dispatch. The 2D
    residuals use the Kronecker structure (two (nd, nd) products per candidate
    instead of one (nd^2, nd^2) one).
    """

    def __init__(self, sc: Spacecraft, cfg: TransferConfig):
        self.cfg = cfg
        self.slices = sc.dense_slices()
        self.is_2d = np.array([s.is_2d for s in sc.surfaces])
        cand = list(range(cfg.n_min, min(cfg.n_max, cfg.dense_nodes - 1) + 1))
        self.candidates = cand
        nd = cfg.dense_nodes
        off = sc.dense_offsets

        def rows(mask):
            return np.stack([np.arange(off[s], off[s + 1]) for s in np.flatnonzero(mask)]) \
                if mask.any() else None
        self.idx2 = rows(self.is_2d)
        self.idx1 = rows(~self.is_2d)
        self.order = np.concatenate([np.flatnonzero(self.is_2d), np.flatnonzero(~self.is_2d)])
        self.inverse = np.argsort(self.order)
        S = len(sc.surfaces)
        self.n_features = (cfg.n_dense if cfg.dense_loads else 0) + 4 * S + 2 * S * len(cand)
        trips = np.stack(round_trips(nd, cand)) if cand else None      # (2, K, nd, nd)
        self.body = functools.partial(_features, idx2=self.idx2, idx1=self.idx1, trips=trips,
                                      nd=nd, inverse=self.inverse, dense_loads=cfg.dense_loads)
        self._features = jax.jit(self.body)

    def __call__(self, T0, Q) -> np.ndarray:
        """T0, Q: (B, N_d) K and W. Returns (B, n_features) float64."""
        T0 = np.atleast_2d(np.asarray(T0, np.float64))
        Q = np.atleast_2d(np.asarray(Q, np.float64))
        return np.array(self._features(T0, Q))          # a writable copy (torch.from_numpy)


def _features(T0, Q, *, idx2, idx1, trips, nd, inverse, dense_loads):
    """JAX body of :class:`Featurizer` (the layout of the module docstring)."""
    B = T0.shape[0]
    x = jnp.stack([T0, Q])                                          # (2, B, N)
    stats, rms = [], []
    for idx, two_d in ((idx2, True), (idx1, False)):
        if idx is None:
            continue
        blocks = x[:, :, idx]                                       # (2, B, S_k, tau)
        stats.append(_surface_stats(blocks))
        if trips is None:
            continue
        if two_d:
            X = blocks.reshape(blocks.shape[:3] + (nd, nd))
            fine = X[:, :, :, None] - jnp.einsum('fkia,fnsab,fkjb->fnskij', trips, X, trips)
            r = fine.reshape(fine.shape[:4] + (nd * nd,))
        else:
            r = blocks[:, :, :, None] - jnp.einsum('fkia,fnsa->fnski', trips, blocks)
        rms.append(jnp.sqrt(jnp.mean(r * r, axis=-1)))              # (2, B, S_k, K)
    feats = [Q] if dense_loads else []
    feats.append(jnp.concatenate(stats, axis=1)[:, inverse].reshape(B, -1))
    if rms:
        res = jnp.concatenate(rms, axis=2)[:, :, inverse]           # (2, B, S, K)
        feats += [jnp.log10(res[0] + LOG_FLOOR).reshape(B, -1),
                  jnp.log10(res[1] + LOG_FLOOR).reshape(B, -1)]
    return jnp.concatenate(feats, axis=1)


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


class TransferInference:
    """
    The inference path of a node-count-only network (PIML-A) in one XLA call.

    The :class:`Featurizer` body, a JAX copy of the network's float32 weights and the
    rounding of :func:`~thermal_piml_ros.models.piml.round_nodes`.

    Returns ``(counts (B, S) int, sure (B,) bool)``. The continuous counts equal the torch
    forward pass up to float32 reassociation (measured below 1e-5 nodes;
    ``test/unit/test_fast_paths.py``), so a row is ``sure`` only where every count lies at
    least ``margin`` from a half-integer; the caller asks the torch network for the other
    rows (:meth:`PimlModel.choose <thermal_piml_ros.models.piml.PimlModel.choose>`). The
    weights are copied again whenever one of them changed in place (torch's version
    counters), e.g. during training.
    """

    def __init__(self, featurizer: Featurizer, net: TransferNet, margin: float):
        if net.cfg.shift:
            raise ValueError('TransferInference serves node-count-only (PIML-A) networks')
        cfg = net.cfg
        nodes = functools.partial(_infer_nodes, body=featurizer.body, n_min=cfg.n_min,
                                  span=cfg.n_max - cfg.n_min, n_surfaces=cfg.n_surfaces)
        self._nodes = jax.jit(nodes)
        self._fn = jax.jit(functools.partial(_infer_counts, nodes=nodes, n_min=cfg.n_min,
                                             n_max=cfg.n_max, margin=margin))
        self._linear = [m for m in net.body if isinstance(m, nn.Linear)] + [net.head]
        self._tensors = [net.feat_mean, net.feat_std] + [t for m in self._linear
                                                         for t in (m.weight, m.bias)]
        self._version = None
        self._params = None

    def params(self):
        version = tuple(t._version for t in self._tensors)
        if version != self._version:
            mean, std = self._tensors[:2]
            with torch.no_grad():
                self._params = jax.device_put({
                    'mean': mean.numpy().copy(), 'std': std.numpy().copy(),
                    'layers': [(m.weight.numpy().T.copy(), m.bias.numpy().copy())
                               for m in self._linear]})
            self._version = version
        return self._params

    def __call__(self, T0, Q):
        """T0, Q: (B, N_d) K and W (float64). Returns (counts (B, S) int64, sure (B,) bool)."""
        counts, sure = self._fn(self.params(), np.asarray(T0, np.float64),
                                np.asarray(Q, np.float64))
        return np.asarray(counts).astype(np.int64), np.asarray(sure)

    def nodes(self, T0, Q) -> np.ndarray:
        """Return the continuous counts (B, S) float32 before rounding."""
        return np.asarray(self._nodes(self.params(), np.asarray(T0, np.float64),
                                      np.asarray(Q, np.float64)))


def _infer_nodes(params, T0, Q, *, body, n_min, span, n_surfaces):
    """:meth:`TransferNet.forward`'s node counts in float32 (JAX)."""
    x = (body(T0, Q).astype(params['mean'].dtype) - params['mean']) / params['std']
    *hidden, (w_head, b_head) = params['layers']
    for w, b in hidden:
        x = jax.nn.silu(x @ w + b)
    z = x @ w_head + b_head
    return n_min + span * jax.nn.sigmoid(z[:, :n_surfaces])


def _infer_counts(params, T0, Q, *, nodes, n_min, n_max, margin):
    """
    Return the JAX body of :class:`TransferInference`.

    It gives ``nodes`` (a bound :func:`_infer_nodes`), rounded half up and clipped, and
    whether every count is ``margin`` from a half-integer.
    """
    nodes = nodes(params, T0, Q)
    sure = jnp.all(jnp.abs(nodes - jnp.floor(nodes) - 0.5) >= margin, axis=1)
    return jnp.clip(jnp.floor(nodes + 0.5), n_min, n_max).astype(jnp.int32), sure


def n_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
