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
A health-monitoring subscriber (run as its own process).

    python -m thermal_piml_ros.node.health_monitor [--node /thermal_estimator]
        [--duration 5] [--timeout 30] [--all]

Subscribes to ``/diagnostics`` and ``<node>/thermal_state``, waits up to
``--timeout`` seconds for the first message, listens ``--duration`` seconds
from then on and prints what it got: for every DiagnosticArray a count per
level and one line per status that is not OK ("unchanged" when it repeats the
previous message; every status of the first array, and always with ``--all``);
about once a second a one-line summary of the estimate; at the end the counts,
the measured topic rate and the worst level seen per status.

Exit status: 0 when at least one message of each topic arrived, 1 otherwise.
"""
from __future__ import annotations

import argparse
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from thermal_piml_interfaces.msg import ThermalState

LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def level_of(status) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


class Monitor:
    def __init__(self, show_all: bool):
        self.show_all = show_all
        self.diag_count = 0
        self.state_count = 0
        self.state_first = None
        self.state_last = None
        self.worst: dict = {}
        self.last: dict = {}
        self._last_print = 0.0

    def diagnostics_callback(self, msg: DiagnosticArray) -> None:
        self.diag_count += 1
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        print(f'/diagnostics #{self.diag_count} stamp {stamp:.2f}: {len(msg.status)} statuses, '
              + ', '.join(f'{LEVELS.get(k, k)} {n}' for k, n in sorted(self._counts(msg).items())))
        for s in msg.status:
            lv = level_of(s)
            self.worst[s.name] = max(self.worst.get(s.name, 0), lv)
            changed = self.last.get(s.name) != (lv, s.message)
            self.last[s.name] = (lv, s.message)
            if self.show_all or self.diag_count == 1 or (lv != 0 and changed):
                print(f'    [{LEVELS.get(lv, lv)}] {s.name}: {s.message}')
            elif lv != 0:
                print(f'    [{LEVELS.get(lv, lv)}] {s.name}: (unchanged)')

    @staticmethod
    def _counts(msg) -> dict:
        out: dict = {}
        for s in msg.status:
            out[level_of(s)] = out.get(level_of(s), 0) + 1
        return out

    def state_callback(self, msg: ThermalState) -> None:
        now = time.monotonic()
        self.state_count += 1
        self.state_first = self.state_first or now
        self.state_last = now
        if now - self._last_print < 1.0:
            return
        self._last_print = now
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        parts = [f'{n} {lo:.1f}/{mean:.1f}/{hi:.1f}' for n, lo, hi, mean in
                 zip(msg.surface_names, msg.surface_min_k, msg.surface_max_k,
                     msg.surface_mean_k)]
        print(f'thermal_state #{self.state_count} stamp {stamp:.2f} model {msg.model}, '
              f'{len(msg.temperatures_k)} nodes; min/mean/max K: ' + ', '.join(parts))

    def rate_hz(self) -> float:
        if self.state_count < 2:
            return 0.0
        return (self.state_count - 1) / max(self.state_last - self.state_first, 1e-9)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--node', default='/thermal_estimator', help='node name (with namespace)')
    parser.add_argument('--duration', type=float, default=5.0,
                        help='seconds to listen after the first message')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='seconds to wait for the first message')
    parser.add_argument('--all', action='store_true', help='print OK statuses too')
    args, ros_args = parser.parse_known_args(argv)
    rclpy.init(args=ros_args)
    node = rclpy.create_node('health_monitor')
    mon = Monitor(args.all)
    try:
        node.create_subscription(DiagnosticArray, '/diagnostics', mon.diagnostics_callback, 10)
        node.create_subscription(ThermalState, f'{args.node}/thermal_state', mon.state_callback,
                                 10)
        end = time.monotonic() + args.timeout
        started = False
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if not started and (mon.diag_count or mon.state_count):
                started = True
                end = time.monotonic() + args.duration
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'health_monitor: {mon.diag_count} diagnostics arrays, {mon.state_count} thermal_state '
          f'messages ({mon.rate_hz():.1f} Hz) in {args.duration:g} s')
    for name, lv in sorted(mon.worst.items()):
        print(f'    worst {LEVELS.get(lv, lv):<5} {name}')
    return 0 if mon.diag_count and mon.state_count else 1


if __name__ == '__main__':
    sys.exit(main())
