"""Learned models behind the :class:`models.ThermalModel` interface, and their checkpoints.

* :class:`PimlModel` -- ``piml-a`` / ``piml-as``: the transfer network
  (:mod:`transfer_net`) picks a nodalization (and, for PIML-AS, per-surface
  shifts) from the state and loads; the embedded FD solver runs at the
  **rounded** integer counts in the padded layout (one compiled function per
  padding bucket), and the shift is added per surface.
* :class:`AnnModel` -- ``ann``: the data-driven network of :mod:`ann`.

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
answering a request. A truncated or unreadable file, one made for another spacecraft, or
one whose shapes do not fit is refused with a one-line :class:`CheckpointError`.
"""
from __future__ import annotations

import pathlib

import numpy as np
import torch

from .ann import AnnConfig, AnnNet
from .io_utils import atomic_path
from .models import ThermalModel
from .nodalization_gradient import BatchSolver, round_nodes, solve_one
from .paths import shipped
from .physics import PhysicsSolver
from .transfer_net import Featurizer, TransferConfig, TransferNet

CHECKPOINT_FORMAT = 'thermal_piml_ros.checkpoint'
CHECKPOINT_VERSION = 1
DEFAULT_FILES = {'piml-a': 'piml_a.pt', 'piml-as': 'piml_as.pt', 'ann': 'ann_python.pt'}
ANN_FILES = {'python': 'ann_python.pt', 'td': 'ann_td.pt'}
SOURCE_FILES = {('ann', 'python'): 'ann_python.pt', ('ann', 'td'): 'ann_td.pt',
                ('piml-a', 'td'): 'piml_a_td.pt', ('piml-as', 'python'): 'piml_as_python.pt'}
LEARNED = ('piml-a', 'piml-as', 'ann')
REQUIRED_KEYS = ('format', 'version', 'model', 'config', 'model_state', 'spacecraft_sha256')
WARM_NODALIZATIONS = 256    # networks built by PimlModel.warm_up (most frequent first)


class CheckpointError(ValueError):
    """A checkpoint cannot be used (missing, truncated, other spacecraft, wrong shapes)."""


def default_checkpoint(name: str, source: str | None = None, models_dir=None) -> pathlib.Path:
    """Shipped checkpoint of ``name`` (in ``models_dir`` if given); with ``source`` the one
    trained on that data source where it exists (``ann``: ann_python.pt / ann_td.pt;
    ``piml-a`` on td: piml_a_td.pt)."""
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


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:200] if text else type(exc).__name__


def read_checkpoint(path) -> dict:
    """The checkpoint dict at ``path``, checked for readability and required keys."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint {path}: not found')
    try:
        ckpt = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:   # truncated zip, pickle refusals, random bytes ...
        raise CheckpointError(f'checkpoint {path}: unreadable or truncated '
                              f'({type(exc).__name__}: {_one_line(exc)})') from None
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
        if kind in ('piml-a', 'piml-as'):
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
        raise CheckpointError(f'checkpoint {path}: bad config ({_one_line(exc)})') from None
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
    """The checkpoint's ``nodalizations`` (tuples, checked against ``sc``; [] when absent)."""
    try:
        return [sc.check_nodalization(row) for row in ckpt.get('nodalizations', [])]
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f'checkpoint {path}: bad nodalizations ({_one_line(exc)})') \
            from None


@torch.no_grad()
def chosen_nodalizations(net: TransferNet, features: np.ndarray) -> tuple:
    """(distinct nodalizations as lists, their counts), most frequent first, that ``net``
    chooses (rounded) for the rows of ``features`` (raw featurizer output)."""
    nodes, _ = net.eval()(torch.from_numpy(np.asarray(features, np.float64)))
    rows, counts = np.unique(round_nodes(nodes, net.cfg.n_min, net.cfg.n_max), axis=0,
                             return_counts=True)
    order = np.lexsort((np.arange(len(counts)), -counts))    # stable: by count, then by value
    return [[int(n) for n in rows[i]] for i in order], [int(counts[i]) for i in order]


