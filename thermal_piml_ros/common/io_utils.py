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

"""Small I/O helpers shared by every command: atomic writes, JSON output, environment."""
from __future__ import annotations

import contextlib
import json
import os
import pathlib
import stat
import tempfile


def _set_environ(values: dict) -> None:
    for k, v in values.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@contextlib.contextmanager
def patched_environ(updates: dict):
    """Set (value) or unset (None) environment variables for the duration; restore after."""
    saved = {k: os.environ.get(k) for k in updates}
    try:
        _set_environ(updates)
        yield
    finally:
        _set_environ(saved)


def check_output_file(path) -> pathlib.Path:
    """
    Return ``path`` as an output file: a new path or an existing regular file.

    A symbolic link is followed; anything else raises ``ValueError``. A device
    (``/dev/null``), FIFO, socket or directory is refused: renaming a file onto it would
    replace it.
    """
    path = pathlib.Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if path.is_symlink():
            raise ValueError(f'output {path}: a dangling symbolic link') from None
        return path
    except OSError as exc:
        raise ValueError(f'output {path}: {exc.strerror or exc}') from None
    if stat.S_ISDIR(mode):
        raise ValueError(f'output {path}: is a directory, not a file')
    if not stat.S_ISREG(mode):
        raise ValueError(f'output {path}: not a regular file (a device, FIFO or socket); '
                         f'refusing to replace it')
    return path


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """
    Yield a temporary path next to ``path``; rename it onto ``path`` only on success.

    Nothing half-written is ever left at ``path``: on an exception the temporary
    file (or directory tree) is removed and ``path`` keeps its old content. ``path``
    must be new or a regular file (:func:`check_output_file`); for a symbolic link to
    a regular file, its target is replaced.
    """
    path = check_output_file(path)
    if path.is_symlink():
        path = path.resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix=suffix or path.suffix or '.tmp',
                               dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)            # mkstemp makes 0600; give the usual mode
    tmp = pathlib.Path(tmp)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text_atomic(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path, obj) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + '\n')


def to_jsonable(obj):
    """Convert numpy scalars/arrays (recursively) for json.dumps."""
    import numpy as np
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
