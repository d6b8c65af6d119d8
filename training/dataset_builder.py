"""Samples from bag recordings and Thermal Desktop exports (the ``dataset`` command's work).

A sample is (T0: dense temperatures at time t, Q: dense loads at t, T_target: dense
temperatures at t + horizon) with its orbit number, beta, orbit angle and time
(:mod:`thermal_piml_ros.training.dataset_format`). Even orbit numbers are the training split, odd
ones the held-out split.

* **Bags** (source ``python``): every record spaced ``cadence`` apart (a stride of
  ``round(cadence / record cadence)`` records) gives T0 = the recorded
  temperatures and Q = the recorded loads; the target is the embedded HF solver
  run for the horizon from T0 with Q held constant (one batched
  :meth:`PhysicsSolver.solve` over all samples).
* **TD exports** (source ``td``): sample times ``t_first + k cadence`` with
  ``t + horizon <= t_last``; T0 and the target are the export's own temperatures at
  t and t + horizon (rows where they fall on rows, else monotone cubic (PCHIP)
  interpolation between rows); Q = the export's ``Q`` columns at t (linear between
  rows) if present, else the orbit loads at the sample's orbit angle.
  Orbit number, beta and time origin come from ``cases.yaml`` in the export
  directory (written by ``reference``) or, without it, from file names like
  ``orbit_003_beta_6.00.csv``.
"""
from __future__ import annotations

import math
import pathlib
import re
from dataclasses import dataclass

import numpy as np

from thermal_piml_ros.common.safe_read import load_yaml, read_text
from thermal_piml_ros.common.validation import check_beta
from thermal_piml_ros.geometry.orbit import orbit_period_s
from thermal_piml_ros.physics.physical_bounds import (check_loads, check_temperatures,
                                                      physical_bounds)
from thermal_piml_ros.training.dataset_format import Dataset

BATCH = 256


class DatasetError(ValueError):
    """Bad input for a dataset (one-line message)."""


@dataclass
class Samples:
    T0: np.ndarray
    Q: np.ndarray
    T_target: np.ndarray | None
    orbit: np.ndarray
    beta_deg: np.ndarray
    orbit_angle_deg: np.ndarray
    time_s: np.ndarray
    source: str

    def __len__(self) -> int:
        return len(self.T0)


def _empty(n: int, source: str) -> Samples:
    z = np.zeros((0, n))
    e = np.zeros(0)
    return Samples(z, z, z, e.astype(int), e, e, e, source)


# ----------------------------------------------------------------------------- bags

def read_bags(bag_dir, sc, calibration: bool = False) -> list:
    """Every bag under ``bag_dir``, checked against ``sc``; sorted by orbit number
    (``calibration``: the spacecraft hash may differ, the surfaces may not)."""
    from thermal_piml_ros.training.bags import list_bags, read_orbit_bag
    paths = list_bags(bag_dir)
    if not paths:
        raise DatasetError(f'bag directory {bag_dir}: no rosbag2 bags in it')
    recs = []
    for p in paths:
        rec = read_orbit_bag(p, n_dense=sc.n_dense)
        sha = rec.custom.get('spacecraft_sha256')
        if sha and sha != sc.sha256 and not calibration:
            raise DatasetError(f'bag {p}: recorded for spacecraft '
                               f'{rec.custom.get("spacecraft_name", "?")} ({sha[:12]}), not '
                               f'{sc.name} ({sc.sha256[:12]}); pass the matching --spacecraft')
        if rec.surface_names and list(rec.surface_names) != sc.surface_names:
            raise DatasetError(f'bag {p}: surfaces {",".join(rec.surface_names[:3])}... do not '
                               f'match the spacecraft\'s')
        if len(rec) < 1:
            raise DatasetError(f'bag {p}: no records')
        check_recording_ranges(rec, sc, f'bag {p}')
        recs.append((rec.orbit_number, str(p), rec))
    seen = {}
    for number, p, _ in recs:
        if number in seen:
            raise DatasetError(f'bags {seen[number]} and {p} both hold orbit {number}')
        seen[number] = p
    return [r for _, _, r in sorted(recs, key=lambda x: (x[0], x[1]))]


TOPIC_T, TOPIC_Q = '/thermal/temperatures', '/thermal/loads'     # as in training.bags


