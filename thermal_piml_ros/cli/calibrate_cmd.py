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
`thermal-piml calibrate`: fit a spacecraft file's physical parameters to data.

Data: ``--td DIR`` (TD-format CSV exports with their node map and cases, as ``dataset``
reads them; a node map may cover only some nodes), ``--bags DIR`` (rosbag2 recordings;
targets are the recording's own state one horizon later; with ``--truth-sensors TOPIC``
any recording whose truth is thermistor readings, ``sensor_msgs/Temperature`` mapped by
``--sensor-table``, NaN at the nodes no sensor observes) or ``--dataset FILE`` (a sample
file from ``dataset``, sensor truth included). The fit
(:mod:`thermal_piml_ros.learning.calibration`) runs on
the even orbits and is checked on the odd ones (or, with one orbit parity only, on the
last quarter of every orbit). ``--out`` writes the calibrated spacecraft YAML, ``--json``
the report. Every input is checked before the fit; on any error nothing is written.
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np

from thermal_piml_ros.cli.common import add_spacecraft_argument, command_line, emit_json

HELDOUT_FRACTION = 0.25     # without odd orbits: the last quarter of every orbit


def add_arguments(p) -> None:
    add_spacecraft_argument(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--td', metavar='DIR',
                     help='TD-format CSV exports + node_map.yaml (+ cases.yaml), as "dataset" '
                          'reads them; the node map may cover only some nodes')
    src.add_argument('--bags', metavar='DIR',
                     help='rosbag2 recordings: from "generate", or with --truth-sensors any '
                          'recording with sensor readings, loads and orbit state')
    src.add_argument('--dataset', metavar='FILE', help='a sample file from "dataset"')
    p.add_argument('--node-map', default=None, metavar='FILE',
                   help='node-map YAML for --td (default: DIR/node_map.yaml)')
    p.add_argument('--td-unit', default=None, choices=('C', 'K', 'F'),
                   help="temperature unit of the TD exports (default: the node map's)")
    p.add_argument('--truth-sensors', default=None, metavar='TOPIC',
                   help='--bags: fit to the sensor_msgs/Temperature readings of TOPIC (e.g. '
                        'NS/thermal_estimator/measured_temperatures), each sensor at its own '
                        'rate, mapped by --sensor-table')
    p.add_argument('--sensor-table', default=None, metavar='FILE',
                   help="sensor table YAML in the node's parameter form (sensors.names, "
                        'sensors.<name>.surface, .index or .position_m) (default: frames '
                        '"<surface>/<dense index>")')
    p.add_argument('--topics', default='node', metavar='SET',
                   help='topic set of --truth-sensors recordings (training/presets/topics.yaml; '
                        'default: node)')
    p.add_argument('--namespace', default='', metavar='NS',
                   help='namespace of the recorded node for --topics node, e.g. /sat1')
    p.add_argument('--loads-topic', default=None, metavar='TOPIC',
                   help="ThermalLoads topic of --truth-sensors recordings (default: the set's)")
    p.add_argument('--orbit-topic', default=None, metavar='TOPIC',
                   help="OrbitState topic of --truth-sensors recordings (default: the set's)")
    p.add_argument('--max-gap', type=float, default=900.0, metavar='S',
                   help='largest gap between two readings of a sensor (or loads / orbit '
                        'messages) that a sample is interpolated across (default: 900)')
    p.add_argument('--cadence', type=float, default=60.0, metavar='S',
                   help='seconds between samples taken from --td / --bags (default: 60)')
    p.add_argument('--free', required=True, metavar='LIST',
                   help='parameters to fit, comma-separated globs, each optionally =LO:HI '
                        '(e.g. "materials.*.emissivity,materials.main.thickness=0.005:0.02,'
                        'conductors.*"); default bounds: the schema range')
    p.add_argument('--sensors', type=int, default=None, metavar='N',
                   help='fit the error at N nodes only (chosen with --seed, spread over the '
                        'surfaces), as from N thermistors (default: every observed node)')
    p.add_argument('--max-samples', type=int, default=1000, metavar='N',
                   help='at most N fitting samples and N held-out ones, evenly spread '
                        '(default: 1000)')
    p.add_argument('--max-iterations', type=int, default=30, metavar='N',
                   help='at most N Jacobian evaluations (default: 30)')
    p.add_argument('--tolerance', type=float, default=1e-8,
                   help='stop when the relative change of cost, parameters or gradient is '
                        'below this (default: 1e-8)')
    p.add_argument('--stop-stderrs', type=float, default=0.1, metavar='F',
                   help='stop when the next Gauss-Newton step moves no parameter by more '
                        'than F of its standard error (0: run to --tolerance) (default: 0.1)')
    p.add_argument('--loss', default='linear', choices=('linear', 'soft_l1'),
                   help='linear: least squares of the sample error; soft_l1: robust (about '
                        'the absolute error above the start MAE) (default: linear)')
    p.add_argument('--objective', default='sample', choices=('sample', 'rollout', 'both'),
                   help='sample: the error of every 50 s sample; rollout: the error along '
                        'chained rollouts over each export (long-term drift; samples one '
                        "horizon apart, from --td / --bags, or the dataset's consecutive "
                        'samples); both: the two together (default: sample)')
    p.add_argument('--rollout-segments', type=int, default=None, metavar='K',
                   help='split each chained rollout into windows of K horizons (default: '
                        'each export whole)')
    p.add_argument('--fit-samples', type=int, default=None, metavar='N',
                   help='the optimizer sees at most N of the fitting samples, evenly spread '
                        "(the Jacobian's cost is about samples x (1 + parameters) solves); "
                        'the errors are reported on all of them (default: all)')
    p.add_argument('--jacobian-samples', type=int, default=64, metavar='N',
                   help='each Jacobian takes at most N of the samples the optimizer sees; '
                        'the cost and its gradient (one reverse-mode pass) take all of them, '
                        'so the fit is the optimum of all (default: 64)')
    p.add_argument('--seed', type=int, default=0, help='seed of the sensor choice (default 0)')
    p.add_argument('--out', default=None, metavar='FILE', help='calibrated spacecraft YAML')
    p.add_argument('--json', default=None, metavar='FILE',
                   help='the report (default: stdout when --out is not given)')


