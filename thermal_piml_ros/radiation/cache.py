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
Cached view factors and orbit loads: the API the solver, the node and the training use.

* :func:`view_factors` -- Monte Carlo view factors of the dense mesh
  (:mod:`thermal_piml_ros.radiation.view_factors`), :class:`ViewFactorData`.
* :func:`orbit_loads` -- absorbed loads per dense node around one orbit
  (:mod:`thermal_piml_ros.radiation.environment_loads`), :class:`OrbitLoads`.
* :func:`loads_at` -- the loads at one orbit position, fast after the first call
  for a given beta (a ROS node calls it per request).
* :func:`exact_table`, :func:`table_on_disk`, :func:`set_table_provider`,
  :func:`set_memory_limit`, :func:`memory_usage` -- what :mod:`.beta_grid` builds on.
* :func:`orbit_period_s` -- the Keplerian period of the circular orbit.

Loads come from a per-beta table at ``TABLE_STEP_DEG`` (1 deg) resolution of
the sunlit direct solar and the albedo loads (both continuous in the orbit
angle), interpolated linearly in angle; the eclipse is evaluated exactly at the
requested angle and switches the direct solar off. :func:`orbit_loads` and
:func:`loads_at` share that table, so a ROS node and the training data see the
same loads; at whole degrees the values are the table's own (no interpolation).

Loads tables are kept in memory in a least-recently-used cache capped in bytes
(:func:`set_memory_limit`, default ``MEMORY_BYTES``); every miss (disk load,
computation) is logged (``logging``, logger ``thermal_piml_ros.radiation.cache``) with
its cost. A *table provider* (:func:`set_table_provider`; the beta grid of
:mod:`.beta_grid`) may serve the betas it covers instead of a per-beta computation.

Everything is cached in memory and on disk, in ``$THERMAL_PIML_CACHE``
(default ``~/.cache/thermal_piml_ros``), as ``.npz`` files written atomically.
A file's key is the sha256 of what the result depends on: the geometry (surfaces,
dense node count) and environment, plus the optics for the loads tables, the
settings and ``CACHE_VERSION`` -- so editing only material properties other than
the optics, or the solver settings, keeps the cached view factors. An unreadable
cache file is recomputed, an unwritable cache directory only costs a warning.
"""
from __future__ import annotations

import collections
import dataclasses
from dataclasses import dataclass
import hashlib
import json
import logging
import math
import pathlib
import threading
import time
import warnings

import numpy as np

from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.paths import cache_dir
from thermal_piml_ros.common.validation import check_beta
from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.geometry.spacecraft import Environment, Spacecraft
from thermal_piml_ros.radiation.view_factors import DEFAULT_RAYS, ViewFactorData

CACHE_ENV = 'THERMAL_PIML_CACHE'
CACHE_VERSION = 2
TABLE_STEP_DEG = 1.0
MEMORY_BYTES = 256 << 20         # default cap of the in-memory loads tables (4.8 MB each)

log = logging.getLogger(__name__)
_LOCK = threading.RLock()        # view factors: one computation at a time
_MEM_LOCK = threading.Lock()     # guards _TABLES, _PENDING, _MEMORY (held for microseconds)
_VF: dict = {}
_TABLES: collections.OrderedDict = collections.OrderedDict()   # LRU: oldest first
_PENDING: dict = {}              # table key -> threading.Event while one thread builds it
_PROVIDERS: dict = {}            # (sc, n_rays, seed) -> provider(beta) -> table or None
_MEMORY = {'limit': MEMORY_BYTES, 'bytes': 0}
last_status: dict = {}           # 'view_factors' / 'loads': 'memory' | 'disk' | 'computed'


# ----------------------------------------------------------------------------- keys & files

def _geometry(sc: Spacecraft) -> dict:
    # Geometry only: editing materials or solver settings keeps the cached view factors.
    return {'dense': sc.node_limits.dense,
            'surfaces': [dataclasses.asdict(s) for s in sc.surfaces],
            'environment': dataclasses.asdict(sc.environment)}


def _key(kind: str, **parts) -> str:
    text = json.dumps({'kind': kind, 'version': CACHE_VERSION, **parts}, sort_keys=True,
                      default=float)
    return hashlib.sha256(text.encode()).hexdigest()


def _vf_key(sc: Spacecraft, n_rays: int, seed: int) -> str:
    return _key('view_factors', geometry=_geometry(sc), n_rays=n_rays, seed=seed)


def _table_key(sc: Spacecraft, beta: float, n_rays: int, seed: int) -> str:
    optics = {s.name: [sc.material_of(s).absorptivity, sc.material_of(s).emissivity]
              for s in sc.surfaces}
    return _key('loads_table', geometry=_geometry(sc), optics=optics, beta=beta,
                step=TABLE_STEP_DEG, vf=_vf_key(sc, n_rays, seed))


def _load(path: pathlib.Path):
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, EOFError) as exc:   # corrupt: recompute
        warnings.warn(f'ignoring unreadable cache file {path}: {exc}', RuntimeWarning)
        return None


def _save(path: pathlib.Path, arrays: dict) -> None:
    try:
        with atomic_path(path) as tmp:
            with open(tmp, 'wb') as f:
                np.savez(f, **arrays)
    except OSError as exc:
        warnings.warn(f'could not write the cache file {path}: {exc}', RuntimeWarning)


def _check_settings(n_rays, seed):
    n_rays = DEFAULT_RAYS if n_rays is None else int(n_rays)
    if n_rays < 1:
        raise ValueError(f'n_rays must be >= 1, got {n_rays}')
    seed = int(seed)
    if seed < 0:
        raise ValueError(f'seed must be >= 0, got {seed}')
    return n_rays, seed


def _check_beta(beta_deg) -> float:
    return round(check_beta(beta_deg, 'beta'), 9)


# ----------------------------------------------------------------------------- view factors

_VF_FIELDS = ('F', 'F_space', 'A_rad', 'F_earth', 'earth_weights', 'earth_normals', 'F_blocked')
_VF_SCALARS = ('stderr_max', 'stderr_rms', 'reciprocity_error')


def _vf_from(z: dict | None, n_nodes: int) -> ViewFactorData | None:
    """Return the ViewFactorData of a cache file's arrays; None if missing, stale or malformed."""
    if z is None:
        return None
    try:
        vf = ViewFactorData(**{k: z[k] for k in _VF_FIELDS},
                            **{k: float(z[k]) for k in _VF_SCALARS},
                            n_rays=int(z['n_rays']), seed=int(z['seed']))
    except (KeyError, TypeError, ValueError):
        return None
    return vf if vf.F.shape == (n_nodes, n_nodes) else None