def check_recording_ranges(rec, sc, where: str) -> None:
    """A bag's temperatures and loads within the spacecraft's physical bounds and its beta
    within [-90, 90] deg, else :class:`DatasetError` naming the bag, the record and the node."""
    try:
        check_beta(rec.beta_deg, 'beta_deg')
    except ValueError as exc:
        raise DatasetError(f'{where}: {exc}') from None
    for arr, check, what in ((rec.temperatures_k, check_temperatures, TOPIC_T),
                             (rec.loads_w, check_loads, TOPIC_Q)):
        for r, row in enumerate(np.asarray(arr, float)):
            try:
                check(what, row, sc)
            except ValueError as exc:
                raise DatasetError(f'{where}: record {r + 1}: {exc}') from None


def bag_samples(recordings: list, cadence_s: float, n_dense: int) -> Samples:
    parts = []
    for rec in recordings:
        step = float(np.median(np.diff(rec.time_s))) if len(rec) > 1 else cadence_s
        stride = max(1, int(round(cadence_s / step))) if step > 0 else 1
        idx = np.arange(0, len(rec), stride)
        parts.append((rec.temperatures_k[idx], rec.loads_w[idx],
                      np.full(len(idx), rec.orbit_number), np.full(len(idx), rec.beta_deg),
                      rec.orbit_angle_deg[idx], rec.time_s[idx]))
    if not parts:
        return _empty(n_dense, 'python')
    cat = [np.concatenate([p[i] for p in parts]) for i in range(6)]
    return Samples(T0=cat[0], Q=cat[1], T_target=None, orbit=cat[2].astype(int),
                   beta_deg=cat[3].astype(float), orbit_angle_deg=cat[4], time_s=cat[5],
                   source='python')


def hf_targets(hf, T0: np.ndarray, Q: np.ndarray, horizon_s: float, progress=None) -> np.ndarray:
    """The HF solver from T0 with Q held for the horizon, batched (B, N) -> (B, N)."""
    nod = hf.sc.dense_nodalization
    out = np.empty_like(T0)
    for a in range(0, len(T0), BATCH):
        b = min(len(T0), a + BATCH)
        out[a:b] = hf.solve(T0[a:b], Q[a:b], nod, horizon_s=horizon_s, layout='fixed')
        if progress is not None:
            progress(b - a)
    return out


# ----------------------------------------------------------------------------- TD exports

CASE_FILE = 'cases.yaml'
NAME_ORBIT = re.compile(r'orbit[_-]?(\d+)', re.I)
NAME_BETA = re.compile(r'beta[_-]?(-?\d+(?:\.\d+)?)', re.I)


@dataclass
class TDCase:
    path: pathlib.Path
    orbit: int
    beta_deg: float
    orbit_start_time_s: float | None = None
    orbit_angle_at_start_deg: float = 0.0
    period_s: float | None = None


@dataclass
class TDSource:
    cases: list
    node_map_path: pathlib.Path
    unit: str | None
    synthetic: bool
    manifest: dict


