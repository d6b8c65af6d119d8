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
`thermal-piml dataset`: samples from bags and/or TD exports, with the even/odd orbit split.

Reads ``--bags DIR`` (rosbag2 recordings: from ``generate``, or of the live system from
``record`` / ``ros2 bag record`` with ``--topics node`` and an explicit ground truth) and/or
``--td DIR``
(Thermal Desktop CSV exports with a node map, e.g. the synthetic TD-format dataset
from ``reference``) and writes one sample file (:mod:`thermal_piml_ros.training.dataset_format`,
default ``data/dataset.npz``) with its metadata: spacecraft hash, horizon,
sources, the creating command. Without ``--bags`` and ``--td`` both default
directories are used where they exist. Every input is read and checked before
anything is computed; on any error nothing is written.
"""
from __future__ import annotations

import dataclasses
import pathlib
import sys
import time

import numpy as np

from thermal_piml_ros.cli.common import (add_spacecraft_argument, command_line, now_iso,
                                         preset_help, resolve)
from thermal_piml_ros.training.task_pool import progress
from thermal_piml_ros.training.td_csv import SYNTHETIC

# options whose defaults come from the presets (training/presets/*.yaml, key 'dataset')
OPTIONS = ('bags', 'td', 'out', 'cadence', 'topics', 'max_gap')


def add_arguments(p) -> None:
    d, q = preset_help('dataset')
    add_spacecraft_argument(p)
    p.add_argument('--bags', default=None, metavar='DIR',
                   help=f'directory of rosbag2 bags from "generate" (default: {d["bags"]})')
    p.add_argument('--topics', default=None, metavar='SET',
                   help='topic set of the bags (training/presets/topics.yaml): generate '
                        "(/thermal/...) or node (the running node's topics under "
                        f'--namespace) (default: {d["topics"]})')
    p.add_argument('--namespace', default='', metavar='NS',
                   help='namespace of the recorded node for --topics node, e.g. /sat1')
    p.add_argument('--truth-topic', default=None, metavar='TOPIC',
                   help='ground truth: dense temperatures (thermal_piml_interfaces/ThermalState) '
                        'of a simulator')
    p.add_argument('--truth-sensors', default=None, metavar='TOPIC',
                   help='ground truth: sparse sensor readings (sensor_msgs/Temperature, e.g. '
                        "the node's recorded NS/thermal_estimator/measured_temperatures) "
                        'mapped by --sensor-table; unobserved nodes are NaN and the target is '
                        'the readings one horizon later (for calibrate, not train)')
    p.add_argument('--sensor-table', default=None, metavar='FILE',
                   help="sensor table YAML in the node's parameter form (sensors.names, "
                        'sensors.<name>.surface, .index or .position_m; a ROS parameter file '
                        'works too) (default: frames "<surface>/<dense index>" only)')
    p.add_argument('--truth-from-estimate', action='store_true',
                   help="take the node's own ~/thermal_state as ground truth (warned: the "
                        'model then learns the estimator, not the spacecraft)')
    p.add_argument('--loads-topic', default=None, metavar='TOPIC',
                   help="ThermalLoads topic (default: the topic set's)")
    p.add_argument('--orbit-topic', default=None, metavar='TOPIC',
                   help="OrbitState topic (default: the topic set's)")
    p.add_argument('--max-gap', type=float, default=None, metavar='S',
                   help='largest gap between messages that a sample is interpolated across '
                        f'or an orbit state held over (default: {d["max_gap"]:g} s)')
    p.add_argument('--sample-times', default=None, choices=('grid', 'truth'),
                   help="grid: every --cadence s, interpolated; truth: on the truth topic's "
                        "messages about --cadence apart (default: the topic set's)")
    p.add_argument('--td', default=None, metavar='DIR',
                   help='directory of Thermal Desktop CSV exports + node_map.yaml (+ cases.yaml) '
                        f'(default: {d["td"]})')
    p.add_argument('--node-map', default=None, metavar='FILE',
                   help='node-map YAML for the TD exports (default: DIR/node_map.yaml)')
    p.add_argument('--td-unit', default=None, choices=('C', 'K', 'F'),
                   help="temperature unit of the TD exports (default: the node map's "
                        'temperature_unit, else C)')
    p.add_argument('--out', default=None, metavar='FILE',
                   help=f'sample file to write (default: {d["out"]}; with --quick: {q["out"]})')
    p.add_argument('--cadence', type=float, default=None, metavar='S',
                   help=f'seconds between samples (default: {d["cadence"]:g})')
    p.add_argument('--quick', action='store_true',
                   help='the quick preset (training/presets/quick.yaml): data/quick/...')


def run(args) -> int:
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    from thermal_piml_ros.training import dataset_builder as db
    from thermal_piml_ros.training.dataset_format import save_dataset
    opt = resolve(args, 'dataset', OPTIONS)
    cadence = float(opt['cadence'])
    if not cadence > 0:
        raise ValueError(f'--cadence must be > 0 s, got {cadence:g}')
    if args.bags is None and args.td is None:
        bag_dir = opt['bags'] if pathlib.Path(opt['bags']).is_dir() else None
        td_dir = opt['td'] if pathlib.Path(opt['td']).is_dir() else None
        if bag_dir is None and td_dir is None:
            raise ValueError(f'no input: give --bags DIR and/or --td DIR (the defaults '
                             f'{opt["bags"]} and {opt["td"]} do not exist)')
    else:
        bag_dir, td_dir = args.bags, args.td
    out = pathlib.Path(opt['out'])
    if out.is_dir():
        raise ValueError(f'--out {out}: is a directory')
    t0 = time.perf_counter()
    sc = load_spacecraft(args.spacecraft)
    horizon = float(sc.solver.horizon)

    # 1. read and check every input
    recordings = []
    if args.sensor_table and not args.truth_sensors:
        raise ValueError('--sensor-table needs --truth-sensors TOPIC')
    if bag_dir:
        topics = db.bag_topics(opt['topics'], args.namespace, args.truth_topic,
                               args.loads_topic, args.orbit_topic, args.truth_from_estimate,
                               float(opt['max_gap']), args.sample_times, args.truth_sensors)
        if topics.truth_is_estimate:
            print(f"thermal-piml dataset: warning: ground truth is the node's own estimate "
                  f'({topics.truth}), not a measurement or a simulator', file=sys.stderr)
        table = None
        if args.sensor_table:
            from thermal_piml_ros.estimation.sensor_table import load_sensor_table
            table = load_sensor_table(args.sensor_table, sc)
        recordings = db.read_bags(bag_dir, sc, topics, cadence, sensors=table)
        if not any(len(r.samples) for r in recordings):
            raise ValueError('no samples from the bags: ' + ' | '.join(
                r.note for r in recordings))
    src = db.td_source(td_dir, args.node_map) if td_dir else None
    parts = []
    if src is not None:
        bar = progress(len(src.cases), 'TD exports', 'file')
        try:
            parts.append(db.td_samples(src, sc, cadence, horizon, unit=args.td_unit,
                                       progress=bar.update))
        finally:
            bar.close()
    t_read = time.perf_counter() - t0

    # 2. HF targets of the bag samples
    t1 = time.perf_counter()
    if recordings:
        from thermal_piml_ros.physics.embedded_model import PhysicsSolver
        for r in recordings:
            print(f'dataset: {r.note}', file=sys.stdout)
        bs = db.bag_samples(recordings, sc.n_dense)
        if topics.truth_sensors:
            how = table.describe() if table is not None else 'frames "<surface>/<index>"'
            print(f'dataset: truth: sensor readings of {topics.truth_sensors} ({how}); '
                  f'unobserved nodes NaN, targets the readings one horizon later (usable '
                  f'by calibrate, not by train)', file=sys.stdout)
        else:
            hf = PhysicsSolver(sc)
            bar = progress(len(bs), 'HF targets', 'sample')
            try:
                bs.T_target = db.hf_targets(hf, bs.T0, bs.Q, horizon, progress=bar.update)
            finally:
                bar.close()
        parts.insert(0, bs)
    t_hf = time.perf_counter() - t1

    sources = [p.source for p in parts if len(p)]
    synthetic = bool(src is not None and src.synthetic)
    meta = {
        'spacecraft_sha256': sc.sha256, 'spacecraft_name': sc.name, 'spacecraft': sc.source,
        'horizon_s': horizon, 'dt_s': sc.solver.dt, 'sources': sources,
        'created_by': command_line(args), 'created_at': now_iso(), 'n_dense': sc.n_dense,
        'surface_names': sc.surface_names, 'synthetic_td': synthetic,
        'cadence_s': cadence, 'split': 'even orbit numbers: train; odd: test (held out)',
        'bags': str(bag_dir) if bag_dir else None, 'td': str(td_dir) if td_dir else None,
        'bag_topics': dataclasses.asdict(topics) if bag_dir else None,
        'bag_target': ('the sensor readings one horizon later (NaN at unobserved nodes)'
                       if bag_dir and topics.truth_sensors else
                       'embedded HF solver from the recorded state, loads held for the '
                       'horizon'),
        'sensor_table': args.sensor_table,
        'td_target': "the export's own temperatures one horizon later",
    }
    if src is not None:
        meta['td_note'] = ('synthetic TD-format dataset (reference solver, not Thermal Desktop)'
                           if synthetic else 'Thermal Desktop exports')
        meta['td_unit'] = args.td_unit or src.unit
    ds = db.to_dataset(parts, meta)
    counts = {s: {'train': int(np.sum((ds.source == s) & ds.is_train)),
                  'test': int(np.sum((ds.source == s) & ~ds.is_train))} for s in sources}
    ds.meta['counts'] = counts
    ds.meta['seconds'] = {'read': round(t_read, 3), 'hf_targets': round(t_hf, 3),
                          'total': round(time.perf_counter() - t0, 3)}
    save_dataset(out, ds)
    desc = ', '.join(f'{s}: {c["train"]} train / {c["test"]} test' for s, c in counts.items())
    label = {'python': 'bags', 'sensors': 'bag sensor readings',
             'td': SYNTHETIC if synthetic else 'TD'}
    used = ' + '.join(label[s] for s in sources)
    print(f'dataset: {len(ds)} samples ({desc}) from {used}, horizon {horizon:g} s -> {out} '
          f'({time.perf_counter() - t0:.1f} s)', file=sys.stdout)
    return 0
