"""Prediction models behind one interface, and the registry of model names.

Every model maps (dense initial temperatures, dense loads, horizon) to dense
temperatures after the horizon (SPEC sections 4, 10):

* ``hf`` -- the embedded FD solver at the dense nodalization (10-node: 830 nodes);
* ``lf`` -- the same solver at 3 nodes on every surface (81 nodes);
* ``persistence`` -- prediction = initial temperatures (the floor every model must beat);
* ``piml-a`` / ``piml-as`` / ``ann`` -- learned models (:mod:`thermal_piml_ros.learned`),
  loaded from checkpoints.

The core imports no ROS: the node and the CLI both call :func:`create_model`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .physics import PhysicsSolver, surface_stats
from .spacecraft import Spacecraft, SpacecraftError

MODEL_NAMES = ('piml-a', 'piml-as', 'ann', 'hf', 'lf', 'persistence')
LEARNED_MODELS = ('piml-a', 'piml-as', 'ann')
LF_NODES = 3


@dataclass
class Prediction:
    model: str
    temperatures_K: np.ndarray          # (N_dense,)
    nodalization: tuple                 # nodes per dimension, per surface
    compute_time_s: float

    def surface_stats(self, sc: Spacecraft):
        return surface_stats(sc, self.temperatures_K)

    def as_dict(self, sc: Spacecraft) -> dict:
        return {'model': self.model, 'surface_names': sc.surface_names,
                'nodalization': [int(n) for n in self.nodalization],
                'temperatures_K': [float(t) for t in self.temperatures_K],
                'compute_time_s': float(self.compute_time_s)}


class ThermalModel:
    """Base class: subclasses implement :meth:`predict_batch`."""

    name = 'model'

    def __init__(self, physics: PhysicsSolver):
        self.physics = physics
        self.sc = physics.sc

    def predict_batch(self, T0, Q, horizon_s=None):
        """(B, N) x (B, N) -> ((B, N) dense temperatures, list of B nodalizations)."""
        raise NotImplementedError

    def predict(self, T0, Q, horizon_s=None) -> Prediction:
        t = time.perf_counter()
        T, nods = self.predict_batch(np.asarray(T0, float)[None], np.asarray(Q, float)[None],
                                     horizon_s)
        return Prediction(self.name, np.asarray(T[0]), tuple(int(n) for n in nods[0]),
                          time.perf_counter() - t)

    def warm_up(self) -> None:
        """Compile what a first prediction would compile."""
        N = self.sc.n_dense
        self.predict(np.full(N, 290.0), np.zeros(N), None)


class FixedNodalizationModel(ThermalModel):
    """The physics model at one fixed nodalization (HF, LF or any --nodes choice)."""

    def __init__(self, physics: PhysicsSolver, nodalization, name: str):
        super().__init__(physics)
        self.nodalization = self.sc.check_nodalization(nodalization)
        self.name = name

    def predict_batch(self, T0, Q, horizon_s=None):
        T = self.physics.solve(T0, Q, self.nodalization, horizon_s, layout='fixed')
        return T, [self.nodalization] * len(T)


class PersistenceModel(ThermalModel):
    name = 'persistence'

    def predict_batch(self, T0, Q, horizon_s=None):
        T0 = self.physics.check_dense('initial temperatures', T0, kelvin=True)
        self.physics.check_dense('loads', Q, kelvin=False)
        self.physics.n_steps(horizon_s)
        return T0.copy(), [self.sc.dense_nodalization] * len(T0)


def parse_nodes(sc: Spacecraft, text: str, base) -> tuple:
    """``--nodes`` value: 'n1,n2,...' (one per surface) or 'surface=n,...' (others from base)."""
    items = [t.strip() for t in str(text).split(',') if t.strip()]
    if not items:
        raise SpacecraftError('--nodes: empty')
    nod = list(base)
    if all('=' not in t for t in items):
        if len(items) != len(sc.surfaces):
            raise SpacecraftError(f'--nodes: expected {len(sc.surfaces)} counts (one per surface: '
                                  f'{",".join(sc.surface_names)}), got {len(items)}')
        pairs = list(zip(sc.surface_names, items))
    else:
        pairs = []
        for t in items:
            if '=' not in t:
                raise SpacecraftError(f'--nodes: {t!r} is not surface=count')
            name, value = (x.strip() for x in t.split('=', 1))
            sc.surface_index(name)
            pairs.append((name, value))
    for name, value in pairs:
        try:
            n = int(value)
        except ValueError:
            raise SpacecraftError(f'--nodes: count for surface {name!r} is not an integer: '
                                  f'{value!r}') from None
        nod[sc.surface_index(name)] = n
    return sc.check_nodalization(nod)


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
    from .learned import load_learned_model
    return load_learned_model(name, physics, checkpoint)