# ----------------------------------------------------------------------------- data

def _check_output(path, what: str):
    if path is None:
        return None
    p = pathlib.Path(path)
    if p.is_dir():
        raise ValueError(f'{what} {p}: is a directory')
    if not p.parent.is_dir():
        raise ValueError(f'{what} {p}: directory {p.parent} does not exist')
    return p


def _same_spacecraft(sc, n_dense, surface_names, what: str) -> None:
    if int(n_dense) != sc.n_dense or (surface_names and list(surface_names) !=
                                      sc.surface_names):
        names = ','.join(list(surface_names or [])[:3])
        raise ValueError(f'{what}: data for another spacecraft ({n_dense} dense nodes, '
                         f'surfaces {names}...), not {sc.name} ({sc.n_dense} nodes)')


def recording_samples(recordings, cadence_s: float, horizon_s: float) -> dict:
    """Return samples of recordings: the recorded state, then the recording one horizon later."""
    from thermal_piml_ros.training.dataset_builder import _at_times
    parts = []
    for rec in recordings:
        t = np.asarray(rec.time_s, float)
        if len(t) < 2 or t[-1] - t[0] < horizon_s:
            continue
        s = np.arange(t[0], t[-1] - horizon_s + 1e-9, cadence_s)
        parts.append({'T0': _at_times(t, rec.temperatures_k, s, 'cubic'),
                      'Q': _at_times(t, rec.loads_w, s, 'linear'),
                      'T_target': _at_times(t, rec.temperatures_k, s + horizon_s, 'cubic'),
                      'orbit': np.full(len(s), rec.orbit_number), 'time_s': s - t[0]})
    if not parts:
        raise ValueError('--bags: no recording is longer than the horizon')
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def sensor_samples(args, sc, cadence_s: float, horizon_s: float) -> dict:
    """
    Read the samples of ``--bags`` recordings whose truth is sensor readings.

    The readings of ``--truth-sensors`` (dataset_builder.sensor_part): NaN at unobserved
    nodes.
    """
    from thermal_piml_ros.estimation.sensor_table import load_sensor_table
    from thermal_piml_ros.training import dataset_builder as db
    topics = db.bag_topics(args.topics, args.namespace, None, args.loads_topic,
                           args.orbit_topic, False, float(args.max_gap), None,
                           args.truth_sensors)
    table = load_sensor_table(args.sensor_table, sc) if args.sensor_table else None
    parts = db.read_bags(args.bags, sc, topics, cadence_s, sensors=table, horizon_s=horizon_s,
                         calibration=True)
    s = db.bag_samples(parts, sc.n_dense)
    if not len(s):
        raise ValueError('--bags: no samples from the sensor readings: '
                         + ' | '.join(p.note for p in parts))
    how = table.describe() if table is not None else 'frames "<surface>/<dense index>"'
    print(f'calibrate: truth: sensor readings of {topics.truth_sensors} ({how}) in '
          f'{len(parts)} bag(s), {len(s)} samples', file=sys.stderr)
    return {'T0': s.T0, 'Q': s.Q, 'T_target': s.T_target, 'orbit': s.orbit,
            'time_s': s.time_s}


