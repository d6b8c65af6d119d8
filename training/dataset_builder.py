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
Samples from bag recordings and Thermal Desktop exports (the ``dataset`` command's work).

A sample is (T0: dense temperatures at time t, Q: dense loads at t, T_target: dense
temperatures at t + horizon) with its orbit number, beta, orbit angle and time
(:mod:`thermal_piml_ros.training.dataset_format`). Even orbit numbers are the training split, odd
ones the held-out split.

* **Bags** (source ``python``; ``sensors`` with a sensor truth, see :func:`sensor_part`):
  any rosbag2 recording (``generate``, ``record``,
  ``ros2 bag record``) with a ground-truth ThermalState topic, a ThermalLoads and an
  OrbitState topic (:class:`BagTopics`, presets in ``training/presets/topics.yaml``).
  Message times are ``header.stamp`` (else the bag's receive time). Sample times
  (:func:`sample_times`) run from the first time every topic has a message to the last
  time all can be evaluated: every ``cadence`` (``grid``, recordings of the live
  system) or on the truth's own messages about ``cadence`` apart (``truth``, the
  ``generate`` set: its records, as before); at each, T0 and Q are interpolated
  linearly between the two messages around it (a message within 1 us is taken as is)
  and the orbit state is held from the last message (its orbit angle advanced along the
  circular orbit, the orbit number counted on past 360 deg); a sample whose messages
  are more than ``max_gap_s`` apart (or older) is dropped, and
  every bag gets one line saying what was not used and why. The target is the
  embedded HF solver run for the horizon from T0 with Q held constant (one batched
  :meth:`PhysicsSolver.solve` over all samples). Ground truth is explicit: the node's
  own estimate is used only when asked (``truth_is_estimate``). Sparse truth: the
  readings of a ``sensor_msgs/Temperature`` topic (``truth_sensors``) mapped by the
  sensor table, NaN at unobserved nodes, targets the readings themselves
  (:func:`sensor_part`).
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

from dataclasses import dataclass
import math
import pathlib
import re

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

def read_orbit_recordings(bag_dir, sc, calibration: bool = False) -> list:
    """
    Read every bag under ``bag_dir`` as written by ``generate``, checked against ``sc``.

    One orbit each, every topic on the same stamps
    (:func:`~thermal_piml_ros.training.bags.read_orbit_bag`); sorted by orbit number
    (``calibration``: the spacecraft hash may differ, the surfaces may not).
    ``thermal-piml calibrate --bags`` reads these.
    """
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
                               f"match the spacecraft's")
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
    """
    Check a bag's temperatures and loads against the physical bounds, and its beta angle.

    Temperatures and loads must be within the spacecraft's physical bounds and beta within
    [-90, 90] deg, else :class:`DatasetError` names the bag, the record and the node.
    """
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


EXACT_S = 1e-6          # a sample time this close to a message's time takes that message
SAMPLE_TIMES = ('grid', 'truth')


@dataclass(frozen=True)
class BagTopics:
    """
    Which topics of a recording give what.

    ``truth`` dense temperatures (ThermalState), ``loads`` (ThermalLoads), ``orbit``
    (OrbitState).
    """

    truth: str | None
    loads: str
    orbit: str
    truth_is_estimate: bool = False     # the node's own ~/thermal_state taken as truth
    max_gap_s: float = 900.0
    sample_times: str = 'grid'          # 'grid': every cadence; 'truth': truth messages
    truth_sensors: str | None = None    # sensor_msgs/Temperature readings as (sparse) truth


