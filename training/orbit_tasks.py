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
The per-orbit work items of ``generate`` and ``reference``.

``generate``: the HF simulation, recorded as a bag; ``reference``: the reference solver,
exported as a synthetic TD-format CSV.
"""
from __future__ import annotations

import os
import time

import numpy as np

from thermal_piml_ros.training.task_pool import solver_for, spacecraft_from_text
from thermal_piml_ros.training.td_csv import SYNTHETIC


def bag_name(k: int, beta: float) -> str:
    return f'orbit_{k:03d}_beta_{beta:05.2f}'


def simulate_task(task: dict) -> dict:
    """Worker: spin up and record one orbit. Returns the recording and its info."""
    from thermal_piml_ros.training import orbit_sim
    sc, hf = solver_for(task['spacecraft_text'], task['spacecraft_source'])
    t = time.perf_counter()
    rec, info = orbit_sim.simulate_orbit(hf, task['beta_deg'], task['orbit'],
                                         cadence_s=task['cadence_s'], tol_k=task['tol_k'])
    return {'orbit': task['orbit'], 'recording': rec, 'offsets': list(map(int, sc.offsets(
        sc.dense_nodalization))), 'info': info.__dict__,
        'seconds': time.perf_counter() - t, 'pid': os.getpid()}


_REF: dict = {}      # reference solvers built in this worker process


def reference_task(task: dict) -> dict:
    """Worker: simulate one orbit with the reference solver."""
    from thermal_piml_ros.radiation.cache import view_factors
    from thermal_piml_ros.training.reference_solver import ReferenceSolver
    key = (task['spacecraft_text'], task['refine'])
    if key not in _REF:
        sc = spacecraft_from_text(task['spacecraft_text'], task['spacecraft_source'])
        vf = view_factors(sc)
        _REF[key] = ReferenceSolver(sc, (vf.F, vf.F_space), refine=task['refine'])
    ref = _REF[key]
    t = time.perf_counter()
    res = ref.simulate_orbit(task['beta_deg'], task['orbit'], cadence_s=task['cadence_s'],
                             tol_k=task['tol_k'], rtol=task['rtol'], atol=task['atol'],
                             load_resolution_deg=task['load_resolution'])
    return {'orbit': task['orbit'], 'result': res, 'seconds': time.perf_counter() - t}


def csv_name(k: int, beta: float) -> str:
    return f'orbit_{k:03d}_beta_{beta:05.2f}.csv'


def export_of(sc, res, unit: str):
    """Return a :class:`~thermal_piml_ros.training.td_csv.TDExport` of one reference orbit."""
    from thermal_piml_ros.training.td_csv import TDExport, from_kelvin
    from thermal_piml_ros.training.td_node_map import default_node_map
    entries = default_node_map(sc)
    cols = ['Times', 'case', 'sun_x', 'sun_y', 'sun_z']
    n = len(res.times_s)
    case = (f'{SYNTHETIC}: reference solver, orbit {res.orbit_number}, '
            f'beta {res.beta_deg:.2f} deg')
    values = {'Times': np.asarray(res.times_s, float), 'case': [case] * n,
              'sun_x': res.sun_body[:, 0], 'sun_y': res.sun_body[:, 1],
              'sun_z': res.sun_body[:, 2]}
    T = from_kelvin(res.temperatures_k, unit)
    for g, (key, _, _) in enumerate(entries):
        sub, nid = key.split('.')
        values[f'{sub}.T{nid}'] = T[:, g]
        cols.append(f'{sub}.T{nid}')
    values['SPACE.T1'] = np.full(n, float(from_kelvin(sc.solver.sink_temperature, unit)))
    cols.append('SPACE.T1')
    for g, (key, _, _) in enumerate(entries):
        sub, nid = key.split('.')
        values[f'{sub}.Q{nid}'] = res.loads_w[:, g]
        cols.append(f'{sub}.Q{nid}')
    return TDExport(columns=cols, values=values)
