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
Plain helpers the tests call with arguments (the one helper module of the test tree).

Fixtures live in ``conftest.py`` files; what is here are functions that take
parameters (often inside ``pytest.mark.parametrize``) and the repository paths.
``pytest.ini`` puts ``test/`` on ``sys.path`` (``pythonpath = test``), so tests in
``test/unit`` and ``test/ros`` write ``from helpers import ...``.
"""
from __future__ import annotations

import copy
import pathlib
import subprocess
import sys

import numpy as np
from thermal_piml_ros.geometry.mesh import dense_mesh, radiating_areas
from thermal_piml_ros.geometry.spacecraft_parser import (DEFAULT_SPACECRAFT, load_spacecraft,
                                                         parse_spacecraft)
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
import yaml

REPO_ROOT = pathlib.Path(__file__).resolve().parent.parent
FIXTURES_DIR = REPO_ROOT / 'test' / 'fixtures'
TD_FIXTURES = FIXTURES_DIR / 'td'                  # the small two-surface TD spacecraft
TD_SPACECRAFT = TD_FIXTURES / 'spacecraft.yaml'


# ----------------------------------------------------------------------------- processes

def run_cli(*args, cwd=REPO_ROOT, env=None, timeout=300) -> subprocess.CompletedProcess:
    """``python -m thermal_piml_ros.cli ARGS`` in its own process (text output captured)."""
    return subprocess.run([sys.executable, '-m', 'thermal_piml_ros.cli', *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=timeout)


# ----------------------------------------------------------------------------- spacecraft

def plate_spacecraft(*, emissivity=0.8, absorptivity=0.5, conductivity=50.0, density=100.0,
                     specific_heat=100.0, thickness=0.001, dense=4, dt=0.1, horizon=50.0,
                     sides=1, size=(0.5, 0.4)):
    """One rectangular plate of one material (``dense`` x ``dense`` nodes)."""
    data = {
        'name': 'plate',
        'materials': {'m': {'emissivity': emissivity, 'absorptivity': absorptivity,
                            'specific_heat': specific_heat, 'conductivity': conductivity,
                            'density': density, 'thickness': thickness}},
        'surfaces': [{'name': 'plate', 'type': 'rectangle', 'material': 'm',
                      'origin': [0.0, 0.0, 0.0], 'u': [size[0], 0.0, 0.0],
                      'v': [0.0, size[1], 0.0], 'sides': sides}],
        'node_limits': {'dense': dense, 'min': 1, 'max': dense, 'kappa_lower': 1,
                        'kappa_upper': dense * dense},
        'solver': {'dt': dt, 'horizon': horizon, 'sink_temperature': 2.7},
    }
    return parse_spacecraft(data)


def rod_spacecraft(*, dense=8, conductivity=20.0, emissivity=0.0, horizon=50.0):
    """One cylinder (a 1D surface of ``dense`` nodes)."""
    data = {
        'name': 'rod',
        'materials': {'m': {'emissivity': emissivity, 'absorptivity': 0.3, 'specific_heat': 500.0,
                            'conductivity': conductivity, 'density': 1000.0,
                            'thickness': 0.002}},
        'surfaces': [{'name': 'rod', 'type': 'cylinder', 'material': 'm', 'base': [0, 0, 0],
                      'axis': [0.0, 0.0, 0.4], 'radius': 0.05}],
        'node_limits': {'dense': dense, 'min': 2, 'max': dense, 'kappa_lower': 2,
                        'kappa_upper': dense},
        'solver': {'dt': 0.1, 'horizon': horizon, 'sink_temperature': 2.7},
    }
    return parse_spacecraft(data)


def jointed_plates_data(eps=0.8, thickness=0.002, h=30.0, dense=4) -> dict:
    """Two square plates at a right angle, joined by a contact conductor (h W/m/K)."""
    return {
        'name': 'plates',
        'materials': {'m': {'emissivity': eps, 'absorptivity': 0.5, 'specific_heat': 900.0,
                            'conductivity': 100.0, 'density': 2700.0, 'thickness': thickness}},
        'surfaces': [{'name': 'a', 'type': 'rectangle', 'material': 'm', 'origin': [0, 0, 0],
                      'u': [0.4, 0, 0], 'v': [0, 0.4, 0]},
                     {'name': 'b', 'type': 'rectangle', 'material': 'm', 'origin': [0.4, 0, 0],
                      'u': [0, 0, 0.4], 'v': [0, 0.4, 0]}],
        'node_limits': {'dense': dense, 'min': 2, 'max': dense, 'kappa_lower': 1,
                        'kappa_upper': 100},
        'solver': {'dt': 0.1, 'horizon': 50.0, 'sink_temperature': 2.7},
        'conductors': [{'name': 'j', 'type': 'contact', 'surfaces': ['a', 'b'],
                        'conductance': h}]}


def default_data() -> dict:
    """Return the default spacecraft file (``config/spacecraft.yaml``) as a fresh dict."""
    return yaml.safe_load(DEFAULT_SPACECRAFT.read_text())


def modified_default(**changes):
    """Return the default spacecraft with top-level sections updated (e.g. solver={'dt': 50})."""
    data = copy.deepcopy(default_data())
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    return parse_spacecraft(data)


def _floats(x):
    return [float(c) for c in x]


def rect(name, origin, u, v, sides=1):
    """Build a rectangle surface dict (material ``m``) for :func:`make_spacecraft`."""
    return {'name': name, 'type': 'rectangle', 'material': 'm', 'origin': _floats(origin),
            'u': _floats(u), 'v': _floats(v), 'sides': sides}


def cyl(name, base, axis, radius):
    """Build a cylinder surface dict (material ``m``) for :func:`make_spacecraft`."""
    return {'name': name, 'type': 'cylinder', 'material': 'm', 'base': _floats(base),
            'axis': _floats(axis), 'radius': radius}


def make_spacecraft(surfaces, dense=1, alpha=0.5, eps=0.8, **environment):
    """Build a spacecraft of one material from surface dicts (``rect`` / ``cyl``)."""
    data = {'name': 'test', 'surfaces': surfaces,
            'materials': {'m': {'emissivity': eps, 'absorptivity': alpha, 'specific_heat': 900.0,
                                'conductivity': 100.0, 'density': 2700.0, 'thickness': 0.002}},
            'node_limits': {'dense': dense, 'min': 1, 'max': dense, 'kappa_lower': 1,
                            'kappa_upper': 1000}}
    if environment:
        data['environment'] = environment
    return parse_spacecraft(data)


# ----------------------------------------------------------------------------- radiation

def synthetic_view_factors(sc, seed=0, scale=2e-3):
    """Random reciprocal view factors between nodes of different surfaces (rows sum < 1)."""
    rng = np.random.default_rng(seed)
    nod = sc.dense_nodalization
    A = radiating_areas(sc, nod)
    surf = np.repeat(np.arange(len(sc.surfaces)), [s.node_count(n) for s, n in
                                                   zip(sc.surfaces, nod)])
    G = rng.random((len(A), len(A))) * scale * np.outer(A, A)
    G = 0.5 * (G + G.T) * (surf[:, None] != surf[None, :])
    F = G / A[:, None]
    F *= 0.6 / max(1.0, F.sum(axis=1).max())
    F = 0.5 * (A[:, None] * F + (A[:, None] * F).T) / A[:, None]
    return F, 1.0 - F.sum(axis=1)


def no_radiation_physics():
    """Return the default spacecraft's PhysicsSolver without radiation between nodes."""
    sc = load_spacecraft()
    n = sc.n_dense
    return PhysicsSolver(sc, view_factors=(np.zeros((n, n)), np.ones(n)))