def bag_topics(preset: str = 'generate', namespace: str = '', truth: str | None = None,
               loads: str | None = None, orbit: str | None = None,
               truth_from_estimate: bool = False, max_gap_s: float = 900.0,
               sample_times: str | None = None, truth_sensors: str | None = None
               ) -> BagTopics:
    """
    Return the topics of ``preset``, with the given topic names on top.

    ``preset`` names a set of training/presets/topics.yaml (``{ns}`` = ``namespace``).
    Ground truth must be explicit: a truth topic,
    ``truth_sensors`` (a sensor_msgs/Temperature topic: sparse truth, sample times on the
    grid), or ``truth_from_estimate`` with a preset that names the node's estimate.
    """
    from thermal_piml_ros.training.presets import load_preset
    table = load_preset('topics')
    if preset not in table or not isinstance(table[preset], dict):
        raise DatasetError(f'--topics {preset}: unknown topic set (known: '
                           f'{", ".join(sorted(table))})')
    ns = '/' + namespace.strip('/') if namespace and namespace.strip('/') else ''
    p = {k: (v.replace('{ns}', ns) if isinstance(v, str) else v) for k, v in
         table[preset].items()}
    if not (math.isfinite(max_gap_s) and max_gap_s > 0):
        raise DatasetError(f'--max-gap must be > 0 s, got {max_gap_s:g}')
    if truth_sensors is not None:
        if truth is not None or truth_from_estimate:
            raise DatasetError('--truth-sensors excludes --truth-topic and '
                               '--truth-from-estimate')
        if not isinstance(truth_sensors, str) or not truth_sensors.startswith('/'):
            raise DatasetError(f'--truth-sensors {truth_sensors!r}: must be an absolute '
                               f'topic name')
        if sample_times == 'truth':
            raise DatasetError('--sample-times truth needs a dense truth topic; sensor '
                               'readings are sampled on the grid')
        for what, name in (('loads', loads or p.get('loads')),
                           ('orbit', orbit or p.get('orbit'))):
            if not isinstance(name, str) or not name.startswith('/'):
                raise DatasetError(f'{what} topic {name!r}: must be an absolute topic name')
        return BagTopics(truth=None, loads=loads or p['loads'], orbit=orbit or p['orbit'],
                         max_gap_s=float(max_gap_s), sample_times='grid',
                         truth_sensors=truth_sensors)
    if truth_from_estimate:
        if truth is not None:
            raise DatasetError('--truth-topic and --truth-from-estimate exclude each other')
        if not p.get('estimate'):
            raise DatasetError(f'--truth-from-estimate: topic set {preset} names no estimate '
                               f'topic (use --topics node)')
        truth = p['estimate']
    truth = truth or p.get('truth')
    if not truth:
        raise DatasetError(f'topic set {preset} has no ground-truth topic: give --truth-topic '
                           f"(a simulator's ThermalState) or, knowingly, "
                           f'--truth-from-estimate')
    for what, name in (('truth', truth), ('loads', loads or p.get('loads')),
                       ('orbit', orbit or p.get('orbit'))):
        if not isinstance(name, str) or not name.startswith('/'):
            raise DatasetError(f'{what} topic {name!r}: must be an absolute topic name')
    sample_times = sample_times or p.get('sample_times', 'grid')
    if sample_times not in SAMPLE_TIMES:
        raise DatasetError(f'sample times {sample_times!r}: must be one of '
                           f'{", ".join(SAMPLE_TIMES)}')
    return BagTopics(truth=truth, loads=loads or p['loads'], orbit=orbit or p['orbit'],
                     truth_is_estimate=truth_from_estimate, max_gap_s=float(max_gap_s),
                     sample_times=sample_times)


def resample(times_s: np.ndarray, values: np.ndarray, t: np.ndarray, max_gap_s: float,
             how: str) -> tuple:
    """
    Resample ``values`` (K, ...) given at increasing ``times_s`` (K,) at the times ``t``.

    Returns (resampled (len(t), ...), ok (len(t),) bool). A time within :data:`EXACT_S` of
    a message takes that message. ``how = 'linear'``: between the two messages around
    ``t``, only when they are at most ``max_gap_s`` apart; ``'hold'``: the last message at
    or before ``t``, at most ``max_gap_s`` old. Elsewhere ``ok`` is False (the values are 0).
    """
    times_s = np.asarray(times_s, float)
    values = np.asarray(values, float)
    t = np.asarray(t, float)
    out = np.zeros((len(t),) + values.shape[1:])
    ok = np.zeros(len(t), bool)
    if not len(times_s):
        return out, ok
    after = np.searchsorted(times_s, t + EXACT_S, side='right')   # first message later
    a = after - 1                                                  # last at or before
    has_a = a >= 0
    ac = np.clip(a, 0, len(times_s) - 1)
    exact = has_a & (np.abs(times_s[ac] - t) <= EXACT_S)
    if how == 'hold':
        ok = has_a & (t - times_s[ac] <= max_gap_s + EXACT_S)
        out[ok] = values[ac[ok]]
        return out, ok
    if how != 'linear':
        raise ValueError(f'how must be linear or hold, got {how!r}')
    bc = np.clip(after, 0, len(times_s) - 1)
    between = has_a & (after < len(times_s)) & ~exact & \
        (times_s[bc] - times_s[ac] <= max_gap_s + EXACT_S)
    out[exact] = values[ac[exact]]
    if between.any():
        ta, tb = times_s[ac[between]], times_s[bc[between]]
        w = ((t[between] - ta) / (tb - ta)).reshape((-1,) + (1,) * (values.ndim - 1))
        out[between] = (1 - w) * values[ac[between]] + w * values[bc[between]]
    return out, exact | between


