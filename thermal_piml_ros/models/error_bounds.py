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
Error bounds of the prediction models: split-conformal tables and their lookup.

A bounds file (``error_bounds.json`` in a models directory, written by
``thermal-piml bounds``, fitted in :mod:`thermal_piml_ros.training.evaluation.bounds`)
holds, per model (and the checkpoint it was fitted for), a table of bounds on the
absolute error of each surface's minimum, maximum and mean temperature, per elapsed
time (horizon bin). Each bound is the split-conformal quantile of the residuals on a
calibration split held out from training (:func:`conformal_quantile`), at the file's
``coverage`` (0.9): on new data exchangeable with the calibration data, the error is
within the bound with probability at least ``coverage``.

Lookup (:meth:`BoundTable.at`): 0 at elapsed time 0 (the given state), linear between
the bins, and beyond the last bin extrapolated linearly with the last two bins' slope
(not measured there). Bounds are non-decreasing in elapsed time.

The table of a model is found by model name, checkpoint SHA-256 (a table fitted for
another checkpoint does not apply) and ``regime`` ('learned'; a 'fallback' answer
without its own table uses lf's).
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import hashlib
import math
import pathlib

import numpy as np

from thermal_piml_ros.common.safe_read import load_json, read_text
from thermal_piml_ros.models.names import LEARNED_MODELS

BOUNDS_FILE = 'error_bounds.json'
BOUNDS_FORMAT = 'thermal_piml_ros.error_bounds'
BOUNDS_VERSION = 1
DEFAULT_COVERAGE = 0.9
QUANTITIES = ('min', 'max', 'mean')      # the order of physics.embedded_model.batch_surface_stats
REGIMES = ('learned', 'fallback')
MAX_BOUNDS_BYTES = 8 * 1024 * 1024
NO_BOUNDS = 'no error bounds'


def conformal_rank(n: int, coverage: float) -> int:
    """
    Return k = ceil((n + 1) * coverage): the rank of the split-conformal quantile.

    The bound is the k-th smallest of n calibration residuals (k > n: no finite bound).
    """
    if not 0.0 < coverage < 1.0:
        raise ValueError(f'coverage must be within (0, 1), got {coverage!r}')
    return int(math.ceil((n + 1) * coverage - 1e-9))


def conformal_quantile(residuals, coverage: float = DEFAULT_COVERAGE) -> np.ndarray:
    """
    Return the split-conformal bound of ``residuals`` (n, ...) along axis 0.

    The k-th smallest |residual| with the finite-sample correction k = ceil((n + 1) *
    coverage), i.e. the empirical quantile at level k / n; inf where k > n (too few
    residuals for that coverage).
    """
    r = np.abs(np.asarray(residuals, float))
    n = r.shape[0]
    k = conformal_rank(n, coverage)
    if n == 0 or k > n:
        return np.full(r.shape[1:], np.inf)
    return np.sort(r, axis=0)[k - 1]


def file_sha256(path) -> str:
    """Return the SHA-256 (hex) of a file (a checkpoint)."""
    h = hashlib.sha256()
    with open(path, 'rb') as fh:
        for block in iter(lambda: fh.read(1 << 20), b''):
            h.update(block)
    return h.hexdigest()


@dataclass
class BoundTable:
    """
    One model's bounds.

    ``horizon_s`` (B,) increasing bins, s; ``bound_k`` (B, 3, S): bound on |error| of
    each surface's min / max / mean (:data:`QUANTITIES`) at each bin, K.
    """

    model: str
    source: str
    regime: str
    coverage: float
    horizon_s: np.ndarray
    bound_k: np.ndarray
    checkpoint: str = ''
    checkpoint_sha256: str = ''
    by_construction: bool = False

    def at(self, elapsed_s) -> np.ndarray:
        """
        Return the bounds (..., 3, S) at the elapsed times ``elapsed_s`` (scalar or (T,)), K.

        0 at 0 s, linear between bins, linear extrapolation past the last bin (slope of
        the last two bins, >= 0); non-decreasing in time.
        """
        t = np.asarray(elapsed_s, float)
        if not np.all(np.isfinite(t)) or np.any(t < 0):
            raise ValueError('error bounds: elapsed times must be finite and >= 0 s')
        x = np.concatenate([[0.0], self.horizon_s])
        y = np.concatenate([np.zeros((1,) + self.bound_k.shape[1:]), self.bound_k])
        flat = y.reshape(len(x), -1)
        tt = t.reshape(-1)
        # np.interp of every column at once (its formula: slope (t - x_j) + y_j)
        j = np.clip(np.searchsorted(x, tt, side='right') - 1, 0, len(x) - 2)
        out = (flat[j + 1] - flat[j]) / (x[j + 1] - x[j])[:, None] * (tt - x[j])[:, None] + \
            flat[j]
        out[tt == x[-1]] = flat[-1]
        slope = (flat[-1] - flat[-2]) / (x[-1] - x[-2])
        past = tt > x[-1]
        out[past] = flat[-1] + (tt[past, None] - x[-1]) * np.maximum(slope, 0.0)
        return out.reshape(t.shape + self.bound_k.shape[1:])

    def surface_bound(self, elapsed_s) -> np.ndarray:
        """Return the per-surface bound (..., S): the largest of the min / max / mean bounds."""
        return self.at(elapsed_s).max(axis=-2)


def _table(entry: dict, coverage: float, n_surfaces: int, where: str) -> BoundTable:
    try:
        h = np.asarray(entry['horizon_s'], float)
        b = np.asarray(entry['bound_K'], float)
        table = BoundTable(model=str(entry['model']), source=str(entry.get('source', '')),
                           regime=str(entry.get('regime', 'learned')), coverage=coverage,
                           horizon_s=h, bound_k=b, checkpoint=str(entry.get('checkpoint', '')),
                           checkpoint_sha256=str(entry.get('checkpoint_sha256', '')),
                           by_construction=bool(entry.get('by_construction', False)))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f'{where}: malformed entry ({type(exc).__name__}: {exc})') from None
    if h.ndim != 1 or len(h) < 2 or np.any(np.diff(h) <= 0) or h[0] <= 0 or \
            not np.all(np.isfinite(h)):
        raise ValueError(f'{where}: horizon_s must be at least 2 increasing times > 0 s')
    if b.shape != (len(h), len(QUANTITIES), n_surfaces):
        raise ValueError(f'{where}: bound_K has shape {b.shape}, expected '
                         f'{(len(h), len(QUANTITIES), n_surfaces)}')
    if not np.all(np.isfinite(b)) or np.any(b < 0) or np.any(np.diff(b, axis=0) < 0):
        raise ValueError(f'{where}: bound_K must be finite, >= 0 and non-decreasing in time')
    if table.regime not in REGIMES:
        raise ValueError(f'{where}: regime must be one of {", ".join(REGIMES)}')
    return table


