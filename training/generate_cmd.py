"""`thermal-piml generate`: HF orbit simulations over a range of beta angles, one bag each.

Orbit k of ``--orbits N`` (0-based) flies at beta = ``beta_max * k / (N - 1)``
(default 47 orbits, beta 0 to 90 deg in steps of 90/46 deg). Every orbit is spun up to its periodic
steady state (:mod:`training.orbit_sim`) and one orbit is recorded at ``--cadence``
as a rosbag2 bag ``DIR/orbit_<k>_beta_<beta>`` (:mod:`training.bags`), mcap or
sqlite3. ``DIR/generate.json`` lists the bags with their periodicity residuals
and timings. ``generate`` owns the ``orbit_*`` bags in its output directory:
earlier ones that this run does not produce are removed at the end.

Work is spread over local processes (``--workers``, default: one per CPU core;
``concurrent.futures`` with the spawn start method) or, with ``--dask-scheduler
ADDR``, over an existing dask.distributed cluster (the workers need this package
importable). Either way the workers only simulate; this process writes every
bag, so both paths give identical files. Options given on the command line win
over ``--quick`` (``training/presets/quick.yaml``), which wins over the defaults
(``training/presets/default.yaml``).
"""
from __future__ import annotations

import concurrent.futures as cf
import datetime
import multiprocessing
import os
import pathlib
import re
import shlex
import shutil
import sys
import threading
import time

import yaml

from thermal_piml_ros.commands.common import add_spacecraft_argument
from thermal_piml_ros.io_utils import patched_environ, write_json_atomic
from thermal_piml_ros.spacecraft import DEFAULT_SPACECRAFT, SpacecraftError, parse_spacecraft

PRESET_DIR = pathlib.Path(__file__).resolve().parent / 'presets'
BAG_NAME = re.compile(r'^orbit_\d+_beta_-?\d+(\.\d+)?$')
FALLBACK_DEFAULTS = {
    'generate': {'orbits': 47, 'beta_max': 90.0, 'cadence': 60.0, 'out': 'data/bags',
                 'storage': 'mcap', 'tol': 0.05},
    'reference': {'orbits': 47, 'beta_max': 90.0, 'cadence': 60.0, 'out': 'data/td',
                  'unit': 'C', 'refine': 2, 'rtol': 1e-6, 'atol': 1e-4,
                  'load_resolution': 1.0, 'tol': 0.05},
    'dataset': {'bags': 'data/bags', 'td': 'data/td', 'out': 'data/dataset.npz',
                'cadence': 60.0},
}


# ----------------------------------------------------------------------------- presets

def load_preset(name: str) -> dict:
    path = PRESET_DIR / f'{name}.yaml'
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError):
        return {}
    return data if isinstance(data, dict) else {}


def resolve(args, command: str, keys) -> dict:
    """Option values: command line (not None) > --quick preset > default preset > fallback."""
    base = dict(FALLBACK_DEFAULTS.get(command, {}))
    base.update(load_preset('default').get(command) or {})
    if getattr(args, 'quick', False):
        base.update(load_preset('quick').get(command) or {})
    out = {}
    for k in keys:
        v = getattr(args, k, None)
        out[k] = base.get(k) if v is None else v
    return out


def command_line(args) -> str:
    """The command as typed (best effort): ``thermal-piml <cmd> ...``."""
    argv = sys.argv[1:]
    if args.command in argv:
        return 'thermal-piml ' + shlex.join(argv[argv.index(args.command):])
    parts = [args.command]
    for k, v in sorted(vars(args).items()):
        if k in ('command',) or k.startswith('_') or v is None or v is False:
            continue
        parts += [f'--{k.replace("_", "-")}'] + ([] if v is True else [str(v)])
    return 'thermal-piml ' + shlex.join(parts)


def now_iso() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')


def progress(total: int, desc: str, unit: str):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=None,
                dynamic_ncols=True)


# ----------------------------------------------------------------------------- spacecraft