def read_data(args, sc, cadence_s: float | None = None) -> dict:
    """
    Return (T0, Q, T_target, orbit, time_s) of the chosen source, checked against ``sc``.

    Samples every ``cadence_s`` (default ``--cadence``); a dataset keeps its own.
    """
    horizon = float(sc.solver.horizon)
    if not args.cadence > 0:
        raise ValueError(f'--cadence must be > 0 s, got {args.cadence:g}')
    cadence = args.cadence if cadence_s is None else cadence_s
    if (args.truth_sensors or args.sensor_table) and not args.bags:
        raise ValueError('--truth-sensors / --sensor-table need --bags DIR')
    if args.sensor_table and not args.truth_sensors:
        raise ValueError('--sensor-table needs --truth-sensors TOPIC')
    if args.dataset:
        from thermal_piml_ros.training.dataset_format import load_dataset
        ds = load_dataset(args.dataset, unobserved=True)
        _same_spacecraft(sc, ds.meta.get('n_dense', ds.T0.shape[1]),
                         ds.meta.get('surface_names'), f'--dataset {args.dataset}')
        if abs(float(ds.meta.get('horizon_s', horizon)) - horizon) > 1e-9:
            raise ValueError(f'--dataset {args.dataset}: horizon {ds.meta["horizon_s"]} s, the '
                             f"spacecraft file's is {horizon:g} s")
        data = {'T0': ds.T0, 'Q': ds.Q, 'T_target': ds.T_target, 'orbit': ds.orbit,
                'time_s': ds.time_s}
    elif args.td:
        from thermal_piml_ros.training import dataset_builder as db
        src = db.td_source(args.td, args.node_map)
        s = db.td_samples(src, sc, cadence, horizon, unit=args.td_unit, calibration=True)
        data = {'T0': s.T0, 'Q': s.Q, 'T_target': s.T_target, 'orbit': s.orbit, 'time_s': s.time_s}
    elif args.truth_sensors:
        data = sensor_samples(args, sc, cadence, horizon)
    else:
        from thermal_piml_ros.training import dataset_builder as db
        data = recording_samples(db.read_orbit_recordings(args.bags, sc, calibration=True),
                                 cadence, horizon)
    for k in ('T0', 'Q', 'T_target'):
        if data[k].ndim != 2 or data[k].shape[1] != sc.n_dense:
            raise ValueError(f'data: {k} has shape {data[k].shape}, the spacecraft has '
                             f'{sc.n_dense} dense nodes (data for another spacecraft?)')
    return data


