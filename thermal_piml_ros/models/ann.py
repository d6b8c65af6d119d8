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
The purely data-driven ANN baseline (the paper's "ANN"), in PyTorch.

Dense initial temperatures and dense loads in, dense temperatures after the
horizon out -- no physics. As in the paper the shipped ``ann`` predicts the
temperatures themselves (standardized per dense node with the training set's
mean / std). Trained that way it does not extrapolate in beta: with the first
release's 46-orbit split (the held-out beta = 90 deg orbit outside the training
betas 0..88 deg) it missed that orbit by 16 K; the default split now keeps every
held-out orbit inside the training range (docs/data.md). ``residual=True`` predicts the change
T - T0 instead; it is trained with ``--ann-residual`` and reported beside the others
as the reference row ``ann-residual`` (it is the most accurate model on the
synthetic data here, see models/report/report.md). It is trained with the
matching loss ``L_m`` of :mod:`losses` (weights 1 / 10 for 2D / 1D nodes). The
paper used 5 x 1500 hidden units; the default here is 2 x 128 (SiLU), which
keeps a checkpoint with its Adam state < 5 MB.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.cpu_threads import single_threaded_torch
from thermal_piml_ros.models.base import ThermalModel
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
import torch
from torch import nn


@dataclass
class AnnConfig:
    n_dense: int
    hidden: tuple = (128, 128)
    horizon_s: float = 50.0
    residual: bool = False        # True: predict T - T0 (the change) instead of T

    def to_dict(self) -> dict:
        d = asdict(self)
        d['hidden'] = [int(h) for h in self.hidden]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> 'AnnConfig':
        d = dict(d)
        d['hidden'] = tuple(int(h) for h in d['hidden'])
        return cls(**d)


class AnnNet(nn.Module):
    """(T0 (B, N) K, Q (B, N) W) -> T (B, N) K; standardization stored as buffers."""

    def __init__(self, cfg: AnnConfig):
        super().__init__()
        self.cfg = cfg
        N = cfg.n_dense
        for name in ('t0_mean', 'q_mean', 'out_mean'):
            self.register_buffer(name, torch.zeros(N, dtype=torch.float64))
        for name in ('t0_std', 'q_std', 'out_std'):
            self.register_buffer(name, torch.ones(N, dtype=torch.float64))
        layers, width = [], 2 * N
        for h in cfg.hidden:
            layers += [nn.Linear(width, h), nn.SiLU()]
            width = h
        layers.append(nn.Linear(width, N))
        self.mlp = nn.Sequential(*layers)

    def set_normalization(self, T0, Q, T_target) -> None:
        if self.cfg.residual:
            T_target = np.asarray(T_target) - np.asarray(T0)

        def stats(x):
            x = np.asarray(x, float)
            s = x.std(axis=0)
            return torch.as_tensor(x.mean(axis=0)), torch.as_tensor(np.where(s > 1e-9, s, 1.0))
        with torch.no_grad():
            for (m, s), x in zip((('t0_mean', 't0_std'), ('q_mean', 'q_std'),
                                  ('out_mean', 'out_std')), (T0, Q, T_target)):
                mean, std = stats(x)
                getattr(self, m).copy_(mean)
                getattr(self, s).copy_(std)

    def forward(self, T0: torch.Tensor, Q: torch.Tensor) -> torch.Tensor:
        x = torch.cat([(T0 - self.t0_mean) / self.t0_std, (Q - self.q_mean) / self.q_std], dim=1)
        z = self.mlp(x.to(self.mlp[0].weight.dtype))
        out = self.out_mean + self.out_std * z.to(torch.float64)
        return T0 + out if self.cfg.residual else out


class AnnModel(ThermalModel):
    """The data-driven ANN: dense (T0, Q) -> dense T at its trained horizon."""

    name = 'ann'

    def __init__(self, physics: PhysicsSolver, net: AnnNet, checkpoint=None):
        super().__init__(physics)
        single_threaded_torch()
        # float64 at inference: the same answer to round-off in every process (the node and
        # the CLI agree to 1e-6 K; float32 kernels may differ by a few 1e-6 K between runs).
        self.net = net.double().eval()
        self.checkpoint = checkpoint
        self.horizon_s = float(net.cfg.horizon_s)
        self.last_nodes = 0

    def predict_batch(self, T0, Q, horizon_s=None):
        T0 = np.atleast_2d(self.physics.check_dense('initial temperatures', T0, kelvin=True))
        Q = np.atleast_2d(self.physics.check_dense('loads', Q, kelvin=False))
        steps = self.physics.n_steps(horizon_s)
        if abs(steps * self.sc.solver.dt - self.horizon_s) > 1e-9 and steps != 0:
            raise ValueError(f'the ann model predicts {self.horizon_s:g} s ahead only '
                             f'(requested {steps * self.sc.solver.dt:g} s)')
        if steps == 0:
            return T0.copy(), [self.sc.dense_nodalization] * len(T0)
        with torch.inference_mode():
            out = self.net(torch.from_numpy(T0), torch.from_numpy(Q)).numpy()
        return out, [self.sc.dense_nodalization] * len(T0)

    def warm_up(self) -> None:
        """One prediction at the trained horizon (the ANN predicts no other)."""
        N = self.sc.n_dense
        self.predict(np.full(N, DEFAULT_TEMPERATURE_K), np.zeros(N), self.horizon_s)
