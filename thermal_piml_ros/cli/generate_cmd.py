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
`thermal-piml generate`: HF orbit simulations over a range of beta angles, one bag each.

Orbit k of ``--orbits N`` (0-based) flies at beta = ``beta_max * k / (N - 1)``
(default 47 orbits, beta 0 to 90 deg in steps of 90/46 deg). Every orbit is spun up to
its periodic steady state (:mod:`thermal_piml_ros.training.orbit_sim`) and one orbit is
recorded at ``--cadence`` as a rosbag2 bag ``DIR/orbit_<k>_beta_<beta>``
(:mod:`thermal_piml_ros.training.bags`), mcap or sqlite3. ``DIR/generate.json`` lists the
bags with their periodicity residuals and timings. ``generate`` owns the ``orbit_*`` bags
in its output directory: earlier ones that this run does not produce are removed at the end.

Work is spread over local processes (``--workers``, default: one per CPU core;
``concurrent.futures`` with the spawn start method) or, with ``--dask-scheduler
ADDR``, over an existing dask.distributed cluster (the workers need this package
importable). Either way the workers only simulate; this process writes every
bag, so both paths give identical files. Options given on the command line win
over ``--quick`` (``training/presets/quick.yaml``), which wins over the defaults
(``training/presets/default.yaml``).
"""
from __future__ import annotations

import pathlib
import re
import sys
import time

from thermal_piml_ros.cli.common import (add_common_arguments, check_common, command_line, now_iso,
                                         preset_help, remove_stale, resolve)
from thermal_piml_ros.common.io_utils import write_json_atomic
from thermal_piml_ros.training.orbit_tasks import bag_name, simulate_task
from thermal_piml_ros.training.task_pool import (check_stable, default_workers,
                                                 prepare_view_factors, run_tasks,
                                                 spacecraft_from_text, spacecraft_text)

BAG_NAME = re.compile(r'^orbit_\d+_beta_-?\d+(\.\d+)?$')


# options whose defaults come from the presets (training/presets/*.yaml, key 'generate')
OPTIONS = ('orbits', 'beta_max', 'cadence', 'out', 'storage', 'tol')


def _our_bag(p: pathlib.Path) -> bool:
    meta = p / 'metadata.yaml'
    return p.is_dir() and meta.is_file() and 'thermal_piml.' in meta.read_text()


def add_arguments(p) -> None:
    add_common_arguments(p, 'generate', 'record')
    storage = preset_help('generate')[0]['storage']
    p.add_argument('--storage', default=None, choices=('mcap', 'sqlite3'),
                   help=f'rosbag2 storage plugin (default: {storage})')


def run(args) -> int:
    from thermal_piml_ros.training import bags, orbit_sim
    opt = resolve(args, 'generate', OPTIONS)
    betas, out = check_common(opt, args)
    text, source = spacecraft_text(args.spacecraft)
    sc = spacecraft_from_text(text, source)
    orbit_sim.orbit_plan(sc, opt['cadence'])            # validates the cadence
    t0 = time.perf_counter()
    prepare_view_factors(sc)
    check_stable(text, source)
    t_vf = time.perf_counter() - t0
    tasks = [{'spacecraft_text': text, 'spacecraft_source': source, 'orbit': k,
              'beta_deg': float(b), 'cadence_s': float(opt['cadence']),
              'tol_k': float(opt['tol'])} for k, b in enumerate(betas)]
    workers = args.workers or default_workers(len(tasks))
    rows = {}

    def write(result):
        rec = result['recording']
        name = bag_name(result['orbit'], rec.beta_deg)
        bags.write_orbit_bag(out / name, rec, storage=opt['storage'], offsets=result['offsets'])
        info = result['info']
        rows[result['orbit']] = {
            'bag': name, 'orbit': result['orbit'], 'beta_deg': rec.beta_deg,
            'records': len(rec), 'periodicity_residual_k': info['residual_k'],
            'periodic': info['periodic'], 'spin_orbits': info['spin_orbits'],
            'hf_orbits': info['hf_orbits'], 'seconds': round(result['seconds'], 3)}

    out.mkdir(parents=True, exist_ok=True)
    run_tasks(simulate_task, tasks, workers, args.dask_scheduler, 'generate', write)
    removed = remove_stale(out, {r['bag'] for r in rows.values()}, BAG_NAME, _our_bag)
    listing = [rows[k] for k in sorted(rows)]
    plan = orbit_sim.orbit_plan(sc, opt['cadence'])
    elapsed = time.perf_counter() - t0
    write_json_atomic(out / 'generate.json', {
        'note': 'HF orbit simulations (embedded FD model), one rosbag2 bag per orbit',
        'spacecraft_name': sc.name, 'spacecraft_sha256': sc.sha256, 'spacecraft': source,
        'created_by': command_line(args), 'created_at': now_iso(),
        'storage': opt['storage'], 'cadence_s': plan.segment_s,
        'records_per_orbit': plan.n_records, 'period_s': plan.period_s,
        'dt_s': sc.solver.dt, 'periodicity_tol_k': float(opt['tol']),
        'topics': dict(bags.TOPICS), 'workers': 'dask ' + args.dask_scheduler
        if args.dask_scheduler else workers,
        'seconds': {'view_factors': round(t_vf, 3), 'total': round(elapsed, 3)},
        'removed_stale_bags': removed, 'bags': listing})
    worst = max(r['periodicity_residual_k'] for r in listing)
    not_periodic = [r['bag'] for r in listing if not r['periodic']]
    print(f'generate: {len(listing)} orbit bag(s) in {out} ({opt["storage"]}, '
          f'{plan.n_records} records of {plan.segment_s:g} s each), worst periodicity residual '
          f'{worst:.3g} K, {elapsed:.1f} s')
    if not_periodic:
        print(f'generate: warning: {len(not_periodic)} orbit(s) did not reach the periodic '
              f'criterion {opt["tol"]:g} K: {", ".join(not_periodic[:5])}', file=sys.stderr)
    return 0
