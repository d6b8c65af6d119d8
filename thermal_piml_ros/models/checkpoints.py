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
Checkpoints of the learned models: where they are, how they are read, checked and rebuilt.

The models themselves are :class:`~.piml.PimlModel` (``piml-a`` / ``piml-as``) and
:class:`~.ann.AnnModel` (``ann``); :func:`~.registry.load_learned_model` builds one
from its checkpoint.

Shipped checkpoints (``models/`` in the source tree or the installed share):

==============  ============================  =======================================
model           file                          trained on
==============  ============================  =======================================
``piml-a``      ``models/piml_a.pt``          python-sim data (HF rosbag recordings)
``piml-as``     ``models/piml_as.pt``         the synthetic TD-format dataset
``ann``         ``models/ann_python.pt``      python-sim data (the default ``ann``)
ann (td)        ``models/ann_td.pt``          the synthetic TD-format dataset
piml-a (td)     ``models/piml_a_td.pt``       the synthetic TD-format dataset
piml-as (py)    ``models/piml_as_python.pt``  python-sim data
==============  ============================  =======================================

The last three exist so that every row of the evaluation report is a model trained
on that row's data source (:func:`default_checkpoint` with ``source``).

A checkpoint is a plain dict (loaded with ``torch.load(weights_only=True)``,
never unpickling arbitrary objects): ``format``, ``version``, ``model``,
``config`` (to rebuild the network), ``model_state``, ``optimizer_state``,
``scheduler_state``, ``step``, ``epoch``, ``best_val_loss``,
``spacecraft_sha256``, ``spacecraft_name``, ``source``, ``train`` (the training
settings) and, for PIML, ``nodalizations``: the distinct integer nodalizations the
network chooses on its training split, most frequent first (with
``nodalization_counts``). :meth:`PimlModel.warm_up` builds the networks of the
first :data:`WARM_NODALIZATIONS` of them, so that a node does not assemble an
operator (about 10 ms, several times that on a loaded machine) in the middle of
answering a request. PIML checkpoints also carry ``novelty``: the
:class:`~.novelty.NoveltyScore` fitted on the training split (the physics floor of
:class:`~.piml.PimlModel`); :func:`add_novelty` adds it to an existing checkpoint
(``thermal-piml evaluate --fit-novelty``), and ``floor_refinement``: the
:class:`~.floor_refinement.FloorRefinement` fitted on the same split (which surfaces the
floor solves at the dense count). A checkpoint without a novelty score still loads and its
model has no floor (said once in the log); one without a refinement has an unrefined
floor. A truncated or unreadable file, one made for another spacecraft, or one whose
shapes do not fit is refused with a one-line :class:`CheckpointError`.
"""
from __future__ import annotations

import logging
import pathlib

from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.models.ann import AnnConfig, AnnNet
from thermal_piml_ros.models.floor_refinement import FloorRefinement
from thermal_piml_ros.models.names import PIML_MODELS
from thermal_piml_ros.models.novelty import NoveltyScore
from thermal_piml_ros.models.transfer_net import TransferConfig, TransferNet
import torch

CHECKPOINT_FORMAT = 'thermal_piml_ros.checkpoint'
CHECKPOINT_VERSION = 1
DEFAULT_FILES = {'piml-a': 'piml_a.pt', 'piml-as': 'piml_as.pt', 'ann': 'ann_python.pt'}
SOURCE_FILES = {('ann', 'python'): 'ann_python.pt', ('ann', 'td'): 'ann_td.pt',
                ('piml-a', 'td'): 'piml_a_td.pt', ('piml-as', 'python'): 'piml_as_python.pt'}
log = logging.getLogger(__name__)
_SAID_NO_NOVELTY: set = set()
REQUIRED_KEYS = ('format', 'version', 'model', 'config', 'model_state', 'spacecraft_sha256')


class CheckpointError(ValueError):
    """A checkpoint cannot be used (missing, truncated, other spacecraft, wrong shapes)."""


def default_checkpoint(name: str, source: str | None = None, models_dir=None) -> pathlib.Path:
    """
    Return the shipped checkpoint of ``name`` (in ``models_dir`` if given).

    With ``source``, the one trained on that data source where it exists (``ann``:
    ann_python.pt / ann_td.pt; ``piml-a`` on td: piml_a_td.pt).
    """
    def where(fname):
        return pathlib.Path(models_dir) / fname if models_dir else shipped('models', fname)
    if source is not None and (name, source) in SOURCE_FILES:
        p = where(SOURCE_FILES[(name, source)])
        if p.exists() or name == 'ann':
            return p
    return where(DEFAULT_FILES[name])


def save_checkpoint(path, ckpt: dict) -> None:
    """Write ``ckpt`` atomically (temp file + rename): never a half-written file."""
    ckpt = dict(ckpt, format=CHECKPOINT_FORMAT, version=CHECKPOINT_VERSION)
    with atomic_path(path, suffix='.pt') as tmp:
        torch.save(ckpt, tmp)


def read_checkpoint(path) -> dict:
    """Return the checkpoint dict at ``path``, checked for readability and required keys."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint {path}: not found')
    try:
        ckpt = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:   # truncated zip, pickle refusals, random bytes ...
        raise CheckpointError(f'checkpoint {path}: unreadable or truncated '
                              f'({type(exc).__name__}: {one_line(exc)})') from None
    if not isinstance(ckpt, dict) or ckpt.get('format') != CHECKPOINT_FORMAT:
        raise CheckpointError(f'checkpoint {path}: not a thermal_piml_ros checkpoint')
    missing = [k for k in REQUIRED_KEYS if k not in ckpt]
    if missing:
        raise CheckpointError(f'checkpoint {path}: missing {", ".join(missing)}')
    if ckpt['version'] != CHECKPOINT_VERSION:
        raise CheckpointError(f'checkpoint {path}: version {ckpt["version"]} is not supported '
                              f'(expected {CHECKPOINT_VERSION})')
    return ckpt