def _num(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(float(value)):
        raise DatasetError(f'{what}: must be a number, got {value!r}')
    return float(value)


def _beta(value, what: str) -> float:
    try:
        return check_beta(_num(value, what), what)
    except DatasetError:
        raise
    except ValueError as exc:
        raise DatasetError(str(exc)) from None


def td_source(td_dir, node_map=None) -> TDSource:
    """The exports of a directory: from its ``cases.yaml`` manifest, else from the names."""
    d = pathlib.Path(td_dir)
    if not d.is_dir():
        raise DatasetError(f'TD directory {d}: does not exist')
    manifest_path = d / CASE_FILE
    manifest = {}
    cases = []
    if manifest_path.is_file():
        manifest = load_yaml(read_text(manifest_path, 'TD manifest', error=DatasetError),
                             str(manifest_path), error=DatasetError) or {}
        if not isinstance(manifest, dict) or not isinstance(manifest.get('cases'), list):
            raise DatasetError(f'{manifest_path}: needs a "cases" list')
        for i, c in enumerate(manifest['cases']):
            where = f'{manifest_path}: cases[{i}]'
            if not isinstance(c, dict) or 'file' not in c:
                raise DatasetError(f'{where}: needs file, orbit and beta_deg')
            for k in ('orbit', 'beta_deg'):
                if k not in c:
                    raise DatasetError(f'{where} ({c["file"]}): missing {k}')
            if isinstance(c['orbit'], bool) or not isinstance(c['orbit'], int) or c['orbit'] < 0:
                raise DatasetError(f'{where}: orbit must be an integer >= 0')
            p = d / str(c['file'])
            if not p.is_file():
                raise DatasetError(f'{where}: file {p} does not exist')
            cases.append(TDCase(
                path=p, orbit=int(c['orbit']), beta_deg=_beta(c['beta_deg'], f'{where}.beta_deg'),
                orbit_start_time_s=(None if c.get('orbit_start_time_s') is None
                                    else _num(c['orbit_start_time_s'], where)),
                orbit_angle_at_start_deg=_num(c.get('orbit_angle_at_start_deg', 0.0), where),
                period_s=None if c.get('period_s') is None else _num(c['period_s'], where)))
    else:
        for p in sorted(d.glob('*.csv')):
            mo, mb = NAME_ORBIT.search(p.stem), NAME_BETA.search(p.stem)
            if not (mo and mb):
                raise DatasetError(f'TD export {p}: cannot tell its orbit and beta (name it like '
                                   f'orbit_003_beta_6.00.csv or add a {CASE_FILE})')
            cases.append(TDCase(path=p, orbit=int(mo.group(1)),
                                beta_deg=_beta(float(mb.group(1)), f'TD export {p}: beta')))
    if not cases:
        raise DatasetError(f'TD directory {d}: no CSV exports in it')
    seen = {}
    for c in cases:
        if c.orbit in seen:
            raise DatasetError(f'TD exports {seen[c.orbit]} and {c.path.name} both hold orbit '
                               f'{c.orbit}')
        seen[c.orbit] = c.path.name
    default_map = d / str(manifest.get('node_map', 'node_map.yaml'))
    nm = pathlib.Path(node_map) if node_map else default_map
    if not nm.is_file():
        raise DatasetError(f'node map {nm}: does not exist (give --node-map FILE)')
    return TDSource(cases=sorted(cases, key=lambda c: c.orbit), node_map_path=nm,
                    unit=manifest.get('temperature_unit'), synthetic=bool(
                        manifest.get('synthetic', False)), manifest=manifest)


def _at_times(times: np.ndarray, values: np.ndarray, t: np.ndarray, kind: str) -> np.ndarray:
    """values (R, N) at times t: exact on rows, else PCHIP ('cubic') or linear between rows."""
    from scipy.interpolate import PchipInterpolator
    out = np.empty((len(t), values.shape[1]))
    pos = np.searchsorted(times, t)
    on_row = np.zeros(len(t), bool)
    for k, (ti, p) in enumerate(zip(t, pos)):
        for q in (p - 1, p):
            if 0 <= q < len(times) and abs(times[q] - ti) <= 1e-6 * max(1.0, abs(ti)):
                out[k] = values[q]
                on_row[k] = True
                break
    rest = ~on_row
    if rest.any():
        if kind == 'cubic' and len(times) > 2:
            out[rest] = PchipInterpolator(times, values, axis=0)(t[rest])
        else:
            idx = np.clip(pos[rest], 1, len(times) - 1)
            w = ((t[rest] - times[idx - 1]) / (times[idx] - times[idx - 1]))[:, None]
            out[rest] = (1 - w) * values[idx - 1] + w * values[idx]
    return out


def check_export_ranges(export, dense, node_map, unit: str, sc) -> None:
    """An export's mapped temperatures and heat rates within the spacecraft's physical
    bounds (:mod:`thermal_piml_ros.physics.physical_bounds`), else :class:`DatasetError`
    naming the file, the row and the column (a cell of 1e6 C is not a spacecraft)."""
    b = physical_bounds(sc)
    name = export.path or 'export'
    checks = [('T', dense.temperatures_k, (dense.temperatures_k < b.min_k)
               | (dense.temperatures_k > b.max_k),
               f'outside the physical bounds {b.describe()}')]
    if dense.loads_w is not None:
        checks.append(('Q', dense.loads_w, (dense.loads_w < 0) | (dense.loads_w > b.max_loads_w),
                       'outside [0, the power the node radiates at '
                       f'{b.max_k:.0f} K]'))
    for kind, values, bad, why in checks:
        if not bad.any():
            continue
        r, g = (int(x) for x in np.argwhere(bad)[0])
        key = node_map.keys[int(np.flatnonzero(node_map.dense_index == g)[0])]
        column = export.node_columns(kind)[key]
        raw = float(export.values[column][r])
        shown = (f'{raw:g} {unit} ({values[r, g]:.6g} K)' if kind == 'T' and unit != 'K'
                 else f'{raw:g} {"K" if kind == "T" else "W"}')
        limit = f' (bound {b.max_loads_w[g]:.3g} W)' if kind == 'Q' else ''
        raise DatasetError(f'{name}: row {r + 1}, column {column!r} (dense node {g}): {shown} '
                           f'is {why}{limit}')


def td_samples(src: TDSource, sc, cadence_s: float, horizon_s: float, unit: str | None = None,
               progress=None, calibration: bool = False) -> Samples:
    """Samples of every export at ``cadence_s``, targets one horizon later.

    ``calibration=True`` (``thermal-piml calibrate``): the exports may come from another
    version of the same geometry (their spacecraft hash is not compared; the node map
    still is), the node map may cover only some nodes (their values are NaN elsewhere)
    and loads missing from the export come from the spacecraft file.
    """
    from thermal_piml_ros.radiation import cache as precompute
    from thermal_piml_ros.training.td_csv import read_td_csv
    from thermal_piml_ros.training.td_node_map import export_dense, load_node_map
    sha = src.manifest.get('spacecraft_sha256')
    if sha and sha != sc.sha256 and not calibration:
        raise DatasetError(f'TD exports {src.cases[0].path.parent}: made for spacecraft '
                           f'{src.manifest.get("spacecraft_name", "?")} ({str(sha)[:12]}), not '
                           f'{sc.name} ({sc.sha256[:12]}); pass the matching --spacecraft')
    node_map = load_node_map(src.node_map_path, sc, partial=calibration)
    unit = unit or node_map.temperature_unit or src.unit or 'C'
    period_default = orbit_period_s(sc.environment)
    parts = []
    for case in src.cases:
        export = read_td_csv(case.path)
        dense = export_dense(export, node_map, unit)
        check_export_ranges(export, dense, node_map, unit, sc)
        t = dense.times_s
        if t[-1] - t[0] < horizon_s - 1e-9:
            raise DatasetError(f'TD export {case.path}: covers {t[-1] - t[0]:g} s, less than '
                               f'the horizon {horizon_s:g} s (no target rows)')
        n = int(math.floor((t[-1] - horizon_s - t[0]) / cadence_s + 1e-9)) + 1
        s = t[0] + cadence_s * np.arange(n)
        T0 = _at_times(t, dense.temperatures_k, s, 'cubic')
        Tt = _at_times(t, dense.temperatures_k, s + horizon_s, 'cubic')
        t_start = t[0] if case.orbit_start_time_s is None else case.orbit_start_time_s
        period = case.period_s or period_default
        angles = np.mod(case.orbit_angle_at_start_deg + 360.0 * (s - t_start) / period, 360.0)
        if dense.loads_w is not None:
            Q = _at_times(t, dense.loads_w, s, 'linear')
        else:
            Q = np.asarray(precompute.orbit_loads(sc, case.beta_deg, angles).loads_W, float)
        if calibration and np.isnan(Q).any():
            Q = np.where(np.isnan(Q), np.asarray(
                precompute.orbit_loads(sc, case.beta_deg, angles).loads_W, float), Q)
        parts.append((T0, Q, Tt, np.full(n, case.orbit), np.full(n, case.beta_deg), angles,
                      s - t_start))
        if progress is not None:
            progress(1)
    cat = [np.concatenate([p[i] for p in parts]) for i in range(7)]
    return Samples(T0=cat[0], Q=cat[1], T_target=cat[2], orbit=cat[3].astype(int),
                   beta_deg=cat[4].astype(float), orbit_angle_deg=cat[5], time_s=cat[6],
                   source='td')


# ----------------------------------------------------------------------------- dataset

def to_dataset(parts: list, meta: dict) -> Dataset:
    parts = [p for p in parts if len(p)]
    if not parts:
        raise DatasetError('no samples')

    def cat(name):
        return np.concatenate([getattr(p, name) for p in parts])

    return Dataset(T0=cat('T0'), Q=cat('Q'), T_target=cat('T_target'), orbit=cat('orbit'),
                   beta_deg=cat('beta_deg'), orbit_angle_deg=cat('orbit_angle_deg'),
                   time_s=cat('time_s'),
                   source=np.concatenate([np.full(len(p), p.source, dtype='U16')
                                          for p in parts]), meta=meta)