def view_factors(sc: Spacecraft, n_rays: int | None = None, seed: int = 0,
                 progress: bool = False) -> ViewFactorData:
    """
    Return the dense-mesh view factors of ``sc``, cached in memory and on disk.

    ``n_rays`` per node, default :data:`~.view_factors.DEFAULT_RAYS`.
    """
    n_rays, seed = _check_settings(n_rays, seed)
    key = _vf_key(sc, n_rays, seed)
    if key in _VF:
        last_status['view_factors'] = 'memory'
        return _VF[key]
    with _LOCK:
        if key in _VF:
            last_status['view_factors'] = 'memory'
            return _VF[key]
        path = cache_dir() / f'viewfactors-{key[:40]}.npz'
        vf = _vf_from(_load(path), sc.n_dense)
        if vf is not None:
            last_status['view_factors'] = 'disk'
        else:
            from thermal_piml_ros.radiation.view_factors import compute_view_factors
            vf = compute_view_factors(sc, n_rays=n_rays, seed=seed, progress=progress)
            _save(path, {k: getattr(vf, k) for k in _VF_FIELDS + _VF_SCALARS + ('n_rays', 'seed')})
            last_status['view_factors'] = 'computed'
        _VF[key] = vf
        return vf


# ----------------------------------------------------------------------------- orbit loads

@dataclass(frozen=True, eq=False)
class OrbitLoads:
    """
    Absorbed loads at M orbit positions for one beta; N dense nodes (SPEC section 4).

    orbit_angle_deg (M,): as requested (0 = orbit noon, eclipse centred at 180).
    time_s (M,): orbit_angle_deg / 360 * period_s.
    eclipse (M,) bool: inside the Earth's cylindrical shadow.
    loads_W (M, N): total absorbed power per node, W (= solar + albedo + Earth IR).
    view_factors_earth (M, N): view factor to the Earth (constant: nadir pointing; a
      read-only broadcast view).
    sun_body (M, 3): unit sun vector, body frame.
    period_s: orbit period, s.  beta_deg: the beta angle.
    solar_W, albedo_W (M, N); earth_ir_W (N,): the components, W.
    """

    orbit_angle_deg: np.ndarray
    time_s: np.ndarray
    eclipse: np.ndarray
    loads_W: np.ndarray
    view_factors_earth: np.ndarray
    sun_body: np.ndarray
    period_s: float
    beta_deg: float = 0.0
    solar_W: np.ndarray | None = None
    albedo_W: np.ndarray | None = None
    earth_ir_W: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class _Table:
    solar_sunlit: np.ndarray     # (K + 1, N) at angles 0, step, ..., 360
    albedo: np.ndarray           # (K + 1, N)
    earth_ir: np.ndarray         # (N,)
    f_earth: np.ndarray          # (N,)
    env: Environment
    beta: float

    @property
    def nbytes(self) -> int:
        return sum(getattr(self, k).nbytes for k in _TABLE_FIELDS)

    def interpolate(self, angles: np.ndarray):
        """(sunlit solar (M, N), albedo (M, N)) at the orbit angles (M,), deg."""
        pos = np.mod(angles, 360.0) / TABLE_STEP_DEG
        i = np.clip(np.floor(pos).astype(int), 0, len(self.albedo) - 2)
        return self._lerp(i, (pos - i)[:, None])

    def at_angle(self, theta: float):
        """(sunlit solar (N,), albedo (N,)) at one angle in [0, 360): :meth:`interpolate`'s."""
        pos = theta / TABLE_STEP_DEG
        i = min(max(math.floor(pos), 0), len(self.albedo) - 2)
        return self._lerp(i, pos - i)

    def _lerp(self, i, w):
        return ((1.0 - w) * self.solar_sunlit[i] + w * self.solar_sunlit[i + 1],
                (1.0 - w) * self.albedo[i] + w * self.albedo[i + 1])