def sample_times(truth_s: np.ndarray, start: float, end: float, cadence_s: float,
                 how: str = 'grid') -> np.ndarray:
    """
    Return the sample times in [start, end], on a grid or at the truth's message times.

    ``'grid'``, every ``cadence_s`` from ``start``;
    ``'truth'``, the truth's own message times thinned to about ``cadence_s`` apart (the
    next at least ``cadence_s`` minus half the median message spacing after the last one,
    so regular records are taken every ``round(cadence / spacing)``).
    """
    if end < start:
        return np.zeros(0)
    if how == 'grid':
        return start + cadence_s * np.arange(int(math.floor((end - start) / cadence_s
                                                            + 1e-9)) + 1)
    t = np.asarray(truth_s, float)
    half = 0.5 * float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    picked, due = [], -np.inf
    for x in t[(t >= start - EXACT_S) & (t <= end + EXACT_S)]:
        if x >= due - EXACT_S:
            picked.append(x)
            due = x + cadence_s - half
    return np.array(picked)


@dataclass
class BagPart:
    """The samples of one bag (targets still to compute) and what could not be used."""

    path: str
    samples: Samples
    orbits: set
    note: str


def _dense(path, series, attr: str, sc, check) -> np.ndarray:
    rows = [np.asarray(getattr(m, attr), float) for m in series.messages]
    bad = [k for k, r in enumerate(rows) if r.shape != (sc.n_dense,)]
    if bad:
        raise DatasetError(f'bag {path}: {series.topic} message {bad[0] + 1} has '
                           f'{rows[bad[0]].size} values, the spacecraft has {sc.n_dense} '
                           f'dense nodes')
    arr = np.stack(rows)
    for k, row in enumerate(arr):
        try:
            check(series.topic, row, sc)
        except ValueError as exc:
            raise DatasetError(f'bag {path}: message {k + 1}: {exc}') from None
    return arr


def _read_series(path, sc, wanted: dict, calibration: bool = False) -> tuple:
    """
    Read the ``wanted`` topics of one bag: (series, other topics).

    Each must be present and not empty; the bag's spacecraft hash must be ``sc``'s
    (``calibration``: any).
    """
    from thermal_piml_ros.training import bags
    series, others, custom = bags.read_topics(path, wanted)
    for topic in wanted:
        if topic not in series:
            have = ', '.join(sorted(set(series) | set(others))) or 'none'
            raise DatasetError(f'bag {path}: topic {topic} missing (topics: {have})')
        if not len(series[topic]):
            raise DatasetError(f'bag {path}: topic {topic} has no messages')
    sha = custom.get('spacecraft_sha256')
    if sha and sha != sc.sha256 and not calibration:
        raise DatasetError(f'bag {path}: recorded for spacecraft '
                           f'{custom.get("spacecraft_name", "?")} ({sha[:12]}), not '
                           f'{sc.name} ({sc.sha256[:12]}); pass the matching --spacecraft')
    return series, others


def _check_orbit_messages(path, orbit) -> None:
    for k, m in enumerate(orbit.messages):
        try:
            check_beta(float(m.beta_deg), f'{orbit.topic} beta_deg')
        except ValueError as exc:
            raise DatasetError(f'bag {path}: message {k + 1}: {exc}') from None