def spacecraft_text(path) -> tuple:
    """(yaml text, source name) of a spacecraft file (validated on load)."""
    p = pathlib.Path(path) if path else DEFAULT_SPACECRAFT
    try:
        return p.read_text(), str(p)
    except OSError as exc:
        raise SpacecraftError(f'spacecraft file {p}: {exc.strerror or exc}') from None


_LOCK = threading.Lock()
_CACHE: dict = {}


def spacecraft_from_text(text: str, source: str):
    from thermal_piml_ros.spacecraft import load_spacecraft
    if source and pathlib.Path(source).is_file() and pathlib.Path(source).read_text() == text:
        return load_spacecraft(source)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        raise SpacecraftError(f'spacecraft file {source}: not valid YAML') from None
    return parse_spacecraft(data, source=source, text=text)


def solver_for(text: str, source: str):
    """(Spacecraft, PhysicsSolver), built once per process (thread-safe)."""
    with _LOCK:
        key = (text, source)
        if key not in _CACHE:
            from thermal_piml_ros.physics import PhysicsSolver
            sc = spacecraft_from_text(text, source)
            _CACHE[key] = (sc, PhysicsSolver(sc))
        return _CACHE[key]


def bag_name(k: int, beta: float) -> str:
    return f'orbit_{k:03d}_beta_{beta:05.2f}'


# ----------------------------------------------------------------------------- work

def simulate_task(task: dict) -> dict:
    """Worker: spin up and record one orbit. Returns the recording and its info."""
    from . import orbit_sim
    sc, hf = solver_for(task['spacecraft_text'], task['spacecraft_source'])
    t = time.perf_counter()
    rec, info = orbit_sim.simulate_orbit(hf, task['beta_deg'], task['orbit'],
                                         cadence_s=task['cadence_s'], tol_k=task['tol_k'])
    return {'orbit': task['orbit'], 'recording': rec, 'offsets': list(map(int, sc.offsets(
        sc.dense_nodalization))), 'info': info.__dict__,
        'seconds': time.perf_counter() - t, 'pid': os.getpid()}


DASK_CONNECT_TIMEOUT_S = 5


def worker_env() -> dict:
    """One thread per worker process (BLAS and XLA): several workers share the cores, and
    multi-threaded small matrix products only contend (measured 1.5-5x slower)."""
    xla = os.environ.get('XLA_FLAGS', '')
    if 'multi_thread_eigen' not in xla:
        xla = (xla + ' --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1').strip()
    return {'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
            'XLA_FLAGS': xla}


def run_tasks(fn, tasks: list, workers: int, scheduler: str | None, desc: str, on_result):
    """Run ``fn`` over ``tasks``: in-process (workers = 1), on local spawned processes, or on
    the dask cluster at ``scheduler``; ``on_result(result)`` runs here as results arrive."""
    bar = progress(len(tasks), desc, 'orbit')
    try:
        if scheduler:
            try:
                from distributed import Client, as_completed
            except ImportError:
                raise ValueError('--dask-scheduler needs dask.distributed installed') from None
            try:
                client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT_S)
            except Exception as exc:
                raise ValueError(f'--dask-scheduler {scheduler}: cannot connect '
                                 f'({type(exc).__name__}: {exc})') from None
            try:
                futures = client.map(fn, tasks, pure=False)
                for fut in as_completed(futures):
                    on_result(fut.result())
                    bar.update(1)
            finally:
                client.close()
        elif workers <= 1 or len(tasks) <= 1:
            for task in tasks:
                on_result(fn(task))
                bar.update(1)
        else:
            ctx = multiprocessing.get_context('spawn')
            # inherited by the spawned workers
            with patched_environ(worker_env()), \
                    cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)),
                                           mp_context=ctx) as pool:
                futures = [pool.submit(fn, task) for task in tasks]
                try:
                    for fut in cf.as_completed(futures):
                        on_result(fut.result())
                        bar.update(1)
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()