_TABLE_FIELDS = ('solar_sunlit', 'albedo', 'earth_ir', 'f_earth')


def _table_bytes(table) -> int:
    return int(getattr(table, 'nbytes', 0))


def set_memory_limit(max_bytes: int) -> None:
    """Cap the in-memory loads tables at ``max_bytes`` (least recently used go first)."""
    max_bytes = int(max_bytes)
    if max_bytes < 0:
        raise ValueError(f'the loads cache limit must be >= 0 bytes, got {max_bytes}')
    with _MEM_LOCK:
        _MEMORY['limit'] = max_bytes
        _evict()


def memory_usage() -> tuple:
    """(tables, bytes) held in memory by the loads cache."""
    with _MEM_LOCK:
        return len(_TABLES), _MEMORY['bytes']


def _evict() -> None:
    while _TABLES and _MEMORY['bytes'] > _MEMORY['limit']:
        _, old = _TABLES.popitem(last=False)
        _MEMORY['bytes'] -= _table_bytes(old)


def _remember(mem, table) -> None:
    with _MEM_LOCK:
        if mem not in _TABLES:
            _TABLES[mem] = table
            _MEMORY['bytes'] += _table_bytes(table)
        _TABLES.move_to_end(mem)
        _evict()


def _cached(mem):
    with _MEM_LOCK:
        table = _TABLES.get(mem)
        if table is not None:
            _TABLES.move_to_end(mem)
        return table


def set_table_provider(sc: Spacecraft, provider, n_rays: int | None = None,
                       seed: int = 0) -> None:
    """
    Serve the loads tables of ``sc`` through ``provider(beta) -> table | None``.

    None from the provider: the exact per-beta table. ``provider=None`` removes it.
    """
    key = (sc, *_check_settings(n_rays, seed))
    if provider is None:
        _PROVIDERS.pop(key, None)
    else:
        _PROVIDERS[key] = provider


def exact_table(sc: Spacecraft, beta: float, n_rays: int | None = None, seed: int = 0,
                progress: bool = False) -> _Table:
    """Return the per-beta table of ``beta`` itself (memory, disk or computed; no provider)."""
    return _table(sc, _check_beta(beta), *_check_settings(n_rays, seed), progress,
                  use_provider=False)


def table_on_disk(sc: Spacecraft, beta: float, n_rays: int | None = None,
                  seed: int = 0) -> bool:
    """Whether the per-beta table of ``beta`` is in the disk cache (or in memory)."""
    n_rays, seed = _check_settings(n_rays, seed)
    beta = _check_beta(beta)
    if (sc, beta, n_rays, seed) in _TABLES:
        return True
    return (cache_dir() / f'loads-{_table_key(sc, beta, n_rays, seed)[:40]}.npz').is_file()


def _table(sc: Spacecraft, beta: float, n_rays: int, seed: int, progress: bool,
           use_provider: bool = True):
    if use_provider:
        provider = _PROVIDERS.get((sc, n_rays, seed))
        if provider is not None:
            table = provider(beta)
            if table is not None:
                last_status['loads'] = 'provider'
                return table
    mem = (sc, beta, n_rays, seed)
    while True:
        table = _cached(mem)
        if table is not None:
            last_status['loads'] = 'memory'
            return table
        with _MEM_LOCK:
            event = _PENDING.get(mem)
            owner = event is None
            if owner:
                event = _PENDING[mem] = threading.Event()
        if owner:
            break
        event.wait()             # another thread builds this table; others do not wait
    try:
        t0 = time.perf_counter()
        table, how = _build_table(sc, beta, n_rays, seed, progress)
        _remember(mem, table)
        last_status['loads'] = how
        n, used = memory_usage()
        log.info('orbit loads of %s at beta %g deg: %s in %.0f ms (%.1f MB; cache %d tables, '
                 '%.0f of %.0f MB)', sc.name, beta, how, 1e3 * (time.perf_counter() - t0),
                 _table_bytes(table) / 1e6, n, used / 1e6, _MEMORY['limit'] / 1e6)
        return table
    finally:
        with _MEM_LOCK:
            _PENDING.pop(mem, None)
        event.set()


