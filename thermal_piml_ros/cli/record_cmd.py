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
`thermal-piml record`: record ROS 2 topics into a rosbag2 bag, as ``ros2 bag record`` would.

For setups without ``ros2 bag``: ``thermal-piml record /a /b --out DIR`` or ``--node NS``
(the running node's own topics under namespace NS, the ``node`` set of
``training/presets/topics.yaml``, plus any topics given). Stops after ``--duration``
seconds or on SIGINT (Ctrl-C); the bag is complete either way, written in a temporary
directory and renamed onto ``--out`` (:mod:`thermal_piml_ros.training.recorder`). A
recording becomes samples with ``thermal-piml dataset --bags DIR --topics node``.
"""
from __future__ import annotations

import pathlib
import signal
import sys
import threading


def add_arguments(p) -> None:
    p.add_argument('topics', nargs='*', metavar='TOPIC', help='absolute topic names to record')
    p.add_argument('--node', default=None, metavar='NS',
                   help='also record the node\'s own topics under namespace NS ("/" for none): '
                        'thermal_state, thermal_loads, orbit_state, measured_temperatures')
    p.add_argument('--out', required=True, metavar='DIR', help='bag directory to write')
    p.add_argument('--storage', default='mcap', choices=('mcap', 'sqlite3'),
                   help='rosbag2 storage plugin (default: mcap)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds (wall clock; default: until SIGINT)')
    p.add_argument('--use-sim-time', action='store_true',
                   help='stamp messages with the /clock time (as ros2 bag record '
                        '--use-sim-time)')
    p.add_argument('--force', action='store_true', help='replace an existing bag at --out')


def node_topics(namespace: str) -> list:
    """List the topics of the ``node`` set of training/presets/topics.yaml under ``namespace``."""
    from thermal_piml_ros.training.presets import load_preset
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    node = load_preset('topics')['node']
    return [node[k].replace('{ns}', ns) for k in ('estimate', 'loads', 'orbit', 'sensors')
            if isinstance(node.get(k), str)]


def run(args) -> int:
    from thermal_piml_ros.training.recorder import check_topics, record
    topics = list(args.topics) + (node_topics(args.node) if args.node is not None else [])
    topics = check_topics(topics)
    out = pathlib.Path(args.out)
    if out.exists() and not args.force:
        raise ValueError(f'--out {out}: exists (give --force to replace it)')
    if out.exists() and not (out / 'metadata.yaml').is_file():
        raise ValueError(f'--out {out}: exists and is not a rosbag2 bag (not replaced)')
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f'--duration must be > 0 s, got {args.duration:g}')
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        print(f'record: {len(topics)} topic(s) -> {out}', flush=True)
        res = record(out, topics, storage=args.storage, duration_s=args.duration,
                     use_sim_time=args.use_sim_time, stop=stop)
    finally:
        signal.signal(signal.SIGINT, previous)
    counts = ', '.join(f'{t}: {n}' for t, n in res.counts.items()) or 'no topic seen'
    print(f'record: {sum(res.counts.values())} messages ({counts}) in {res.seconds:.1f} s '
          f'-> {out}', flush=True)
    if res.missing or res.skipped:
        why = [f'{t} (never published)' for t in res.missing] + \
            [f'{t} ({w})' for t, w in res.skipped.items()]
        print(f'record: not recorded: {", ".join(why)}', file=sys.stderr)
    return 0
