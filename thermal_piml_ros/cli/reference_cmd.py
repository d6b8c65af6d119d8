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
`thermal-piml reference`: the reference solver's synthetic TD-format CSV exports.

For the same orbits as ``generate`` (orbit k at beta = beta_max k / (N - 1)) the
independent reference solver (:mod:`thermal_piml_ros.training.reference_solver`) is spun up to its
periodic steady state and one orbit is exported as a Thermal-Desktop-format CSV
(:mod:`thermal_piml_ros.training.td_csv`): ``DIR/orbit_<k>_beta_<beta>.csv`` with

* ``Times`` (s since orbit noon): every ``--cadence`` s, each followed by a row one
  horizon later (a sample's target falls on a row; the cadence is non-uniform);
* ``case``: text, ``synthetic TD-format dataset: reference solver, orbit k, beta b deg``;
* ``sun_x, sun_y, sun_z``: body-frame sun vector (ignored on import);
* ``<SUBMODEL>.T<id>``: dense node temperatures in ``--unit`` (default C), submodel =
  surface name in upper case, ids 101..110, 201.. (rectangles) / 1.. (cylinders);
* ``SPACE.T1``: the deep-space boundary node at the sink temperature (-270.45 C for
  2.7 K; not mapped, ignored on import, like a real export's SPACE node);
* ``<SUBMODEL>.Q<id>``: absorbed environmental heat rate of every node at the row time, W.

Plus ``DIR/node_map.yaml`` (SUBMODEL.<id> -> surface, dense index), ``DIR/cases.yaml``
(the manifest: file -> orbit, beta, period, periodicity residual; marked
``synthetic: true``) and ``DIR/README.txt``. Every file says that this is a
synthetic TD-format dataset, not Thermal Desktop output.
"""
from __future__ import annotations

import pathlib
import re
import sys
import time

from thermal_piml_ros.cli.common import (add_common_arguments, check_common, command_line, now_iso,
                                         preset_help, resolve)
from thermal_piml_ros.common.io_utils import write_text_atomic
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.training.orbit_tasks import csv_name, export_of, reference_task
from thermal_piml_ros.training.task_pool import (default_workers, prepare_view_factors, run_tasks,
                                                 spacecraft_from_text, spacecraft_text)
from thermal_piml_ros.training.td_csv import SYNTHETIC
import yaml

NOTE = (f'{SYNTHETIC}: written by the thermal_piml_ros reference solver '
        '(training/reference_solver.py), not by Thermal Desktop')
CSV_NAME = re.compile(r'^orbit_\d+_beta_-?\d+(\.\d+)?\.csv$')


# options whose defaults come from the presets (training/presets/*.yaml, key 'reference')
OPTIONS = ('orbits', 'beta_max', 'cadence', 'out', 'unit', 'refine', 'rtol', 'atol',
           'load_resolution', 'tol')


def _ours(p: pathlib.Path) -> bool:
    try:
        with open(p, 'rb') as f:
            return SYNTHETIC.encode() in f.read(1 << 18)
    except OSError:
        return False


FLOAT_FORMAT = {'time': None, 'T': '%.6f', 'Q': '%.9g'}


def add_arguments(p) -> None:
    add_common_arguments(p, 'reference', 'sample row')
    d = preset_help('reference')[0]
    p.add_argument('--unit', default=None, choices=('C', 'K', 'F'),
                   help=f'temperature unit of the CSV T columns (default: {d["unit"]})')
    p.add_argument('--refine', type=int, default=None, metavar='R',
                   help='reference mesh: R x finer per dimension than the dense mesh '
                        f'(default: {d["refine"]})')
    p.add_argument('--rtol', type=float, default=None,
                   help=f'BDF relative tolerance (default: {d["rtol"]:g})')
    p.add_argument('--atol', type=float, default=None, metavar='K',
                   help=f'BDF absolute tolerance, K (default: {d["atol"]:g})')
    p.add_argument('--load-resolution', type=float, default=None, metavar='DEG',
                   help='orbit-angle step of the load table the loads are interpolated from '
                        f'(default: {d["load_resolution"]:g} deg)')


def run(args) -> int:
    from thermal_piml_ros.cli.common import remove_stale
    from thermal_piml_ros.training.td_csv import write_td_csv
    from thermal_piml_ros.training.td_node_map import default_node_map, write_node_map
    opt = resolve(args, 'reference', OPTIONS)
    betas, out = check_common(opt, args)
    if int(opt['refine']) < 1:
        raise ValueError(f'--refine must be >= 1, got {opt["refine"]}')
    for k in ('rtol', 'atol', 'load_resolution'):
        if not float(opt[k]) > 0:
            raise ValueError(f'--{k.replace("_", "-")} must be > 0, got {opt[k]}')
    text, source = spacecraft_text(args.spacecraft)
    sc = spacecraft_from_text(text, source)
    horizon = sc.solver.horizon
    period = orbit_period_s(sc.environment)
    if float(opt['cadence']) > period / 2:
        raise ValueError(f'--cadence {opt["cadence"]:g} s is longer than half the orbit '
                         f'period ({period:.0f} s)')
    t0 = time.perf_counter()
    prepare_view_factors(sc)
    tasks = [{'spacecraft_text': text, 'spacecraft_source': source, 'orbit': k,
              'beta_deg': float(b), 'cadence_s': float(opt['cadence']),
              'tol_k': float(opt['tol']), 'rtol': float(opt['rtol']),
              'atol': float(opt['atol']), 'refine': int(opt['refine']),
              'load_resolution': float(opt['load_resolution'])} for k, b in enumerate(betas)]
    workers = args.workers or default_workers(len(tasks))
    unit = opt['unit']
    cases = {}
    out.mkdir(parents=True, exist_ok=True)

    def write(result):
        res = result['result']
        name = csv_name(res.orbit_number, res.beta_deg)
        write_td_csv(out / name, export_of(sc, res, unit), float_format=FLOAT_FORMAT)
        info = res.info
        cases[res.orbit_number] = {
            'file': name, 'orbit': res.orbit_number, 'beta_deg': res.beta_deg,
            'orbit_start_time_s': 0.0, 'orbit_angle_at_start_deg': 0.0,
            'period_s': res.period_s, 'rows': int(len(res.times_s)),
            'periodicity_residual_k': info['periodicity_residual_k'],
            'periodic': bool(info['periodic']), 'coarse_orbits': info['coarse_orbits'],
            'fine_orbits': info['fine_orbits'], 'seconds': round(result['seconds'], 3)}

    run_tasks(reference_task, tasks, workers, args.dask_scheduler, 'reference', write)
    write_node_map(out / 'node_map.yaml', sc, default_node_map(sc), temperature_unit=unit,
                   header=f'{NOTE}\nnode map: SUBMODEL.<id> -> [surface, dense index within '
                          f'the surface]',
                   extra={'note': NOTE, 'spacecraft_name': sc.name,
                          'spacecraft_sha256': sc.sha256})
    elapsed = time.perf_counter() - t0
    listing = [cases[k] for k in sorted(cases)]
    manifest = {
        'note': NOTE, 'synthetic': True, 'format': 'Thermal Desktop CSV export layout',
        'temperature_unit': unit, 'node_map': 'node_map.yaml',
        'spacecraft_name': sc.name, 'spacecraft_sha256': sc.sha256, 'spacecraft': source,
        'horizon_s': horizon, 'cadence_s': float(opt['cadence']),
        'solver': {'refine': int(opt['refine']), 'rtol': float(opt['rtol']),
                   'atol_k': float(opt['atol']),
                   'load_resolution_deg': float(opt['load_resolution']),
                   'periodicity_tol_k': float(opt['tol'])},
        'created_by': command_line(args), 'created_at': now_iso(),
        'seconds_total': round(elapsed, 3), 'cases': listing}
    write_text_atomic(out / 'cases.yaml', f'# {NOTE}\n' + yaml.safe_dump(manifest,
                                                                         sort_keys=False))
    write_text_atomic(out / 'README.txt', (
        f'{NOTE}.\n\nThese CSV files follow the layout of Thermal Desktop exports '
        '(Times, SUBMODEL.T<id>, SUBMODEL.Q<id>, ignored extra columns) so that the TD import '
        'path can be exercised without a Thermal Desktop licence. They are a synthetic '
        'TD-format dataset from an independent reference solver (implicit BDF, time-varying '
        f'loads, {opt["refine"]}x finer mesh, Gebhart radiation), not measured or TD data.\n'
        f'Temperatures in {unit}; see cases.yaml and node_map.yaml.\n'))
    removed = remove_stale(out, {c['file'] for c in listing}, pattern=CSV_NAME, ours=_ours)
    worst = max(c['periodicity_residual_k'] for c in listing)
    bad = [c['file'] for c in listing if not c['periodic']]
    print(f'reference: {len(listing)} {SYNTHETIC} CSV export(s) in {out} (unit {unit}), worst '
          f'periodicity residual {worst:.3g} K, {elapsed:.1f} s'
          + (f', removed {len(removed)} stale' if removed else ''))
    if bad:
        print(f'reference: warning: {len(bad)} orbit(s) did not reach the periodic criterion '
              f'{opt["tol"]:g} K: {", ".join(bad[:5])}', file=sys.stderr)
    return 0
