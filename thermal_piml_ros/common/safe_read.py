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
Bounded reads of input files: size, file type, encoding, YAML/JSON nesting and aliases.

Every file a command or the node reads (spacecraft and case files, manifests, node maps,
TD CSV exports, bag metadata) goes through :func:`read_bytes` or :func:`read_text`,
YAML through :func:`load_yaml` and JSON through :func:`load_json`. Each refuses in one
line, before any large allocation, a file that is

* not a regular file (a directory, a device such as ``/dev/zero``, a FIFO, a socket):
  it is opened non-blocking and checked with ``fstat``, so a FIFO never blocks;
* larger than its maximum (:data:`MAX_CONFIG_BYTES` for YAML/JSON documents,
  :data:`MAX_CSV_BYTES` for CSV exports), from its size before reading it;
* not UTF-8 text (the file and the byte offset are named);
* YAML or JSON nested deeper than :data:`MAX_DEPTH` collections, or with more than
  :data:`MAX_NODES` values once aliases are expanded (the "billion laughs" document is
  refused from its event stream, before anything is built).

Errors are ``ValueError`` (or the ``error`` class given) whose message starts with what
was read and its path (``spacecraft file a.yaml: larger than 4 MiB``).
"""
from __future__ import annotations

import json
import os
import pathlib
import stat

import yaml

MAX_CONFIG_BYTES = 4 * 1024 * 1024      # a YAML / JSON document (spacecraft, case, manifest)
MAX_CSV_BYTES = 64 * 1024 * 1024        # one Thermal Desktop CSV export
MAX_DEPTH = 32                          # nested mappings / lists in a YAML or JSON document
MAX_NODES = 1_000_000                   # values in a document, aliases expanded


def _mib(n: int) -> str:
    return f'{n / (1024 * 1024):g} MiB'


def read_bytes(path, what: str, max_bytes: int = MAX_CONFIG_BYTES, *,
               error=ValueError) -> bytes:
    """Return the content of the regular file ``path``, at most ``max_bytes`` long."""
    path = pathlib.Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, 'O_NONBLOCK', 0))
    except OSError as exc:
        raise error(f'{what} {path}: {exc.strerror or exc}') from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error(f'{what} {path}: is a directory, not a file')
        if not stat.S_ISREG(st.st_mode):
            raise error(f'{what} {path}: not a regular file (a device, FIFO or socket)')
        if st.st_size > max_bytes:
            raise error(f'{what} {path}: {st.st_size} bytes, larger than the maximum '
                        f'{_mib(max_bytes)}')
        with os.fdopen(fd, 'rb', closefd=False) as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f'{what} {path}: {exc.strerror or exc}') from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:                                  # grew while being read
        raise error(f'{what} {path}: larger than the maximum {_mib(max_bytes)}')
    return data


def decode_utf8(data: bytes, what: str, path, *, error=ValueError) -> str:
    """Decode ``data`` as UTF-8 text (a byte-order mark is dropped), else a one-line error."""
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        raise error(f'{what} {path}: not UTF-8 text (invalid byte 0x{data[exc.start]:02x} at '
                    f'offset {exc.start})') from None


def read_text(path, what: str, max_bytes: int = MAX_CONFIG_BYTES, *, error=ValueError) -> str:
    """:func:`read_bytes` decoded as UTF-8."""
    return decode_utf8(read_bytes(path, what, max_bytes, error=error), what, path, error=error)


def check_yaml_size(text: str, what: str, *, max_depth: int = MAX_DEPTH,
                    max_nodes: int = MAX_NODES, error=ValueError) -> None:
    """
    Refuse a YAML document nested too deep or holding too many values.

    Too deep: beyond ``max_depth``; too many: more than ``max_nodes`` values with its
    aliases expanded. Scans the event stream only.
    """
    open_anchors = []              # (anchor, node count when the collection started)
    sizes = {}                     # anchor -> expanded node count
    total = 0
    try:
        for ev in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(ev, yaml.AliasEvent):
                total += sizes.get(ev.anchor, 1)
            elif isinstance(ev, yaml.ScalarEvent):
                total += 1
                if ev.anchor:
                    sizes[ev.anchor] = 1
            elif isinstance(ev, yaml.CollectionStartEvent):
                total += 1
                open_anchors.append((ev.anchor, total))
                if len(open_anchors) > max_depth:
                    line = ev.start_mark.line + 1 if ev.start_mark else '?'
                    raise error(f'{what}: nested deeper than {max_depth} levels (line {line})')
            elif isinstance(ev, yaml.CollectionEndEvent):
                anchor, start = open_anchors.pop()
                if anchor:
                    sizes[anchor] = total - start + 1
            if total > max_nodes:
                raise error(f'{what}: more than {max_nodes} values (aliases expanded)')
    except yaml.YAMLError as exc:
        raise error(_yaml_message(exc, what)) from None


def _yaml_message(exc, what: str) -> str:
    mark = getattr(exc, 'problem_mark', None)
    where = f' (line {mark.line + 1})' if mark else ''
    return f'{what}: not valid YAML{where}'


def load_yaml(text: str, what: str, *, error=ValueError):
    """``yaml.safe_load`` of a document checked by :func:`check_yaml_size`."""
    check_yaml_size(text, what, error=error)
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as exc:
        raise error(_yaml_message(exc, what)) from None
    except (ValueError, OverflowError, RecursionError) as exc:   # e.g. a 5,000-digit integer
        raise error(f'{what}: unreadable value ({type(exc).__name__}: '
                    f'{str(exc).splitlines()[0][:80] if str(exc) else ""})') from None


def _check_json_size(data, what: str, max_depth: int, max_nodes: int, error) -> None:
    stack = [(data, 1)]
    count = 0
    while stack:
        value, depth = stack.pop()
        count += 1
        if count > max_nodes:
            raise error(f'{what}: more than {max_nodes} values')
        if isinstance(value, (dict, list)):
            if depth > max_depth:
                raise error(f'{what}: nested deeper than {max_depth} levels')
            items = value.values() if isinstance(value, dict) else value
            stack.extend((v, depth + 1) for v in items)


def load_json(text: str, what: str, *, max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES,
              error=ValueError):
    """``json.loads`` with the nesting and size limits; one-line errors."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f'{what}: not valid JSON ({exc.msg} at line {exc.lineno})') from None
    except RecursionError:
        raise error(f'{what}: nested deeper than {max_depth} levels') from None
    except ValueError as exc:                                     # a 5,000-digit integer
        raise error(f'{what}: not valid JSON ({str(exc).splitlines()[0][:80]})') from None
    _check_json_size(data, what, max_depth, max_nodes, error)
    return data
