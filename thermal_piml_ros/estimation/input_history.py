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
The estimator's short input history: a time-ordered log of what it applied, with snapshots.

A late input (stamped before the estimate's time) is applied at its stamp by rolling back
to the snapshot before the stamp and replaying the log from there
(:meth:`thermal_piml_ros.estimation.estimator.ThermalEstimator.receive_measurement`).
This module only keeps the log; the estimator saves, restores and applies.

Each entry is an operation (``('propagate', t)``, ``('loads', ...)``, ``('orbit', ...)``,
``('measure', ...)``) with a sort key ``(t, rank, tie)``: inputs at one clock time are
applied after the propagation to that time, loads before orbit states before readings,
and readings of one time by (node, value, variance), so the order of arrival never
changes the result. A propagation entry may hold the state after it (a snapshot), at
most one per snapshot interval; the log covers ``max_delay_s`` of clock time and older
entries fold into the base snapshot.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Any

RANKS = {'propagate': 0, 'loads': 1, 'orbit': 2, 'measure': 3}


@dataclass
class Entry:
    """One applied operation, its sort key and (propagations only) the state after it."""

    key: tuple
    op: tuple
    snapshot: Any = None

    @property
    def t(self) -> float:
        return self.key[0]


class InputHistory:
    """Entries in key order after a base snapshot (the state before the first entry)."""

    def __init__(self):
        self.entries: list = []
        self.base: Any = None
        self.base_time_s: float | None = None
        self._last_snapshot_s: float | None = None

    @staticmethod
    def key(t: float, op: tuple, seq: int) -> tuple:
        """Sort key of ``op`` applied at clock time ``t`` (``seq``: arrival number)."""
        kind = op[0]
        if kind == 'propagate':
            tie = ()
        elif kind == 'measure':
            tie = (int(op[1]), float(op[2]), float(op[3]), seq)
        else:
            tie = (seq,)
        return (float(t), RANKS[kind], tie)

    def clear(self, base, base_time_s: float | None) -> None:
        """Forget every entry; ``base`` (the current state) is the new starting point."""
        self.entries = []
        self.base = base
        self.base_time_s = base_time_s
        self._last_snapshot_s = base_time_s

    def start_s(self) -> float | None:
        """Earliest clock time an input can still be applied at (None: no history)."""
        if self.base_time_s is not None:
            return self.base_time_s
        return self.entries[0].t if self.entries else None

    def is_last(self, key: tuple) -> bool:
        """Whether an entry with ``key`` goes at the end of the log."""
        return not self.entries or key >= self.entries[-1].key

    def append(self, key: tuple, op: tuple) -> Entry:
        entry = Entry(key, op)
        self.entries.append(entry)
        return entry

    def wants_snapshot(self, t: float, interval_s: float) -> bool:
        """Whether the propagation to ``t`` keeps a snapshot (one per ``interval_s``)."""
        return self._last_snapshot_s is None or t - self._last_snapshot_s >= interval_s

    def keep_snapshot(self, entry: Entry, snapshot) -> None:
        entry.snapshot = snapshot
        self._last_snapshot_s = entry.t

    def insert(self, key: tuple, op: tuple) -> tuple:
        """
        Insert an operation at its place in the log.

        With it goes the propagation to its time when the log has none. Returns (index
        of the first inserted entry, the new entry).
        """
        keys = [e.key for e in self.entries]
        i = bisect.bisect_right(keys, key)
        t = key[0]
        has_propagation = self.base_time_s == t or any(
            e.t == t and e.key[1] == 0 for e in self.entries[:i])
        first = i
        if not has_propagation:
            self.entries.insert(i, Entry((t, 0, ()), ('propagate', t)))
            i += 1
        entry = Entry(key, op)
        self.entries.insert(i, entry)
        return first, entry

    def rollback_point(self, index: int) -> tuple:
        """
        Find the snapshot a replay starting before entry ``index`` restores.

        Returns (index of the entry holding it, -1 for the base; the snapshot).
        """
        for j in range(index - 1, -1, -1):
            if self.entries[j].snapshot is not None:
                return j, self.entries[j].snapshot
        return -1, self.base

    def prune(self, now_s: float, max_delay_s: float) -> None:
        """Fold entries older than ``max_delay_s`` before ``now_s`` into the base."""
        horizon = now_s - max_delay_s
        k = -1
        for j, e in enumerate(self.entries):
            if e.t > horizon:
                break
            if e.snapshot is not None:
                k = j
        if k >= 0:
            self.base = self.entries[k].snapshot
            self.base_time_s = self.entries[k].t
            del self.entries[:k + 1]