def _build_table(sc: Spacecraft, beta: float, n_rays: int, seed: int, progress: bool):
    """(table, 'disk' | 'computed') of one beta, from the disk cache or computed and saved."""
    key = _table_key(sc, beta, n_rays, seed)
    path = cache_dir() / f'loads-{key[:40]}.npz'
    z = _load(path)
    n = int(round(360.0 / TABLE_STEP_DEG))
    if z is not None and all(k in z for k in _TABLE_FIELDS) and \
            z['albedo'].shape == z['solar_sunlit'].shape == (n + 1, sc.n_dense):
        how = 'disk'
    else:
        from thermal_piml_ros.radiation.environment_loads import load_components
        vf = view_factors(sc, n_rays, seed, progress)
        c = load_components(sc, vf, beta, np.arange(n) * TABLE_STEP_DEG)
        z = {'solar_sunlit': np.concatenate([c.solar_sunlit, c.solar_sunlit[:1]]),
             'albedo': np.concatenate([c.albedo, c.albedo[:1]]),
             'earth_ir': c.earth_ir, 'f_earth': vf.F_earth}
        _save(path, z)
        how = 'computed'
    table = _Table(solar_sunlit=z['solar_sunlit'], albedo=z['albedo'], earth_ir=z['earth_ir'],
                   f_earth=z['f_earth'], env=sc.environment, beta=beta)
    return table, how


def _angles(orbit_angle_deg) -> np.ndarray:
    a = np.atleast_1d(np.asarray(orbit_angle_deg, float)).ravel()
    if not np.isfinite(a).all():
        raise ValueError('orbit angles must be finite')
    return a


def orbit_loads(sc: Spacecraft, beta_deg: float, orbit_angle_deg, n_rays: int | None = None,
                seed: int = 0, progress: bool = False) -> OrbitLoads:
    """Absorbed loads of every dense node at the orbit angles (M,) in degrees for one beta."""
    beta = _check_beta(beta_deg)
    n_rays, seed = _check_settings(n_rays, seed)
    angles = _angles(orbit_angle_deg)
    table = _table(sc, beta, n_rays, seed, progress)
    eclipse = orbit.in_eclipse(sc.environment, beta, angles)
    solar, albedo = table.interpolate(angles)
    solar = np.where(eclipse[:, None], 0.0, solar)
    return OrbitLoads(
        orbit_angle_deg=angles, time_s=orbit.time_s(sc.environment, angles), eclipse=eclipse,
        loads_W=solar + albedo + table.earth_ir[None, :],
        view_factors_earth=np.broadcast_to(table.f_earth, solar.shape),
        sun_body=orbit.sun_body(beta, angles), period_s=orbit_period_s(sc.environment),
        beta_deg=beta, solar_W=solar, albedo_W=albedo, earth_ir_W=table.earth_ir)


def loads_at(sc: Spacecraft, beta_deg: float, orbit_angle_deg: float,
             n_rays: int | None = None, seed: int = 0):
    """
    Return (loads_W (N,), in_eclipse) at one orbit position.

    Microseconds once the table of this beta (or the provider's tables covering it) is in
    memory.
    """
    beta = _check_beta(beta_deg)
    angle = float(orbit_angle_deg)
    if not math.isfinite(angle):
        raise ValueError(f'orbit angle must be finite, got {orbit_angle_deg!r}')
    table = _table(sc, beta, *_check_settings(n_rays, seed), False)
    theta = angle % 360.0
    eclipse = bool(orbit.in_eclipse(sc.environment, beta, theta)[0])
    solar, albedo = table.at_angle(theta)
    loads = albedo + table.earth_ir
    if not eclipse:
        loads = loads + solar
    return loads, eclipse


def clear_memory_cache() -> None:
    """Forget the in-memory caches (the disk cache stays)."""
    with _LOCK, _MEM_LOCK:
        _VF.clear()
        _TABLES.clear()
        _MEMORY['bytes'] = 0
        _PROVIDERS.clear()
        last_status.clear()
