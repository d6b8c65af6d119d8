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

"""Deadline monitor: estimator ticks that run late, counted and reported in ``/diagnostics``."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class DeadlineMonitor:
    """Counts periodic ticks that overran their period or came late (clock time)."""

    period_s: float
    overruns: int = 0
    late: int = 0
    ticks: int = 0
    last_duration_s: float = 0.0
    max_duration_s: float = 0.0
    _last_tick_s: float | None = field(default=None, repr=False)

    def record(self, clock_s: float, duration_s: float) -> None:
        self.ticks += 1
        self.last_duration_s = duration_s
        self.max_duration_s = max(self.max_duration_s, duration_s)
        if duration_s > self.period_s:
            self.overruns += 1
        if self._last_tick_s is not None and clock_s - self._last_tick_s > 2.0 * self.period_s:
            self.late += 1
        self._last_tick_s = clock_s

    @property
    def misses(self) -> int:
        return self.overruns + self.late
