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
REP-107 diagnostics of the thermal_estimator node.

The statuses are built by pure functions into plain :class:`Status` records
(testable without ROS); :func:`to_msg` turns them into a
``diagnostic_msgs/DiagnosticArray`` for ``/diagnostics``.

Published per diagnostics period:

* one status per surface, ``<node>: surface <name>``: OK inside its operating
  limits, WARN within ``warn_margin_k`` of a limit, ERROR outside (values:
  min/max/mean of the estimate and the limits);
* one status ``<node>: estimator`` for the estimator's health: the model in use
  and any fallback (WARN, naming the reason), the age of the last input (WARN
  when stale or none yet), deadline misses in the last period (WARN),
  inputs refused in the last period (WARN: readings, loads or orbit states outside
  the physical bounds, gated readings, bad frames), an estimate clamped to the
  physical bounds in the last period (WARN), propagation errors (ERROR: the
  estimate was kept at the last good one), no estimator update for
  ``stale_after_s`` (STALE, e.g. ``use_sim_time`` without ``/clock``), and counters
  (``physics_floor.<model>``: the predictions and forecasts a PIML model served, at
  least in part, by its physics floor because the input lay outside its training data).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

from thermal_piml_ros.estimation.limits import ERROR, LEVEL_NAMES, LimitCheck, OK, STALE, WARN


