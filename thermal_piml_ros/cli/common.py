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

"""Helpers shared by the command modules: spacecraft option, physics solver, JSON output."""
from __future__ import annotations

import datetime
import json
import pathlib
import shlex
import shutil
import sys

from thermal_piml_ros.cli.main import run_command
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.io_utils import to_jsonable, write_json_atomic
from thermal_piml_ros.common.safe_read import load_json, read_text
from thermal_piml_ros.geometry.spacecraft_parser import DEFAULT_SPACECRAFT, load_spacecraft
from thermal_piml_ros.training.presets import preset_options


def add_spacecraft_argument(parser) -> None:
    parser.add_argument('--spacecraft', default=None, metavar='FILE',
                        help=f'spacecraft YAML file (default: {DEFAULT_SPACECRAFT.name} '
                             'shipped in config/)')


def spacecraft_from(path):
    return load_spacecraft(path)


def emit_json(obj, out: str | None) -> None:
    """Write JSON to ``out`` atomically, or to stdout."""
    obj = to_jsonable(obj)
    if out:
        write_json_atomic(out, obj)
    else:
        json.dump(obj, sys.stdout, indent=2)
        sys.stdout.write('\n')


def read_json(path, what: str) -> dict:
    """
    Read a JSON object from ``path`` with the limits of :mod:`~thermal_piml_ros.common.safe_read`.

    The limits: a regular file, its size, UTF-8, nesting.
    """
    p = pathlib.Path(path)
    data = load_json(read_text(p, what), f'{what} {p}')
    if not isinstance(data, dict):
        raise ValueError(f'{what} {p}: must be a JSON object')
    return data


def resolve(args, command: str, keys) -> dict:
    """Option values: command line (not None) > --quick preset > default preset."""
    base = preset_options(command, getattr(args, 'quick', False))
    out = {}
    for k in keys:
        v = getattr(args, k, None)
        out[k] = base.get(k) if v is None else v
    return out


def command_line(args) -> str:
    """Return the command as typed (best effort): ``thermal-piml <cmd> ...``."""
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


def preset_help(command: str) -> tuple:
    """Return the (default, quick) preset options of ``command``: the defaults its --help shows."""
    return preset_options(command), preset_options(command, quick=True)


def add_common_arguments(p, command: str, what: str) -> None:
    """Options of ``generate`` and ``reference``; the defaults shown are the presets'."""
    d, q = preset_help(command)
    add_spacecraft_argument(p)
    p.add_argument('--orbits', type=int, default=None, metavar='N',
                   help='number of orbits; orbit k at beta = beta_max * k / (N - 1) '
                        f'(default: {d["orbits"]})')
    p.add_argument('--beta-max', type=float, default=None, metavar='DEG',
                   help=f'beta of the last orbit, 0..90 deg (default: {d["beta_max"]:g})')
    p.add_argument('--out', default=None, metavar='DIR',
                   help=f'output directory (default: {d["out"]}; with --quick: {q["out"]})')
    p.add_argument('--cadence', type=float, default=None, metavar='S',
                   help=f'{what} cadence, s (default: {d["cadence"]:g})')
    p.add_argument('--workers', type=int, default=None, metavar='N',
                   help='local worker processes (default: one per CPU core; 1 = in this '
                        'process)')
    p.add_argument('--dask-scheduler', default=None, metavar='ADDR',
                   help='run the simulations on this dask.distributed scheduler '
                        '(e.g. tcp://10.0.0.5:8786) instead of local processes')
    p.add_argument('--tol', type=float, default=None, metavar='K',
                   help='periodic steady state criterion max |T(t0 + orbit) - T(t0)| '
                        f'(default: {d["tol"]:g} K)')
    p.add_argument('--quick', action='store_true',
                   help='small coarse preset for tests and demos (training/presets/quick.yaml)')