class ErrorBounds:
    """The tables of one bounds file (see the module docstring)."""

    def __init__(self, meta: dict, tables: list):
        self.meta = meta
        self.tables = tables
        self.coverage = float(meta['coverage'])

    @classmethod
    def from_dict(cls, data, sc, where: str = 'error bounds') -> 'ErrorBounds':
        """Check ``data`` (the file's JSON) against the spacecraft ``sc``."""
        if not isinstance(data, dict) or data.get('format') != BOUNDS_FORMAT:
            raise ValueError(f'{where}: not an error bounds file (format {BOUNDS_FORMAT!r})')
        if data.get('version') != BOUNDS_VERSION:
            raise ValueError(f'{where}: version {data.get("version")!r}, expected '
                             f'{BOUNDS_VERSION}')
        sha = str(data.get('spacecraft_sha256', ''))
        if sha != sc.sha256:
            raise ValueError(f'{where}: made for another spacecraft (sha256 {sha[:12]}, not '
                             f'{sc.sha256[:12]})')
        if list(data.get('surface_names', [])) != list(sc.surface_names):
            raise ValueError(f'{where}: surface names differ from the spacecraft file')
        cov = data.get('coverage')
        if isinstance(cov, bool) or not isinstance(cov, (int, float)) or not 0 < cov < 1:
            raise ValueError(f'{where}: coverage must be a number within (0, 1)')
        entries = data.get('entries')
        if not isinstance(entries, list):
            raise ValueError(f'{where}: "entries" must be a list')
        tables = []
        for i, e in enumerate(entries):
            if not isinstance(e, dict):
                raise ValueError(f'{where}: entries[{i}] is not an object')
            tables.append(_table(e, float(cov), len(sc.surface_names), f'{where}: entries[{i}]'))
        return cls({k: v for k, v in data.items() if k != 'entries'}, tables)

    @classmethod
    def load(cls, path, sc) -> 'ErrorBounds':
        """Read and check a bounds file (ValueError / OSError with one line)."""
        text = read_text(path, 'error bounds file', MAX_BOUNDS_BYTES)
        return cls.from_dict(load_json(text, 'error bounds file'), sc, f'error bounds {path}')

    def find(self, model: str, checkpoint_sha256: str = '', regime: str = 'learned',
             source: str | None = None):
        """
        Return the table of ``model`` (None: none applies).

        Learned models match on the checkpoint's SHA-256; physics models (no checkpoint)
        prefer ``source`` (default 'python': the embedded HF truth). A 'fallback' answer
        with no table of its own gets lf's 'learned' table of the same source (truth) as
        the model's own table.
        """
        cands = [t for t in self.tables if t.model == model and t.regime == regime and
                 (not checkpoint_sha256 or t.checkpoint_sha256 == checkpoint_sha256)]
        if not cands and regime == 'fallback':
            own = self.find(model, checkpoint_sha256, 'learned', source)
            return self.find('lf', '', 'learned', own.source if own is not None else source)
        if not cands:
            return None
        prefer = source or 'python'
        cands.sort(key=lambda t: t.source != prefer)
        return cands[0]