def check_checkpoint(ckpt: dict, path, sc, name: str | None = None) -> None:
    """Refuse a checkpoint of another model kind or another spacecraft."""
    if name is not None and ckpt['model'] != name:
        raise CheckpointError(f'checkpoint {path}: holds a {ckpt["model"]} model, not {name}')
    if ckpt['spacecraft_sha256'] != sc.sha256:
        raise CheckpointError(
            f'checkpoint {path}: trained for spacecraft {ckpt.get("spacecraft_name", "?")!r} '
            f'(sha256 {str(ckpt["spacecraft_sha256"])[:12]}), not {sc.name!r} '
            f'(sha256 {sc.sha256[:12]}); retrain with thermal-piml train')


def build_network(ckpt: dict, path, sc):
    """Rebuild the torch module stored in ``ckpt`` and load its weights (shape-checked)."""
    kind = ckpt['model']
    try:
        if kind in PIML_MODELS:
            cfg = TransferConfig.from_dict(ckpt['config'])
            is_2d = tuple(s.is_2d for s in sc.surfaces)
            if cfg.n_dense != sc.n_dense or tuple(cfg.surface_is_2d) != is_2d:
                raise CheckpointError(
                    f'checkpoint {path}: wrong shapes (made for {cfg.n_dense} dense nodes on '
                    f'{len(cfg.surface_is_2d)} surfaces; the spacecraft has {sc.n_dense} on '
                    f'{len(is_2d)})')
            if cfg.shift != (kind == 'piml-as'):
                raise CheckpointError(f'checkpoint {path}: config does not match {kind}')
            net = TransferNet(cfg)
        elif kind == 'ann':
            cfg = AnnConfig.from_dict(ckpt['config'])
            if cfg.n_dense != sc.n_dense:
                raise CheckpointError(f'checkpoint {path}: wrong shapes (made for {cfg.n_dense} '
                                      f'dense nodes; the spacecraft has {sc.n_dense})')
            net = AnnNet(cfg)
        else:
            raise CheckpointError(f'checkpoint {path}: unknown model kind {kind!r}')
    except CheckpointError:
        raise
    except (TypeError, KeyError, ValueError) as exc:
        raise CheckpointError(f'checkpoint {path}: bad config ({one_line(exc)})') from None
    try:
        net.load_state_dict(ckpt['model_state'], strict=True)
    except (RuntimeError, KeyError, TypeError) as exc:
        msg = ' '.join(str(exc).split())
        raise CheckpointError(f'checkpoint {path}: wrong shapes ({msg[:160]})') from None
    net.eval()
    return net


def load_checkpoint(path, sc, name: str | None = None):
    """(checkpoint dict, rebuilt network) -- everything validated against ``sc``."""
    ckpt = read_checkpoint(path)
    check_checkpoint(ckpt, path, sc, name)
    return ckpt, build_network(ckpt, path, sc)


def checkpoint_nodalizations(ckpt: dict, path, sc) -> list:
    """Return the checkpoint's ``nodalizations`` (tuples, checked against ``sc``; [] if absent)."""
    try:
        return [sc.check_nodalization(row) for row in ckpt.get('nodalizations', [])]
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f'checkpoint {path}: bad nodalizations ({one_line(exc)})') \
            from None


def checkpoint_novelty(ckpt: dict, path, sc):
    """
    Return the checkpoint's :class:`~.novelty.NoveltyScore`, or None where it has none.

    A checkpoint without one (made before the physics floor) is said once in the log;
    one that does not fit ``sc`` is refused (:class:`CheckpointError`).
    """
    data = ckpt.get('novelty')
    if data is None:
        if str(path) not in _SAID_NO_NOVELTY:
            _SAID_NO_NOVELTY.add(str(path))
            log.warning('checkpoint %s: no novelty score (made before the physics floor); '
                        'its model has no floor (add one: thermal-piml evaluate '
                        '--fit-novelty)', path)
        return None
    try:
        return NoveltyScore.from_dict(data, sc)
    except ValueError as exc:
        raise CheckpointError(f'checkpoint {path}: {one_line(exc)}') from None


def checkpoint_floor_refinement(ckpt: dict, path, sc):
    """
    Return the checkpoint's :class:`~.floor_refinement.FloorRefinement`, or None.

    None where it has none (made before the refinement: its floor is not refined); one that
    does not fit ``sc`` is refused (:class:`CheckpointError`).
    """
    data = ckpt.get('floor_refinement')
    if data is None:
        return None
    try:
        return FloorRefinement.from_dict(data, sc)
    except ValueError as exc:
        raise CheckpointError(f'checkpoint {path}: {one_line(exc)}') from None


def add_novelty(path, sc, novelty: NoveltyScore | None,
                refinement: FloorRefinement | None = None) -> None:
    """
    Store ``novelty`` and ``refinement`` (fitted on the training split) in the checkpoint.

    Either may be None (left as it is). The checkpoint ``path`` is otherwise unchanged and
    rewritten atomically (no retraining).
    """
    ckpt = read_checkpoint(path)
    check_checkpoint(ckpt, path, sc)
    if ckpt['model'] not in PIML_MODELS:
        raise CheckpointError(f'checkpoint {path}: a {ckpt["model"]} model has no physics '
                              'floor (novelty score: piml-a, piml-as only)')
    extra = {} if novelty is None else {'novelty': novelty.to_dict()}
    if refinement is not None:
        extra['floor_refinement'] = refinement.to_dict()
    save_checkpoint(path, {**ckpt, **extra})