def check_common(opt: dict, args) -> tuple:
    """Check the options shared by generate and reference; return (betas, output dir)."""
    from thermal_piml_ros.training.orbit_sim import beta_schedule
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


def remove_stale(out: pathlib.Path, keep: set, pattern, ours) -> list:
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


DEFAULT_DATASET = pathlib.Path('data/dataset.npz')
QUICK_DATASET = pathlib.Path('data/quick/dataset.npz')


def default_dataset(quick: bool) -> pathlib.Path:
    return QUICK_DATASET if quick else DEFAULT_DATASET


def build_dataset(path: pathlib.Path, quick: bool, spacecraft=None) -> None:
    """Run ``generate``, ``reference`` and ``dataset`` in this process to make ``path``."""
    extra = ['--quick'] if quick else []
    sc_arg = ['--spacecraft', str(spacecraft)] if spacecraft else []
    steps = [['generate'] + extra + sc_arg, ['reference'] + extra + sc_arg,
             ['dataset'] + extra + ['--out', str(path)] + sc_arg]
    for cmd in steps:
        print(f'thermal-piml {shlex.join(cmd)}  (building the missing dataset {path})',
              file=sys.stderr)
        try:
            status = run_command(cmd)
        except (ValueError, OSError) as exc:
            raise ValueError(f'could not build the dataset {path}: thermal-piml {cmd[0]}: '
                             f'{one_line(exc)}') from None
        if status != 0:
            raise ValueError(f'could not build the dataset {path}: thermal-piml {cmd[0]} '
                             f'exited with status {status}')


def resolve_dataset(arg, quick: bool, spacecraft=None) -> pathlib.Path:
    """Return the dataset path: given (must exist) or the default (built when missing)."""
    if arg is not None:
        path = pathlib.Path(arg)
        if not path.is_file():
            raise ValueError(f'dataset {path}: not found')
        return path
    path = default_dataset(quick)
    if not path.is_file():
        build_dataset(path, quick, spacecraft)
    return path


def case_spacecraft(case: dict, case_path):
    """
    Return the ``spacecraft`` path of a case file (None: the default).

    It is taken relative to the working directory, then to the case file's folder.
    """
    sc_path = case.get('spacecraft')
    if sc_path is None:
        return None
    if not isinstance(sc_path, str):
        raise ValueError('case file: "spacecraft" must be a path string')
    p = pathlib.Path(sc_path)
    if not p.is_absolute() and not p.exists():
        alt = pathlib.Path(case_path).resolve().parent / p
        p = alt if alt.exists() else p
    return p


def add_bounds_argument(parser) -> None:
    """Add ``--bounds FILE``: the error bounds file (default: next to the checkpoint)."""
    parser.add_argument('--bounds', default=None, metavar='FILE',
                        help='error bounds file (default: error_bounds.json in the folder of '
                             'the checkpoint, or the shipped models/; absent: no bounds)')


def served_bounds(sc, model: str, checkpoint=None, path=None):
    """
    Return the :class:`~thermal_piml_ros.models.error_bounds.ServedBounds` of one model.

    ``checkpoint`` None: the learned model's default checkpoint. A bounds file given as
    ``path`` that cannot be used (another spacecraft, malformed) raises ValueError (one
    line); the default file then only means no bounds (the note says why).
    """
    from thermal_piml_ros.models.checkpoints import default_checkpoint
    from thermal_piml_ros.models.error_bounds import (bounds_path, load_served_bounds,
                                                      ServedBounds)
    from thermal_piml_ros.models.names import LEARNED_MODELS
    ckpt = checkpoint or (default_checkpoint(model) if model in LEARNED_MODELS else None)
    ckpts = {model: ckpt} if ckpt else None
    if path:
        return load_served_bounds(path, sc, ckpts)
    try:
        return load_served_bounds(bounds_path(checkpoint or ckpt), sc, ckpts)
    except (ValueError, OSError) as exc:
        return ServedBounds(None, ckpts, one_line(exc))