class ServedBounds:
    """
    The tables of the models one process serves (the node, a CLI command).

    ``checkpoints``: learned model name -> the checkpoint path it serves (a table applies
    only to the checkpoint it was fitted for). ``bounds`` None: no bounds file, ``why``
    says why.
    """

    def __init__(self, bounds: ErrorBounds | None, checkpoints=None, why: str = ''):
        self.bounds = bounds
        self.why = why or ('' if bounds is not None else 'no bounds file')
        self.coverage = bounds.coverage if bounds is not None else math.nan
        self._sha = {}
        for name, path in dict(checkpoints or {}).items():
            try:
                self._sha[name] = file_sha256(path)
            except OSError:
                self._sha[name] = 'unreadable'
        # a request's bounds depend only on (model, horizon, regime): remembered
        self._lookup_one = functools.lru_cache(maxsize=256)(self._lookup_one_uncached)

    def table(self, model: str, regime: str = 'learned'):
        """Return the table of the answering ``model`` (learned: its checkpoint's) or None."""
        if self.bounds is None or (model in LEARNED_MODELS and model not in self._sha):
            return None
        return self.bounds.find(model, self._sha.get(model, ''), regime)

    def lookup(self, model: str, elapsed_s, regime: str = 'learned'):
        """
        Return (bounds (..., 3, S) K, coverage, note) for ``model`` at ``elapsed_s``.

        Without a table: (None, nan, 'no error bounds (why)').
        """
        if np.ndim(elapsed_s) == 0:
            return self._lookup_one(model, float(elapsed_s), regime)
        return self._lookup(model, elapsed_s, regime)

    def _lookup(self, model: str, elapsed_s, regime: str):
        table = self.table(model, regime)
        if table is None:
            why = self.why or f'none fitted for {model} with this checkpoint'
            return None, math.nan, f'{NO_BOUNDS} ({why})'
        return table.at(elapsed_s), table.coverage, ''

    def _lookup_one_uncached(self, model: str, elapsed_s: float, regime: str):
        """Serve :meth:`lookup` at one elapsed time (a request's horizon), read-only."""
        bounds, coverage, note = self._lookup(model, elapsed_s, regime)
        if bounds is not None:
            bounds.setflags(write=False)
        return bounds, coverage, note


def load_served_bounds(path, sc, checkpoints=None) -> ServedBounds:
    """
    Return the :class:`ServedBounds` of the bounds file ``path``.

    A missing file means no bounds; a file that cannot be used (other spacecraft,
    malformed) raises ValueError with one line.
    """
    p = pathlib.Path(path)
    if not p.exists():
        return ServedBounds(None, checkpoints, f'no bounds file {p.name} in {p.parent}')
    return ServedBounds(ErrorBounds.load(p, sc), checkpoints)


def bounds_path(checkpoint=None) -> pathlib.Path:
    """
    Return where the bounds file of a model is looked for.

    ``error_bounds.json`` in the folder of ``checkpoint`` (the models directory), else in
    the shipped models/.
    """
    from thermal_piml_ros.common.paths import shipped
    if checkpoint:
        return pathlib.Path(checkpoint).parent / BOUNDS_FILE
    return shipped('models', BOUNDS_FILE)


def with_floor_bounds(own, floor, elapsed_s, floor_from_s) -> np.ndarray:
    """
    Return the bounds (T, 3, S) of an answer the physics floor served from ``floor_from_s`` on.

    ``own``, ``floor``: the model's and the floor's (lf's) bounds at ``elapsed_s`` (T,). From
    ``floor_from_s`` on, the larger of the two: the floor's errors stay in the state the
    later segments start from. ``floor_from_s`` None: ``own``.
    """
    if floor_from_s is None:
        return own
    later = np.asarray(elapsed_s, float) >= floor_from_s
    return np.where(later[:, None, None], np.maximum(own, floor), own)


def bound_fields(bounds, coverage: float, note: str) -> dict:
    """
    Return the bound keys of the CLI JSON (``predict``: bounds (3, S); ``forecast``: (T, 3, S)).

    ``surface_error_bound_K``: per surface the largest of the min / max / mean bounds;
    ``surface_{min,max,mean}_error_bound_K`` the three; ``coverage`` the stated coverage;
    ``error_bounds`` 'ok' or the reason there are none (then the lists are empty and
    ``coverage`` null).
    """
    if bounds is None:
        return {'surface_error_bound_K': [], 'surface_min_error_bound_K': [],
                'surface_max_error_bound_K': [], 'surface_mean_error_bound_K': [],
                'coverage': None, 'error_bounds': note or NO_BOUNDS}
    b = np.asarray(bounds, float)
    out = {'surface_error_bound_K': b.max(axis=-2).tolist()}
    for k, q in enumerate(QUANTITIES):
        out[f'surface_{q}_error_bound_K'] = b[..., k, :].tolist()
    out.update(coverage=float(coverage), error_bounds='ok')
    return out