@dataclass(frozen=True)
class Status:
    """One DiagnosticStatus as plain data (level: 0 OK, 1 WARN, 2 ERROR, 3 STALE)."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: tuple = ()

    @property
    def level_name(self) -> str:
        return LEVEL_NAMES.get(self.level, str(self.level))

    def value(self, key: str):
        return dict(self.values).get(key)


def _fmt(x) -> str:
    if isinstance(x, float):
        return f'{x:.6g}'
    return str(x)


def surface_statuses(checks: Sequence[LimitCheck], prefix: str, hardware_id: str) -> list:
    """One :class:`Status` per surface limit check."""
    out = []
    for c in checks:
        values = (('min_K', _fmt(c.min_k)), ('max_K', _fmt(c.max_k)), ('mean_K', _fmt(c.mean_k)),
                  ('limit_min_K', _fmt(c.limits.min_k)), ('limit_max_K', _fmt(c.limits.max_k)),
                  ('warn_margin_K', _fmt(c.limits.warn_margin_k)))
        out.append(Status(f'{prefix}: surface {c.surface}', c.level, c.message, hardware_id,
                          values))
    return out


@dataclass
class HealthInfo:
    """Everything the estimator-health status reports."""

    default_model: str
    default_model_in_use: str
    estimator_model: str
    estimator_model_in_use: str
    fallback_model: str
    fallback_reasons: Mapping[str, str] = field(default_factory=dict)
    physics_floor: Mapping[str, int] = field(default_factory=dict)   # model: requests floored
    input_age_s: float | None = None          # None: no input yet
    input_timeout_s: float = 5.0
    loads_source: str = 'none'
    clock_s: float | None = None
    deadline_misses: int = 0
    deadline_misses_recent: int = 0
    last_tick_s: float = 0.0
    max_tick_s: float = 0.0
    propagation_errors: int = 0
    last_error: str = ''
    error_recent: bool = False
    estimate_finite: bool = True
    measurements: int = 0
    rejected_measurements: int = 0
    requests: int = 0
    failed_requests: int = 0
    publish_rate_hz: float = 0.0
    rejected_frames: int = 0
    rejected_bounds: int = 0                  # readings outside the physical bounds
    rejected_gate: int = 0                    # readings refused by the innovation gate
    reacquired: int = 0
    rejected_loads: int = 0
    rejected_orbit: int = 0
    rejected_future_stamp: int = 0            # inputs stamped beyond the clock-skew bound
    rejected_too_late: int = 0                # inputs older than max_delay_s
    late_inputs: int = 0                      # late inputs applied at their stamp (replays)
    inputs_rejected_recent: int = 0           # refused inputs since the last status
    clamps: int = 0
    clamps_recent: int = 0
    resets: int = 0
    withheld_states: int = 0
    update_age_s: float | None = None         # wall time since the last estimator update
    stale_after_s: float = 1.0
    use_sim_time: bool = False


def health_status(h: HealthInfo, prefix: str, hardware_id: str) -> Status:
    """Return the estimator-health :class:`Status` (worst condition sets the level)."""
    level, parts = OK, []
    if h.update_age_s is not None and h.update_age_s > h.stale_after_s:
        level = STALE
        why = (': use_sim_time is true and /clock does not advance' if h.use_sim_time
               else '')
        parts.append(f'estimate not updated for {h.update_age_s:.1f} s{why}')
    if not h.estimate_finite:
        level = max(level, ERROR)
        parts.append('estimate is not finite')
    if h.error_recent:
        level = max(level, ERROR)
        parts.append(f'propagation failed, estimate kept at the last good one: {h.last_error}')
    if h.clamps_recent:
        level = max(level, WARN)
        parts.append('estimate clamped to the physical bounds')
    if h.inputs_rejected_recent:
        level = max(level, WARN)
        parts.append(f'{h.inputs_rejected_recent} inputs refused in the last period '
                     f'(measurements {h.rejected_measurements}, loads {h.rejected_loads}, '
                     f'orbit {h.rejected_orbit} in all)')
    if h.fallback_reasons:
        level = max(level, WARN)
        for name, reason in h.fallback_reasons.items():
            parts.append(f'{name} in fallback to {h.fallback_model}: {reason}')
    if h.input_age_s is None:
        level = max(level, WARN)
        parts.append('no loads, orbit or measurement input received yet')
    elif h.input_age_s > h.input_timeout_s:
        level = max(level, WARN)
        parts.append(f'inputs stale: last input {h.input_age_s:.1f} s ago '
                     f'(timeout {h.input_timeout_s:g} s)')
    if h.deadline_misses_recent:
        level = max(level, WARN)
        parts.append(f'{h.deadline_misses_recent} deadline misses in the last period')
    if not parts:
        parts.append(f'estimating with {h.estimator_model_in_use}, serving '
                     f'{h.default_model_in_use}')
    values = [
        ('default_model', h.default_model),
        ('default_model_in_use', h.default_model_in_use),
        ('estimator_model', h.estimator_model),
        ('estimator_model_in_use', h.estimator_model_in_use),
        ('fallback_model', h.fallback_model),
    ]
    values += [(f'fallback_reason.{k}', v) for k, v in h.fallback_reasons.items()]
    values += [(f'physics_floor.{k}', str(int(v))) for k, v in h.physics_floor.items()]
    values += [
        ('input_age_s', 'none' if h.input_age_s is None else _fmt(float(h.input_age_s))),
        ('loads_source', h.loads_source),
        ('clock_s', 'none' if h.clock_s is None else _fmt(float(h.clock_s))),
        ('publish_rate_hz', _fmt(float(h.publish_rate_hz))),
        ('deadline_misses', str(h.deadline_misses)),
        ('last_update_ms', _fmt(1e3 * h.last_tick_s)),
        ('max_update_ms', _fmt(1e3 * h.max_tick_s)),
        ('propagation_errors', str(h.propagation_errors)),
        ('last_error', h.last_error or 'none'),
        ('measurements_applied', str(h.measurements)),
        ('measurements_rejected', str(h.rejected_measurements)),
        ('measurements_rejected_frame', str(h.rejected_frames)),
        ('measurements_rejected_bounds', str(h.rejected_bounds)),
        ('measurements_rejected_gate', str(h.rejected_gate)),
        ('measurements_reacquired', str(h.reacquired)),
        ('loads_rejected', str(h.rejected_loads)),
        ('orbit_rejected', str(h.rejected_orbit)),
        ('inputs_rejected_future_stamp', str(h.rejected_future_stamp)),
        ('inputs_rejected_too_late', str(h.rejected_too_late)),
        ('inputs_applied_late', str(h.late_inputs)),
        ('state_clamps', str(h.clamps)),
        ('propagation_resets', str(h.resets)),
        ('states_withheld', str(h.withheld_states)),
        ('update_age_s', 'none' if h.update_age_s is None else _fmt(float(h.update_age_s))),
        ('use_sim_time', str(h.use_sim_time).lower()),
        ('requests', str(h.requests)),
        ('failed_requests', str(h.failed_requests)),
    ]
    return Status(f'{prefix}: estimator', level, '; '.join(parts), hardware_id, tuple(values))


def to_msg(statuses: Sequence[Status], stamp):
    """diagnostic_msgs/DiagnosticArray of ``statuses`` with ``header.stamp = stamp``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    for s in statuses:
        arr.status.append(DiagnosticStatus(
            level=bytes([int(s.level)]), name=s.name, message=s.message,
            hardware_id=s.hardware_id,
            values=[KeyValue(key=str(k), value=str(v)) for k, v in s.values]))
    return arr


def from_msg(status) -> Status:
    """Plain :class:`Status` of a received diagnostic_msgs/DiagnosticStatus."""
    level = status.level
    level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
    return Status(status.name, int(level), status.message, status.hardware_id,
                  tuple((kv.key, kv.value) for kv in status.values))