def single_threaded_torch() -> None:
    """Per-sample inference is latency-bound: one torch thread (more only contend with the
    JAX solver's threads on a loaded machine; measured 0.08 ms vs 30 ms per forward pass)."""
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


class PimlModel(ThermalModel):
    """PIML-A / PIML-AS: transfer network -> integer nodalization (+ shift) -> FD solve."""

    def __init__(self, physics: PhysicsSolver, net: TransferNet, name: str, checkpoint=None,
                 nodalizations=()):
        super().__init__(physics)
        single_threaded_torch()
        self.name = name
        self.nodalizations = [tuple(n) for n in nodalizations]
        self.net = net.eval()
        self.cfg = net.cfg
        self.checkpoint = checkpoint
        self.featurizer = Featurizer(self.sc, self.cfg)
        off = self.sc.offsets(self.sc.dense_nodalization)
        self.surface_of = np.repeat(np.arange(len(self.sc.surfaces)), np.diff(off))
        self.last_nodes = None
        self._batch = {}

    def choose(self, T0, Q):
        """(nodalizations (B, S) int, shifts (B, S) K or None) for dense T0, Q (B, N)."""
        feats = torch.from_numpy(self.featurizer(T0, Q))
        with torch.inference_mode():
            nodes, shift = self.net(feats)
        nod = round_nodes(nodes, self.cfg.n_min, self.cfg.n_max)
        return nod, (None if shift is None else shift.numpy().astype(float))

    def predict_batch(self, T0, Q, horizon_s=None):
        T0 = self.physics.check_dense('initial temperatures', T0, kelvin=True)
        Q = self.physics.check_dense('loads', Q, kelvin=False)
        T0, Q = np.atleast_2d(T0), np.atleast_2d(Q)
        nod, shift = self.choose(T0, Q)
        nods = [tuple(int(n) for n in row) for row in nod]
        steps = self.physics.n_steps(horizon_s)
        if len(nods) == 1:
            out = solve_one(self.physics, nods[0], T0[0], Q[0], steps, self.cfg.increment)[None]
        else:
            if steps not in self._batch:
                self._batch[steps] = BatchSolver(self.physics, steps * self.sc.solver.dt,
                                                 self.cfg.increment)
            out = self._batch[steps].solve(T0, Q, nods)
        if shift is not None:
            out = out + shift[:, self.surface_of]
        self.last_nodes = int(self.sc.node_total(nods[-1]))
        return out, nods

    def warm_up(self) -> None:
        """One prediction, then the networks of the checkpoint's most frequent nodalizations."""
        super().warm_up()
        for nod in self.nodalizations[:WARM_NODALIZATIONS]:
            self.physics.padded_network(nod)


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
        self.predict(np.full(N, 290.0), np.zeros(N), self.horizon_s)


def model_from_checkpoint(name: str, physics: PhysicsSolver, path):
    ckpt, net = load_checkpoint(path, physics.sc, name)
    if name == 'ann':
        return AnnModel(physics, net, checkpoint=str(path))
    return PimlModel(physics, net, name, checkpoint=str(path),
                     nodalizations=checkpoint_nodalizations(ckpt, path, physics.sc))


def load_learned_model(name: str, physics: PhysicsSolver, checkpoint=None):
    """Entry point of :func:`models.create_model` for ``piml-a``, ``piml-as`` and ``ann``."""
    if name not in DEFAULT_FILES:
        raise ValueError(f'{name!r} is not a learned model')
    path = default_checkpoint(name) if checkpoint is None else pathlib.Path(checkpoint)
    return model_from_checkpoint(name, physics, path)


__all__ = ['CheckpointError', 'PimlModel', 'AnnModel', 'load_learned_model', 'load_checkpoint',
           'read_checkpoint', 'save_checkpoint', 'default_checkpoint', 'DEFAULT_FILES',
           'ANN_FILES', 'chosen_nodalizations', 'checkpoint_nodalizations',
           'WARM_NODALIZATIONS']