def _held_orbit(orbit, to: np.ndarray, s: np.ndarray, gap: float, sc) -> tuple:
    """
    Return (orbit number, beta, orbit angle, ok) at the sample times ``s``.

    The last orbit state held, its angle advanced along the circular orbit.
    """
    orb = np.array([[m.orbit_number, m.beta_deg, m.orbit_angle_deg] for m in orbit.messages],
                   float)
    held, ok_o = resample(to, np.column_stack([orb, to]), s, gap, 'hold')
    period = orbit_period_s(sc.environment)
    advanced = held[:, 2] + 360.0 * (s - held[:, 3]) / period     # deg past the held state
    angle = np.mod(advanced, 360.0)
    orbit_number = held[:, 0] + np.floor(advanced / 360.0)       # a held state may roll over
    return orbit_number, held[:, 1], angle, ok_o


def bag_part(path, sc, topics: BagTopics, cadence_s: float) -> BagPart:
    """
    Read one bag and resample its topics onto sample times every ``cadence_s``.

    See the module docstring; raises :class:`DatasetError` / BagError (one line) on bad
    input.
    """
    from thermal_piml_ros.training import bags
    wanted = {topics.truth: (bags.TYPE_STATE,), topics.loads: (bags.TYPE_LOADS,),
              topics.orbit: (bags.TYPE_ORBIT,)}
    series, others = _read_series(path, sc, wanted)
    truth, loads, orbit = (series[t] for t in (topics.truth, topics.loads, topics.orbit))
    names = next((list(m.surface_names) for m in truth.messages if len(m.surface_names)), [])
    if names and names != sc.surface_names:
        raise DatasetError(f'bag {path}: surfaces {",".join(names[:3])}... of {truth.topic} do '
                           f"not match the spacecraft's")
    T = _dense(path, truth, 'temperatures_k', sc, check_temperatures)
    Q = _dense(path, loads, 'loads_w', sc, check_loads)
    _check_orbit_messages(path, orbit)
    ref = int(min(s.time_ns[0] for s in (truth, loads, orbit)))

    def rel(s):
        return (s.time_ns - ref) / 1e9

    tt, tq, to = rel(truth), rel(loads), rel(orbit)
    gap = topics.max_gap_s
    start = max(tt[0], tq[0], to[0])
    end = min(tt[-1], tq[-1], to[-1] + gap)
    span = max(tt[-1], tq[-1], to[-1]) - min(tt[0], tq[0], to[0])
    s = sample_times(tt, start, end, cadence_s, topics.sample_times)
    T0, ok_t = resample(tt, T, s, gap, 'linear')
    Qs, ok_q = resample(tq, Q, s, gap, 'linear')
    orbit_number, beta, angle, ok_o = _held_orbit(orbit, to, s, gap, sc)
    ok = ok_t & ok_q & ok_o
    lost = [f'{int(np.sum(~bad))} sample times with a gap > {gap:g} s on {topic}'
            for bad, topic in ((ok_t, truth.topic), (ok_q, loads.topic), (ok_o, orbit.topic))
            if np.sum(~bad)]
    samples = Samples(T0=T0[ok], Q=Qs[ok], T_target=None, orbit=orbit_number[ok].astype(int),
                      beta_deg=beta[ok], orbit_angle_deg=angle[ok], time_s=s[ok] - start,
                      source='python')
    not_used = []
    if start > 0 or end < span:
        not_used.append(f'{start:g} s before every topic had a message and '
                        f'{max(0.0, span - end):g} s at the end (no message after)')
    not_used += lost
    if others:
        not_used.append('topics ' + ', '.join(sorted(others)))
    every = (f'every {cadence_s:g} s' if topics.sample_times == 'grid' else
             f'on {truth.topic} messages about {cadence_s:g} s apart')
    note = (f'bag {path}: {len(samples)} samples {every} from {span:g} s of '
            f'recording; not used: {"; ".join(not_used) if not_used else "nothing"}')
    return BagPart(str(path), samples, set(samples.orbit.tolist()), note)