def orbit_samples(sc, betas, angles):
    """Return (T0, Q) (M, N): smooth orbit-like states and loads, a phase per surface."""
    mesh = dense_mesh(sc)
    s = mesh.surface_of
    phase = np.radians(33.0 * s)
    pattern = np.sin(7.0 * mesh.positions[:, 0] + 5.0 * mesh.positions[:, 1])
    T0, Q = [], []
    for b in np.radians(betas):
        for th in np.radians(angles):
            T0.append(280.0 + 20.0 * np.cos(th - phase - 0.6) * np.cos(b) + 8.0 * np.sin(b)
                      + 2.0 * pattern)
            sun = np.clip(np.cos(th - phase), 0.0, None) * np.cos(b)
            Q.append(mesh.areas * (100.0 + 300.0 * sun + 40.0 * np.sin(b)))
    return np.array(T0), np.array(Q)


def floor_segment_reference(physics, net, x, F, Uc, Q, pieces):
    """
    One physics-floor segment by the numpy functions, piece by piece (the XLA path's reference).

    ``net``: the floor's fixed network; ``x`` (P,) its internal coarse state, ``F`` and
    ``Uc`` (N,) the fine part and ``U x`` at the start; ``Q`` (N,) the loads; ``pieces``:
    solver steps. Returns (dense (K, N), x, F, Uc at the end), as
    :func:`thermal_piml_ros.physics.floor_segments.solve_floor_segments` per segment.
    """
    from thermal_piml_ros.physics import explicit_solver as solver
    from thermal_piml_ros.physics.coarse_correction import heat_balance_correction
    from thermal_piml_ros.physics.fine_structure import continued, dense_decay_operator
    from thermal_piml_ros.physics.resampling import load_downsampler, upsampler
    sc, nod = physics.sc, tuple(net.nodalization)
    t = np.cumsum(pieces) * sc.solver.dt
    fine = continued(physics, nod, F, Uc, Q)
    F_end = np.zeros(sc.n_dense) if fine is None else fine.at(t[-1])
    op = dense_decay_operator(physics)
    tau = heat_balance_correction(physics, net, x, op.power_near(op.power(Uc, Q), Uc, F_end), Q)
    q = net.to_internal(load_downsampler(sc, nod) @ Q) + tau
    U = upsampler(sc, nod)
    xs = []
    for n in pieces:
        x = np.asarray(solver.rollout_jit(net.op, x, q, int(n)))
        xs.append(x)
    coarse = np.maximum(net.to_external(np.stack(xs)) @ U.T, 0.0)
    dense = coarse if fine is None else np.maximum(coarse + fine.at(t), 0.0)
    return dense, x, F_end, coarse[-1]