def add_common_arguments(p, what: str, out_default: str) -> None:
    add_spacecraft_argument(p)
    p.add_argument('--orbits', type=int, default=None, metavar='N',
                   help='number of orbits; orbit k at beta = beta_max * k / (N - 1) '
                        '(default: 47)')
    p.add_argument('--beta-max', type=float, default=None, metavar='DEG',
                   help='beta of the last orbit, 0..90 deg (default: 90)')
    p.add_argument('--out', default=None, metavar='DIR',
                   help=f'output directory (default: {out_default}; with --quick: '
                        f'data/quick/{pathlib.Path(out_default).name})')
    p.add_argument('--cadence', type=float, default=None, metavar='S',
                   help=f'{what} cadence, s (default: 60)')
    p.add_argument('--workers', type=int, default=None, metavar='N',
                   help='local worker processes (default: one per CPU core; 1 = in this '
                        'process)')
    p.add_argument('--dask-scheduler', default=None, metavar='ADDR',
                   help='run the simulations on this dask.distributed scheduler '
                        '(e.g. tcp://10.0.0.5:8786) instead of local processes')
    p.add_argument('--tol', type=float, default=None, metavar='K',
                   help='periodic steady state criterion max |T(t0 + orbit) - T(t0)| '
                        '(default: 0.05 K)')
    p.add_argument('--quick', action='store_true',
                   help='small coarse preset for tests and demos (training/presets/quick.yaml)')


def check_common(opt: dict, args) -> tuple:
    """Check the options shared by generate and reference; return (betas, output dir)."""
    from .orbit_sim import beta_schedule
    if opt['orbits'] is None or int(opt['orbits']) < 1:
        raise ValueError(f'--orbits must be >= 1, got {opt["orbits"]}')
    b = float(opt['beta_max'])
    if not 0.0 <= b <= 90.0:
        raise ValueError(f'--beta-max must be within [0, 90] deg, got {b:g}')
    if not float(opt['cadence']) > 0:
        raise ValueError(f'--cadence must be > 0 s, got {opt["cadence"]:g}')
    if not float(opt['tol']) > 0:
        raise ValueError(f'--tol must be > 0 K, got {opt["tol"]:g}')
    if args.workers is not None and args.workers < 1:
        raise ValueError(f'--workers must be >= 1, got {args.workers}')
    out = pathlib.Path(opt['out'])
    if out.exists() and not out.is_dir():
        raise ValueError(f'--out {out}: exists and is not a directory')
    return beta_schedule(int(opt['orbits']), b), out


def default_workers(n_tasks: int) -> int:
    return max(1, min(os.cpu_count() or 1, n_tasks))


def prepare_view_factors(sc) -> None:
    """Compute (or load) the view factors here once, so workers only read the cache."""
    from thermal_piml_ros import precompute
    precompute.view_factors(sc, progress=sys.stderr.isatty())


def _our_bag(p: pathlib.Path) -> bool:
    meta = p / 'metadata.yaml'
    return p.is_dir() and meta.is_file() and 'thermal_piml.' in meta.read_text()


def check_stable(text: str, source: str) -> None:
    """Refuse an unstable explicit step here (one line), before any worker starts."""
    import numpy as np
    sc, hf = solver_for(text, source)
    hf.check_stable(hf.network(sc.dense_nodalization, 'fixed'), np.zeros(1))


def remove_stale(out: pathlib.Path, keep: set, pattern=BAG_NAME, ours=_our_bag) -> list:
    """Remove earlier outputs of this command (matching ``pattern`` and ``ours``) not in keep."""
    removed = []
    for p in out.iterdir():
        if p.name in keep or not pattern.match(p.name) or not ours(p):
            continue
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p.name)
    return removed


# ----------------------------------------------------------------------------- command

def add_arguments(p) -> None:
    add_common_arguments(p, 'record', 'data/bags')
    p.add_argument('--storage', default=None, choices=('mcap', 'sqlite3'),
                   help='rosbag2 storage plugin (default: mcap)')


def run(args) -> int:
    from . import bags, orbit_sim
    opt = resolve(args, 'generate', ('orbits', 'beta_max', 'cadence', 'out', 'storage', 'tol'))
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
    removed = remove_stale(out, {r['bag'] for r in rows.values()})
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