def _sensor_readings(path, readings, table, sc) -> tuple:
    """Group a Temperature topic's readings by node: ({node: (ns, K)}, what was not used)."""
    from thermal_piml_ros.common.constants import KELVIN_OFFSET
    b = physical_bounds(sc)
    per_node, unknown, bad = {}, {}, 0
    for t, m in zip(readings.time_ns, readings.messages):
        frame = str(m.header.frame_id)
        try:
            k = table.node_of(frame)
        except ValueError:
            unknown[frame] = unknown.get(frame, 0) + 1
            continue
        z = float(m.temperature) + KELVIN_OFFSET
        if not (math.isfinite(z) and b.min_measurement_k <= z <= b.max_k):
            bad += 1
            continue
        per_node.setdefault(k, {})[int(t)] = z           # one reading per node and time
    if not per_node:
        frames = ', '.join(sorted(unknown)[:3]) or 'none'
        raise DatasetError(f'bag {path}: no reading of {readings.topic} maps to a dense node '
                           f'(frames {frames}; give --sensor-table FILE or frames '
                           f'"<surface>/<dense index>")')
    out = {k: (np.array(sorted(v), np.int64), np.array([v[t] for t in sorted(v)]))
           for k, v in sorted(per_node.items())}
    lost = []
    if unknown:
        shown = ', '.join(f'{f[:40]!r} ({n})' for f, n in sorted(unknown.items())[:3])
        more = f' and {len(unknown) - 3} more' if len(unknown) > 3 else ''
        lost.append(f'{sum(unknown.values())} readings of frames not in the sensor table '
                    f'({shown}{more})')
    if bad:
        lost.append(f'{bad} readings outside the physical bounds {b.describe()}')
    return out, lost


def sensor_part(path, sc, topics: BagTopics, table, cadence_s: float, horizon_s: float,
                calibration: bool = False) -> BagPart:
    """
    Read the samples of one bag whose truth is sparse sensor readings.

    The ``sensor_msgs/Temperature`` readings of ``topics.truth_sensors`` are mapped by
    the sensor ``table`` (:mod:`thermal_piml_ros.estimation.sensor_table`).

    Each sensor's readings (its own rate) are interpolated linearly onto the sample times
    ``t`` and ``t + horizon_s`` (no more than ``max_gap_s`` between two readings); T0 and
    the target are those readings, NaN at unobserved nodes (no HF target: the target is
    measured). Loads and orbit are resampled as for a dense truth. A sample where no node
    is observed at both times is dropped.
    """
    from thermal_piml_ros.training import bags
    wanted = {topics.truth_sensors: (bags.TYPE_TEMPERATURE,),
              topics.loads: (bags.TYPE_LOADS,), topics.orbit: (bags.TYPE_ORBIT,)}
    series, others = _read_series(path, sc, wanted, calibration)
    readings, loads, orbit = (series[t] for t in (topics.truth_sensors, topics.loads,
                                                  topics.orbit))
    per_node, lost = _sensor_readings(path, readings, table, sc)
    Q = _dense(path, loads, 'loads_w', sc, check_loads)
    _check_orbit_messages(path, orbit)
    ref = int(min(readings.time_ns[0], loads.time_ns[0], orbit.time_ns[0]))
    tq, to = (loads.time_ns - ref) / 1e9, (orbit.time_ns - ref) / 1e9
    nodes = {k: ((t - ref) / 1e9, z) for k, (t, z) in per_node.items()}
    first = min(t[0] for t, _ in nodes.values())
    last = max(t[-1] for t, _ in nodes.values())
    gap = topics.max_gap_s
    start = max(tq[0], to[0], first)
    end = min(tq[-1], to[-1] + gap, last - horizon_s)
    span = max(tq[-1], to[-1], last) - min(tq[0], to[0], first)
    s = sample_times(None, start, end, cadence_s, 'grid')
    T0 = np.full((len(s), sc.n_dense), np.nan)
    Tt = np.full((len(s), sc.n_dense), np.nan)
    for k, (t, z) in nodes.items():
        for out, at in ((T0, s), (Tt, s + horizon_s)):
            v, ok = resample(t, z, at, gap, 'linear')
            out[ok, k] = v[ok]
    Qs, ok_q = resample(tq, Q, s, gap, 'linear')
    orbit_number, beta, angle, ok_o = _held_orbit(orbit, to, s, gap, sc)
    seen = np.isfinite(T0).any(axis=1) & np.isfinite(Tt).any(axis=1)
    ok = ok_q & ok_o & seen
    lost += [f'{int(np.sum(~good))} sample times {why}'
             for good, why in ((ok_q, f'with a gap > {gap:g} s on {loads.topic}'),
                               (ok_o, f'with a gap > {gap:g} s on {orbit.topic}'),
                               (seen, 'with no sensor reading within the gap'))
             if np.sum(~good)]
    if others:
        lost.append('topics ' + ', '.join(sorted(others)))
    samples = Samples(T0=T0[ok], Q=Qs[ok], T_target=Tt[ok], orbit=orbit_number[ok].astype(int),
                      beta_deg=beta[ok], orbit_angle_deg=angle[ok], time_s=s[ok] - start,
                      source='sensors')
    observed = int((np.isfinite(samples.T0) & np.isfinite(samples.T_target)).any(axis=0).sum())
    note = (f'bag {path}: {len(samples)} samples every {cadence_s:g} s from {span:g} s of '
            f'recording; truth: {len(readings)} readings on {readings.topic} at {len(nodes)} '
            f'nodes ({observed} of {sc.n_dense} observed in the samples), targets the '
            f'readings one horizon later; not used: '
            f'{"; ".join(lost) if lost else "nothing"}')
    return BagPart(str(path), samples, set(samples.orbit.tolist()), note)


