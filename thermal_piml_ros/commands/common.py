"""Helpers shared by the command modules: spacecraft option, physics solver, JSON output."""
from __future__ import annotations

import json
import pathlib
import sys

from ..io_utils import to_jsonable, write_json_atomic
from ..spacecraft import DEFAULT_SPACECRAFT, load_spacecraft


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
    p = pathlib.Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f'{what} {p}: {exc.strerror or exc}') from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f'{what} {p}: not valid JSON ({exc.msg} at line {exc.lineno})') from None
    if not isinstance(data, dict):
        raise ValueError(f'{what} {p}: must be a JSON object')
    return data