def choose_sensors(sc, observed: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Choose n node indices among those observed in every sample, spread over the surfaces."""
    always = np.flatnonzero(observed.all(axis=0))
    if not 1 <= n <= len(always):
        raise ValueError(f'--sensors {n}: must be within [1, {len(always)}] (nodes observed '
                         f'in every sample)')
    rng = np.random.default_rng(seed)
    by_surface = [np.intersect1d(always, np.arange(sl.start, sl.stop))
                  for sl in sc.dense_slices()]
    by_surface = [rng.permutation(x) for x in by_surface if len(x)]
    chosen, k = [], 0
    while len(chosen) < n:          # round robin over the surfaces
        pool = by_surface[k % len(by_surface)]
        taken = k // len(by_surface)
        if taken < len(pool):
            chosen.append(int(pool[taken]))
        k += 1
    return np.array(sorted(chosen))


def observed_nodes(data: dict) -> np.ndarray:
    """(S, N) True where both the sample's start and its target are measured (finite)."""
    observed = np.isfinite(data['T_target']) & np.isfinite(data['T0'])
    if not observed.any():
        raise ValueError('data: no finite temperature at any node')
    return observed


def fit_data(sc, data: dict, sensors: np.ndarray | None):
    """
    Return the calibration samples of ``data`` (module calibration's FitData).

    Observed where finite (and at ``sensors`` only, when given), checked, unobserved T0
    filled.
    """
    from thermal_piml_ros.learning import calibration as cal
    from thermal_piml_ros.physics.physical_bounds import check_loads, check_temperatures
    observed = observed_nodes(data)
    if sensors is not None:
        mask = np.zeros(sc.n_dense, bool)
        mask[sensors] = True
        observed &= mask[None, :]
    for k in ('T0', 'T_target'):      # unobserved (NaN) nodes aside
        check_temperatures(f'data {k}', np.where(np.isfinite(data[k]), data[k], 300.0), sc)
    check_loads('data Q', data['Q'], sc)
    T0 = cal.fill_unobserved(sc, data['T0'], np.isfinite(data['T0']))
    return cal.FitData(T0, data['Q'], np.nan_to_num(data['T_target']), observed,
                       group=np.asarray(data['orbit']))     # the independent units


def chain_data(args, sc, sensors) -> tuple:
    """
    Return (fitting, held-out) chained rollouts for ``--objective rollout|both``.

    Samples one horizon apart, chained per export, split like the samples (held-out part
    may be None).
    """
    from thermal_piml_ros.learning import calibration as cal
    horizon = float(sc.solver.horizon)
    data = read_data(args, sc, cadence_s=horizon)
    every = fit_data(sc, data, sensors)
    fit_idx, held_idx, _ = split(data, len(every))
    out = []
    for idx in (fit_idx, held_idx):
        try:
            out.append(cal.chain_samples(every.subset(idx), data['orbit'][idx],
                                         data['time_s'][idx], horizon, args.rollout_segments))
        except cal.CalibrationError:
            if idx is fit_idx:
                raise
            out.append(None)
    return tuple(out)


def split(data: dict, max_samples: int):
    """(fit indices, held-out indices): even / odd orbits, else early / late in each orbit."""
    orbit, t = data['orbit'], data['time_s']
    even = orbit % 2 == 0
    if even.any() and (~even).any():
        fit, held = np.flatnonzero(even), np.flatnonzero(~even)
        how = 'even orbits (fit), odd orbits (held out)'
    else:
        late = np.zeros(len(t), bool)
        for o in np.unique(orbit):
            sel = orbit == o
            late[sel] = t[sel] >= np.quantile(t[sel], 1.0 - HELDOUT_FRACTION)
        fit, held = np.flatnonzero(~late), np.flatnonzero(late)
        how = f"each orbit's first {1 - HELDOUT_FRACTION:.0%} (fit), last " \
              f'{HELDOUT_FRACTION:.0%} (held out)'

    def spread(idx):
        if len(idx) <= max_samples:
            return idx
        return idx[np.round(np.linspace(0, len(idx) - 1, max_samples)).astype(int)]
    return spread(fit), spread(held), how


# ----------------------------------------------------------------------------- run

def run(args) -> int:
    import yaml

    from thermal_piml_ros.common.io_utils import write_text_atomic
    from thermal_piml_ros.geometry.spacecraft_parser import (DEFAULT_SPACECRAFT,
                                                             load_spacecraft, parse_spacecraft)
    from thermal_piml_ros.learning import calibration as cal
    from thermal_piml_ros.physics.embedded_model import default_view_factors
    from thermal_piml_ros.training.task_pool import progress

    sc = load_spacecraft(args.spacecraft)
    text = pathlib.Path(args.spacecraft or DEFAULT_SPACECRAFT).read_text()
    params = cal.select_parameters(sc, args.free)
    out = _check_output(args.out, '--out')
    js = _check_output(args.json, '--json')
    for k in ('max_samples', 'max_iterations', 'fit_samples', 'rollout_segments',
              'jacobian_samples'):
        if getattr(args, k) is not None and getattr(args, k) < 1:
            raise ValueError(f'--{k.replace("_", "-")} must be >= 1')
    if not args.tolerance > 0:
        raise ValueError('--tolerance must be > 0')
    if not args.stop_stderrs >= 0:
        raise ValueError('--stop-stderrs must be >= 0')

    data = read_data(args, sc)
    observed = observed_nodes(data)
    sensors = None
    if args.sensors is not None:
        sensors = choose_sensors(sc, observed, args.sensors, args.seed)
    every = fit_data(sc, data, sensors)
    observed = every.observed
    fit_idx, held_idx, how = split(data, args.max_samples)
    fit, held = every.subset(fit_idx), every.subset(held_idx)
    chain_fit = chain_held = None
    if args.objective != 'sample':
        chain_fit, chain_held = chain_data(args, sc, sensors)
    n_obs = int(observed.any(axis=0).sum())
    source = args.td or args.bags or args.dataset
    print(f'calibrate: {len(params)} parameters from {source}: {len(fit)} fitting / '
          f'{len(held)} held-out samples ({how}), {n_obs} of {sc.n_dense} nodes observed'
          + (f'; the optimizer sees {min(len(fit), args.fit_samples)} of them'
             if args.fit_samples else '')
          + f', each Jacobian at most {args.jacobian_samples}'
          + (f'; {len(chain_fit)} chained rollouts of up to {chain_fit.Q.shape[1]} horizons'
             if chain_fit is not None else ''), file=sys.stderr)

    bar = progress(args.max_iterations, 'calibrate', 'Jacobian')
    try:
        res = cal.calibrate(sc, params, default_view_factors(sc), fit, held,
                            max_iterations=args.max_iterations, tolerance=args.tolerance,
                            loss=args.loss, progress=lambda k: bar.update(1),
                            objective=args.objective, chains=chain_fit,
                            heldout_chains=chain_held, fit_samples=args.fit_samples,
                            jacobian_samples=args.jacobian_samples,
                            stop_stderrs=args.stop_stderrs)
    finally:
        bar.close()

    report = res.report()
    doc = cal.calibrated_document(text, res.values())
    try:
        parse_spacecraft(doc)
    except ValueError as exc:
        raise cal.CalibrationError(f'the calibrated file does not validate: {exc}') from None
    fitted = ', '.join(f'{p.name} {p.start:g} -> {v:.6g} (+- {e:.2g})'
                       for p, v, e in zip(res.params, res.fitted, res.stderr))
    unidentified = [n for n, q in report['parameters'].items() if not q['identifiable']]
    not_ident = ', '.join(unidentified) or 'none'
    fa, fb = report['fit']['after'], report['fit']['before']
    header = [
        f'Calibrated by: {command_line(args)}',
        f'From {sc.source or "the default spacecraft"} ({sc.sha256[:12]}), data {source}: '
        f'{len(fit)} fitting samples, {n_obs} of {sc.n_dense} nodes observed.',
        f'Fitted: {fitted}.',
        f'Not identifiable (95 % interval over the {report["identifiability"]["units"]:g} '
        f'independent {"orbits" if res.unit_kind == "group" else "samples"} wider than '
        f'{cal.IDENTIFY_FRACTION:.0%}): {not_ident}.',
        f'Fit error (50 s samples): MAE {fb["mae_K"]:.4f} K -> {fa["mae_K"]:.4f} K, RMSE '
        f'{fb["rmse_K"]:.4f} K -> {fa["rmse_K"]:.4f} K; {res.iterations} iterations '
        f'({res.status}).']
    if report['heldout']['after'] is not None:
        hb, ha = report['heldout']['before'], report['heldout']['after']
        header.append(f'Held-out error: MAE {hb["mae_K"]:.4f} K -> {ha["mae_K"]:.4f} K.')
    if res.rollout is not None:
        rb, ra = res.rollout['fit']['before'], res.rollout['fit']['after']
        header.append(f'Objective {args.objective}; chained-rollout error: MAE '
                      f'{rb["mae_K"]:.4f} K -> {ra["mae_K"]:.4f} K.')
    if out is not None:
        body = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=99)
        write_text_atomic(out, ''.join(f'# {h}\n' for h in header) + body)
    if js is not None or out is None:
        emit_json(report, str(js) if js else None)
    pairs = [(res.params[i].name, res.params[j].name, res.correlation[i, j])
             for i in range(len(params)) for j in range(i + 1, len(params))
             if abs(res.correlation[i, j]) > 0.9]
    corr = '; '.join(f'{a} ~ {b} (r = {r:+.2f})' for a, b, r in pairs) or 'none above 0.9'
    print(f'calibrate: MAE {fb["mae_K"]:.4f} -> {fa["mae_K"]:.4f} K on the fitting data, '
          f'{res.iterations} iterations, {res.seconds:.1f} s; correlated: {corr}; '
          f'not identifiable: {not_ident}'
          + (f' -> {out}' if out else ''), file=sys.stderr)
    return 0
