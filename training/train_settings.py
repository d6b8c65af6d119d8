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
Training settings: one dataclass of every knob, and the presets.

The presets are ``default`` / ``quick`` / ``tiny`` (``thermal-piml train --preset``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from thermal_piml_ros.models.names import LEARNED_MODELS


@dataclass
class TrainSettings:
    """Everything that defines a training run (stored in the checkpoint under ``train``)."""

    model: str = 'piml-a'
    source: str = 'python'
    epochs: int = 30
    batch_size: int = 32
    lr: float = 2e-3
    lr_min_fraction: float = 0.05
    warmup_steps: int = 20
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    hidden: tuple = (192, 192, 192)
    ann_hidden: tuple = (128, 128)
    ann_residual: bool = False     # True: predict T - T0 (reference variant, see ann.py)
    init_nodes: float = 3.0
    shift_scale_K: float = 1.0
    dense_loads: bool = True
    increment: bool = True                # PIML output form (physics.embedded_model.dense_output)
    n_groups: int = 3                     # coupling groups of the gradient estimator
    explore_nodes: float = 0.0            # +- uniform noise on the counts while training
    temperature_scale_K: object = 5.0     # unit of T in L_m, K ('std': the targets' std)
    val_fraction: float = 0.15
    val_every: int = 1                    # epochs between validations
    max_train_samples: int = 0            # 0: all
    seed: int = 0

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d['hidden'] = [int(h) for h in self.hidden]
        d['ann_hidden'] = [int(h) for h in self.ann_hidden]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> 'TrainSettings':
        names = {f.name for f in dataclasses.fields(cls)}
        d = {k: v for k, v in d.items() if k in names}
        for k in ('hidden', 'ann_hidden'):
            if k in d:
                d[k] = tuple(int(h) for h in d[k])
        return cls(**d)


PRESETS = {
    # tests: seconds
    'tiny': {'epochs': 2, 'ann_epochs': 2, 'batch_size': 8, 'hidden': (16, 16),
             'ann_hidden': (16,), 'lr': 3e-3, 'warmup_steps': 1, 'max_train_samples': 24,
             'val_fraction': 0.25},
    # the quick end-to-end path (generate -> dataset -> train -> evaluate <= 10 min)
    'quick': {'epochs': 12, 'ann_epochs': 400, 'batch_size': 32, 'hidden': (128, 128, 128),
              'ann_hidden': (128, 128), 'lr': 3e-3, 'warmup_steps': 10},
    # the shipped models
    'default': {'epochs': 12, 'ann_epochs': 300, 'batch_size': 32},
}


def settings_for(model: str, preset: str = 'default', **overrides) -> TrainSettings:
    if model not in LEARNED_MODELS:
        raise ValueError(f'--model must be one of {", ".join(LEARNED_MODELS)}, got {model!r}')
    if preset not in PRESETS:
        raise ValueError(f'--preset must be one of {", ".join(PRESETS)}, got {preset!r}')
    values = dict(PRESETS[preset], model=model)
    ann_epochs = values.pop('ann_epochs', None)
    if model == 'ann' and ann_epochs:       # the ANN is cheap per step and needs many more
        values['epochs'] = ann_epochs
    values.update({k: v for k, v in overrides.items() if v is not None})
    return TrainSettings(**values)
