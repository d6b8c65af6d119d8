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
The model registry: :func:`create_model` builds any model of :mod:`.names`.

Every model maps (dense initial temperatures, dense loads, horizon) to dense
temperatures after the horizon (SPEC sections 4, 10):

* ``hf`` -- the embedded FD solver at the dense nodalization (10-node: 830 nodes);
* ``lf`` -- the same solver at 3 nodes on every surface (81 nodes);
* ``persistence`` -- prediction = initial temperatures (the floor every model must beat);
* ``piml-a`` / ``piml-as`` / ``ann`` -- learned models (:mod:`.piml`, :mod:`.ann`),
  loaded from checkpoints.

The core imports no ROS: the node and the CLI both call :func:`create_model`.
"""
from __future__ import annotations

import pathlib

from thermal_piml_ros.models.ann import AnnModel
from thermal_piml_ros.models.checkpoints import (checkpoint_floor_refinement,
                                                 checkpoint_nodalizations, checkpoint_novelty,
                                                 default_checkpoint, DEFAULT_FILES,
                                                 load_checkpoint)
from thermal_piml_ros.models.names import MODEL_NAMES
from thermal_piml_ros.models.physical import (FixedNodalizationModel, LF_NODES, parse_nodes,
                                              PersistenceModel)
from thermal_piml_ros.models.piml import PimlModel
from thermal_piml_ros.physics.embedded_model import PhysicsSolver


def model_from_checkpoint(name: str, physics: PhysicsSolver, path):
    ckpt, net = load_checkpoint(path, physics.sc, name)
    if name == 'ann':
        return AnnModel(physics, net, checkpoint=str(path))
    return PimlModel(physics, net, name, checkpoint=str(path),
                     nodalizations=checkpoint_nodalizations(ckpt, path, physics.sc),
                     novelty=checkpoint_novelty(ckpt, path, physics.sc),
                     refinement=checkpoint_floor_refinement(ckpt, path, physics.sc))


def load_learned_model(name: str, physics: PhysicsSolver, checkpoint=None):
    """Entry point of :func:`models.create_model` for ``piml-a``, ``piml-as`` and ``ann``."""
    if name not in DEFAULT_FILES:
        raise ValueError(f'{name!r} is not a learned model')
    path = default_checkpoint(name) if checkpoint is None else pathlib.Path(checkpoint)
    return model_from_checkpoint(name, physics, path)


def create_model(name: str, physics: PhysicsSolver, checkpoint=None, nodes: str | None = None):
    """Build the model called ``name`` (one of :data:`MODEL_NAMES`)."""
    sc = physics.sc
    if name not in MODEL_NAMES:
        raise ValueError(f'unknown model {name!r} (choose from {", ".join(MODEL_NAMES)})')
    if nodes is not None and name not in ('hf', 'lf'):
        raise ValueError('--nodes applies to the physics models hf and lf only')
    if name == 'hf':
        base = sc.dense_nodalization
        nod = base if nodes is None else parse_nodes(sc, nodes, base)
        return FixedNodalizationModel(physics, nod, 'hf')
    if name == 'lf':
        base = sc.uniform_nodalization(min(max(LF_NODES, sc.node_limits.min),
                                           sc.node_limits.max))
        nod = base if nodes is None else parse_nodes(sc, nodes, base)
        return FixedNodalizationModel(physics, nod, 'lf')
    if name == 'persistence':
        return PersistenceModel(physics)
    return load_learned_model(name, physics, checkpoint)
