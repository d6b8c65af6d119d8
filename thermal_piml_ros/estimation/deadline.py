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