def read_bags(bag_dir, sc, topics: BagTopics | None = None, cadence_s: float = 60.0,
              sensors=None, horizon_s: float | None = None, calibration: bool = False) -> list:
    """
    Read every bag under ``bag_dir``, sorted by first orbit number.

    Each resampled by :func:`bag_part`, or by :func:`sensor_part` when the truth is a
    sensor topic (``sensors`` is then the sensor table, default frames
    ``<surface>/<index>`` only). Two bags holding the same orbit number are an error.
    """
    from thermal_piml_ros.training.bags import list_bags
    topics = topics or bag_topics()
    paths = list_bags(bag_dir)
    if not paths:
        raise DatasetError(f'bag directory {bag_dir}: no rosbag2 bags in it')
    if topics.truth_sensors:
        if sensors is None:
            from thermal_piml_ros.estimation.sensor_table import SensorTable
            sensors = SensorTable(sc.surface_names, sc.dense_slices())
        horizon = float(sc.solver.horizon if horizon_s is None else horizon_s)
        parts = [sensor_part(p, sc, topics, sensors, cadence_s, horizon, calibration)
                 for p in paths]
    else:
        parts = [bag_part(p, sc, topics, cadence_s) for p in paths]
    seen = {}
    for part in parts:
        for number in sorted(part.orbits):
            if number in seen:
                raise DatasetError(f'bags {seen[number]} and {part.path} both hold orbit '
                                   f'{number}')
            seen[number] = part.path
    return sorted(parts, key=lambda x: (min(x.orbits, default=-1), x.path))


def bag_samples(parts: list, n_dense: int) -> Samples:
    """
    Concatenate the samples of every bag.

    Targets are still to compute, unless the truth is a sensor topic: then they are the
    readings.
    """
    parts = [p.samples for p in parts if len(p.samples)]
    if not parts:
        return _empty(n_dense, 'python')
    measured = all(p.T_target is not None for p in parts)
    return Samples(*(np.concatenate([getattr(p, k) for p in parts])
                     if k != 'T_target' or measured else None
                     for k in ('T0', 'Q', 'T_target', 'orbit', 'beta_deg',
                               'orbit_angle_deg', 'time_s')), source=parts[0].source)


def hf_targets(hf, T0: np.ndarray, Q: np.ndarray, horizon_s: float, progress=None) -> np.ndarray:
    """Solve HF from T0 with Q held for the horizon, batched (B, N) -> (B, N)."""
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
    """Return the exports of a directory: from its ``cases.yaml`` manifest, else from the names."""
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
    """Interpolate values (R, N) at times t: exact on rows, else PCHIP ('cubic') or linear."""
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
    """
    Check an export's mapped temperatures and heat rates against the physical bounds.

    They must be within the spacecraft's physical bounds
    (:mod:`thermal_piml_ros.physics.physical_bounds`), else :class:`DatasetError` names the
    file, the row and the column (a cell of 1e6 C is not a spacecraft).
    """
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
    """
    Return samples of every export at ``cadence_s``, targets one horizon later.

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
