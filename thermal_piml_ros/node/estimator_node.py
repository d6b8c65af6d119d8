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
The rclpy node ``thermal_estimator``: prediction service, estimator topic, /diagnostics.

Interface (SPEC section 8, docs/ros_node.md):

* services ``~/predict_temperatures`` (thermal_piml_interfaces/PredictTemperatures) and
  ``~/forecast_temperatures`` (ForecastTemperatures);
* publishes ``~/thermal_state`` (ThermalState) at ``publish_rate_hz`` and
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at ``diagnostics_rate_hz``;
* subscribes ``~/thermal_loads`` (ThermalLoads), ``~/orbit_state`` (OrbitState)
  and ``~/measured_temperatures`` (sensor_msgs/Temperature, degrees Celsius as
  that message defines, ``header.frame_id`` a sensor of the sensor table
  ``sensors.*``, or ``'<surface>/<dense index>'``), each applied at its ``header.stamp``
  (the estimator's stamp rule: :mod:`thermal_piml_ros.estimation.estimator`).

The node is a thin shell: the estimator, the request handling and the limit
checks live in :mod:`thermal_piml_ros.estimation.estimator`, the parameter table in
:mod:`.parameters`, the status building in :mod:`.diagnostics`.

Threading (docs/ros_node.md, "Serving"): a MultiThreadedExecutor; the periodic update
and the inputs run in one mutually exclusive callback group, the service in a reentrant
group. The service callback validates the request and computes it within a bounded
compute pool (:mod:`thermal_piml_ros.estimation.request_pool`: as many computations at
once as cores, in the callback's thread when a slot is free, else queued; requests that
arrive together batched when ``service.max_batch`` > 1) and waits for its answer. The
executor has more threads than the pool can hold requests (the pool refuses beyond
its queue), so waiting requests never take the last threads from the estimator's
timer and inputs. The estimator state is guarded by a lock that is never
held during a service prediction. Orbit loads come from a beta grid
(:mod:`thermal_piml_ros.radiation.beta_grid`): no ray tracing during a request.

Run: ``python -m thermal_piml_ros.node.estimator_node --ros-args --params-file
config/thermal_estimator.yaml`` (or the console script ``thermal_estimator``).
"""
from __future__ import annotations

import array
import contextlib
import dataclasses
import functools
import gc
import logging
import os
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Temperature
from thermal_piml_interfaces.msg import OrbitState, ThermalLoads, ThermalState
from thermal_piml_interfaces.srv import ForecastTemperatures, PredictTemperatures

from thermal_piml_ros.common.constants import KELVIN_OFFSET
from thermal_piml_ros.common.cpu_threads import limit_blas_threads
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.jax_setup import configure_jax
from thermal_piml_ros.estimation.batched_prediction import ComputeBudget, PredictionBatcher
from thermal_piml_ros.estimation.deadline import DeadlineMonitor
from thermal_piml_ros.estimation.estimator import EstimatorConfig, ThermalEstimator
from thermal_piml_ros.estimation.forecast import run_forecast, warm_up_forecast
from thermal_piml_ros.estimation.limits import check_limits, SurfaceLimits
from thermal_piml_ros.estimation.model_set import default_orbit_loads, ModelSet
from thermal_piml_ros.estimation.prediction_service import prepare_prediction, solve_prepared
from thermal_piml_ros.estimation.request_pool import default_workers, RequestPool
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.models.checkpoints import default_checkpoint
from thermal_piml_ros.models.error_bounds import bounds_path, load_served_bounds, ServedBounds
from thermal_piml_ros.models.names import LEARNED_MODELS
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.node import diagnostics, parameters
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.physical_bounds import check_temperatures, physical_bounds
from thermal_piml_ros.radiation import cache as loads_cache
from thermal_piml_ros.radiation.beta_grid import BetaGrid

NODE_NAME = 'thermal_estimator'
CHECKPOINT_PARAMS = {'piml-a': 'checkpoints.piml_a', 'piml-as': 'checkpoints.piml_as',
                     'ann': 'checkpoints.ann'}
# QoS of every topic and service, chosen once (docs/ros_node.md, "QoS"). All volatile:
# nothing is latched, a late joiner waits one period for the next message.
# Service QoS: the default history of 10 lets Fast DDS drop responses under bursts from
# several clients (all responses go through one writer; docs/ros_node.md, "Serving").
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE)
# Sensor readings: best effort (a best-effort subscription matches both reliable and
# best-effort publishers, e.g. a driver using SensorDataQoS), depth 100 for bursts.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
# Loads and orbit state: best effort too (each message supersedes the one before, so a
# sample lost under load costs nothing), keep last 10.
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
# ~/thermal_state and /diagnostics: reliable (offered reliable matches reliable and
# best-effort subscribers), keep last 10 (the rclpy default; 1 s of states at 10 Hz).
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE)


def f64(x) -> array.array:
    """float64[] field value (an array.array is assigned without per-element checks)."""
    return array.array('d', np.ascontiguousarray(x, dtype=np.float64).tobytes())


def read_only(x) -> np.ndarray:
    """Return a read-only copy of ``x`` (a snapshot that no reader can change)."""
    y = np.array(x, dtype=float)
    y.setflags(write=False)
    return y


def i32(x) -> array.array:
    return array.array('i', [int(v) for v in x])


def with_bounds_note(message: str, note: str) -> str:
    """Return the response message with the reason there are no error bounds, if any."""
    return message if not note else f'{message}; {note}'


class RosLogHandler(logging.Handler):
    """Forward the core's ``logging`` records (cache misses, grid progress) to the node."""

    def __init__(self, logger):
        super().__init__(logging.INFO)
        self.ros_logger = logger

    def emit(self, record) -> None:
        try:
            text = f'{record.name.rsplit(".", 1)[-1]}: {record.getMessage()}'
            if record.levelno >= logging.ERROR:
                self.ros_logger.error(text)
            elif record.levelno >= logging.WARNING:
                self.ros_logger.warning(text)
            else:
                self.ros_logger.info(text)
        except Exception:     # noqa: BLE001 -- logging must never raise
            pass


def checkpoint_factory(resolved: dict):
    """create_model wrapper that reports a checkpoint file that does not exist."""
    def factory(name, physics, checkpoint=None):
        if checkpoint is not None and not resolved[name].exists():
            raise FileNotFoundError('file not found')
        return create_model(name, physics, checkpoint=checkpoint)
    return factory


class ThermalEstimatorNode(Node):
    """The ``thermal_estimator`` node (see the module docstring)."""

    def __init__(self, **kwargs):
        options = {**parameters.NODE_OPTIONS, **kwargs}
        try:
            super().__init__(NODE_NAME, **options)
        except ValueError as exc:     # an override rclpy cannot declare: an empty list
            if not options['automatically_declare_parameters_from_overrides']:
                raise
            raise parameters.OverridesNotDeclarable(one_line(exc)) from None
        if not options['automatically_declare_parameters_from_overrides']:
            self.get_logger().warning(parameters.UNCHECKED_WARNING)
        t_start = time.perf_counter()
        self.values, self.sc, rows = parameters.declare_parameters(self, load_spacecraft)
        self.rows = parameters.rows_by_name(rows)
        self.surface_names = list(self.sc.surface_names)
        v = self.values

        # ---------------------------------------------------------------- models
        resolved, ckpts = {}, {}
        for name, key in CHECKPOINT_PARAMS.items():
            if v[key]:
                resolved[name] = parameters.resolve_path(v[key])
                ckpts[name] = str(resolved[name])
        physics = PhysicsSolver(self.sc)
        self.models = ModelSet(physics, ckpts, fallback=v['fallback_model'],
                               factory=checkpoint_factory(resolved))
        for name, reason in self.models.fallback_reasons.items():
            self.get_logger().warning(f'{name} unavailable, falling back to '
                                      f'{self.models.fallback}: {reason}')
        self.error_bounds = self._load_error_bounds(resolved)
        core_log = logging.getLogger('thermal_piml_ros')
        core_log.setLevel(logging.INFO)
        core_log.propagate = False
        self._log_handler = RosLogHandler(self.get_logger())
        core_log.addHandler(self._log_handler)
        loads_cache.set_memory_limit(int(v['orbit_loads.cache_mb'] * 1e6))
        self.loads_grid = BetaGrid(self.sc, v['orbit_loads.beta_step_deg']).install()
        self.orbit_loads = default_orbit_loads(self.sc)
        self.bounds = physical_bounds(self.sc)
        self.sensors = parameters.sensor_table(v, self.sc)
        self.estimator = self._start_estimator()
        self.limits = self._surface_limits()
        self.lock = threading.Lock()           # guards self.estimator
        # the estimate as of the last change, for readers that must not wait for the lock
        # (requests with an empty start state); replaced, never modified in place
        self._estimate = read_only(self.estimator.T)
        self.stats_lock = threading.Lock()     # guards the request counters
        self.requests = 0
        self.failed_requests = 0
        self.deadlines = DeadlineMonitor(1.0 / v['publish_rate_hz'])
        self._misses_at_diag = 0
        self._errors_at_diag = 0
        self._rejected_at_diag = 0
        self._clamps_at_diag = 0
        self._errors_logged = 0
        self._clamps_logged = 0
        self.withheld_states = 0
        self._last_update_wall = time.monotonic()
        self.batcher = PredictionBatcher(self.models, v['service.max_batch'])
        workers = v['service.workers'] or default_workers()
        # forecasts take at most workers - 1 threads: a prediction never waits behind them
        self.pool = RequestPool(workers=workers, max_pending=v['service.max_pending'],
                                max_batch=v['service.max_batch'],
                                gather_s=v['service.batch_gather_s'], name='predict',
                                kind_limits={'forecast': max(1, workers - 1)})
        self.pool.register_batcher('predict', self.batcher)
        self.budget = ComputeBudget(self.models, v['service.max_compute_s'])
        self.budget.calibrate()
        self._stop = threading.Event()
        # Before the service appears: the beta grid into memory (when it is on disk; else
        # it is computed in the background) and the batch shapes of the default horizon.
        t = time.perf_counter()
        self._grid_missing = self.loads_grid.missing()
        if not self._grid_missing:
            self.loads_grid.fill()
        self.models.warm_up_s['beta grid'] = time.perf_counter() - t
        self.batcher.warm_up(self.models.physics.n_steps(v['default_horizon_s']))
        self.models.warm_up_s['batch shapes'] = self.batcher.compile_wanted()
        self.batcher.start()
        self._background = threading.Thread(target=self._compute_grid_in_background,
                                            daemon=True, name='beta-grid')

        # ---------------------------------------------------------------- ROS entities
        self.state_group = MutuallyExclusiveCallbackGroup()
        self.service_group = ReentrantCallbackGroup()
        # No QoS event handlers of our own: rclpy's defaults (warnings on an incompatible
        # QoS or type) are two waitables per publisher or subscription, which every executor
        # wake walks in Python (three or more wakes per request). The peer's default handler
        # still reports a mismatch, and a best-effort volatile subscription is compatible
        # with any reliability or durability offered.
        pub_events = PublisherEventCallbacks(use_default_callbacks=False)
        sub_events = SubscriptionEventCallbacks(use_default_callbacks=False)
        self.state_pub = self.create_publisher(ThermalState, '~/thermal_state', STATE_QOS,
                                               event_callbacks=pub_events)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS,
                                              event_callbacks=pub_events)
        self.create_subscription(ThermalLoads, '~/thermal_loads', self.loads_callback,
                                 INPUT_QOS, callback_group=self.state_group,
                                 event_callbacks=sub_events)
        self.create_subscription(OrbitState, '~/orbit_state', self.orbit_callback, INPUT_QOS,
                                 callback_group=self.state_group, event_callbacks=sub_events)
        self.create_subscription(Temperature, '~/measured_temperatures',
                                 self.measurement_callback, SENSOR_QOS,
                                 callback_group=self.state_group, event_callbacks=sub_events)
        self.update_timer = self.create_timer(1.0 / v['publish_rate_hz'], self.update_callback,
                                              callback_group=self.state_group)
        self.diag_timer = self.create_timer(1.0 / v['diagnostics_rate_hz'],
                                            self.diagnostics_callback,
                                            callback_group=self.state_group,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.add_on_set_parameters_callback(self.validate_parameters_callback)
        self.add_post_set_parameters_callback(self.apply_parameters_callback)
        # The service comes last: once it is visible, models are warm and requests are fast.
        self.models.warm_up_s['forecast'] = warm_up_forecast(self.models)
        self.service = self.create_service(PredictTemperatures, '~/predict_temperatures',
                                           self.predict_callback, qos_profile=SERVICE_QOS,
                                           callback_group=self.service_group)
        self.forecast_service = self.create_service(
            ForecastTemperatures, '~/forecast_temperatures', self.forecast_callback,
            qos_profile=SERVICE_QOS, callback_group=self.service_group)
        self._background.start()
        warm = ', '.join(f'{k} {1e3 * s:.0f} ms' for k, s in self.models.warm_up_s.items())
        self.get_logger().info(
            f'ready in {time.perf_counter() - t_start:.1f} s: spacecraft {self.sc.name} '
            f'({self.sc.n_dense} dense nodes), default model {v["default_model"]} '
            f'(in use: {self.models.in_use(v["default_model"])}), estimator '
            f'{self.models.in_use(v["estimator_model"])}; {self.sensors.describe()}; '
            f'warm-up: {warm}; request pool '
            f'{self.pool.workers} thread(s), budget {v["service.max_compute_s"]:g} s '
            f'(calibrated {1e9 * self.budget.seconds_per_node_step:.1f} ns per node-step)')

    def _compute_grid_in_background(self) -> None:
        """
        Compute the beta-grid tables missing from the disk cache, once, at low CPU priority.

        They are then loaded as far as the cache cap allows.
        """
        missing = self._grid_missing
        if not missing:
            return
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)
        except (AttributeError, OSError):
            pass
        self.get_logger().warning(
            f'beta grid: {len(missing)} of {len(self.loads_grid.betas)} loads tables not in '
            f'the disk cache; computing them in the background (about 1.5 s each, once); '
            f'until then a request at a beta they cover waits for them')
        try:
            self.loads_grid.fill(stop=self._stop)
        except Exception as exc:     # noqa: BLE001 -- serving still works, only slower
            self.get_logger().error(f'beta grid: {one_line(exc)}')

    def close(self) -> None:
        """Stop the background work and the request pool (queued requests are refused)."""
        self._stop.set()
        self.batcher.stop()
        self.pool.shutdown(timeout_s=0.5)
        st = self.pool.stats
        self.get_logger().info(
            f'request pool: {st.submitted} requests, {st.refused} refused as busy, '
            f'{st.batches} batches of {st.batched_requests} requests (largest {st.largest_batch})')
        logging.getLogger('thermal_piml_ros').removeHandler(self._log_handler)

    # ------------------------------------------------------------------ settings
    def _start_estimator(self) -> ThermalEstimator:
        """
        Build the estimator, after the start-up checks.

        The initial temperature must be within the physical bounds and the estimator
        model able to propagate by one update period (else
        :class:`parameters.ParameterError`, naming the parameter).
        """
        v = self.values
        est_model, _ = self.models.get(v['estimator_model'])
        try:
            est = ThermalEstimator(self.sc, est_model, self._estimator_config(),
                                   v['initial_temperature_k'], orbit_loads=self.orbit_loads,
                                   sensors=self.sensors)
        except ValueError as exc:
            raise parameters.ParameterError(
                f"parameter 'initial_temperature_k': {one_line(exc)}") from None
        try:
            est.check_model(1.0 / v['publish_rate_hz'])
        except ValueError as exc:
            raise parameters.ParameterError(
                f"parameter 'estimator_model': {self.models.in_use(v['estimator_model'])} "
                f'{one_line(exc)}') from None
        return est

    def _estimator_config(self) -> EstimatorConfig:
        v = self.values
        return EstimatorConfig(
            process_noise_k2_per_s=v['estimator.process_noise_k2_per_s'],
            initial_variance_k2=v['estimator.initial_variance_k2'],
            measurement_variance_k2=v['estimator.measurement_variance_k2'],
            correlation_length_m=v['estimator.correlation_length_m'],
            innovation_gate_sigma=v['estimator.innovation_gate_sigma'],
            reacquire_count=v['estimator.reacquire_count'],
            input_timeout_s=v['input_timeout_s'],
            max_gap_s=v['estimator.max_gap_s'],
            max_clock_skew_s=v['estimator.max_clock_skew_s'],
            max_delay_s=v['estimator.max_delay_s'])

    def _surface_limits(self) -> dict:
        v = self.values
        return {s: SurfaceLimits(v[f'limits.{s}.min_k'], v[f'limits.{s}.max_k'],
                                 v[f'limits.{s}.warn_margin_k']) for s in self.surface_names}

    def clock_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ parameters
    def validate_parameters_callback(self, params) -> SetParametersResult:
        """Reject a runtime change that the table or the cross checks refuse."""
        candidate = dict(self.values)
        for p in params:
            row = self.rows.get(p.name)
            if row is None:
                # rclpy lets an undeclared name through when it is falsy ('': its check
                # is any(names)), so refuse names that are not declared here.
                if not p.name or not self.has_parameter(p.name):
                    return SetParametersResult(
                        successful=False,
                        reason=f'parameter {p.name[:80]!r}: not a parameter of {NODE_NAME}')
                continue
            problem = parameters.value_problem(row, p.value)
            if problem:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{p.name}': {problem}")
            candidate[p.name] = p.value
        for name, problem in parameters.cross_problems(candidate, self.surface_names):
            return SetParametersResult(successful=False, reason=f"parameter '{name}': {problem}")
        return SetParametersResult(successful=True)

    def apply_parameters_callback(self, params) -> None:
        """Apply accepted runtime changes (limits, rates, tuning, default model)."""
        changed = set()
        for p in params:
            if p.name in self.rows:
                value = p.value
                if isinstance(self.rows[p.name].default, float) and isinstance(value, int):
                    value = float(value)
                self.values[p.name] = value
                changed.add(p.name)
        if not changed:
            return
        self.limits = self._surface_limits()
        with self.lock:
            self.estimator.config = self._estimator_config()
        if 'publish_rate_hz' in changed:
            period = 1.0 / self.values['publish_rate_hz']
            self.update_timer.timer_period_ns = int(period * 1e9)
            self.deadlines.period_s = period
        if 'diagnostics_rate_hz' in changed:
            self.diag_timer.timer_period_ns = int(1e9 / self.values['diagnostics_rate_hz'])
        self.get_logger().info('parameters updated: ' + ', '.join(
            f'{n}={self.values[n]}' for n in sorted(changed)))

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def _stamp_s(header) -> float:
        """``header.stamp`` in seconds (0: unset); the estimator applies its stamp rule."""
        return header.stamp.sec + 1e-9 * header.stamp.nanosec

    def loads_callback(self, msg: ThermalLoads) -> None:
        """
        Apply dense loads from their stamp on.

        Refused (counted in /diagnostics) outside the physical bounds or the stamp bounds.
        """
        now = self.clock_s()
        try:
            with self._changing_estimate() as est:
                est.receive_loads(np.asarray(msg.loads_w, float), self._stamp_s(msg.header),
                                  now)
        except (ValueError, TypeError) as exc:      # counted by set_loads
            self.get_logger().warning(f'~/thermal_loads ignored: {one_line(exc)}',
                                      throttle_duration_sec=5.0)

    def orbit_callback(self, msg: OrbitState) -> None:
        now = self.clock_s()
        try:
            with self.lock:
                beta, angle = self.estimator.check_orbit(msg.beta_deg, msg.orbit_angle_deg)
            Q, _ = self.orbit_loads(beta, angle)          # outside the lock (slow once per beta)
            with self._changing_estimate() as est:
                est.receive_orbit(beta, angle, self._stamp_s(msg.header), now,
                                  msg.orbit_number, msg.in_eclipse, loads_w=Q)
        except (ValueError, TypeError) as exc:      # counted by check_orbit / set_orbit
            self.get_logger().warning(f'~/orbit_state ignored: {one_line(exc)}',
                                      throttle_duration_sec=5.0)

    def measurement_callback(self, msg: Temperature) -> None:
        """
        Apply a point reading in degrees Celsius at its stamp.

        The estimator's stamp rule; refusals are counted by the estimator.
        """
        now = self.clock_s()
        with self._changing_estimate() as est:
            try:
                node = est.parse_frame_id(msg.header.frame_id)
                est.receive_measurement(node, msg.temperature + KELVIN_OFFSET, msg.variance,
                                        self._stamp_s(msg.header), now)
                return
            except ValueError as exc:
                error = exc
        self.get_logger().warning(f'~/measured_temperatures ignored: {one_line(error)}',
                                  throttle_duration_sec=5.0)

    # ------------------------------------------------------------------ periodic
    def update_callback(self) -> None:
        """
        Propagate the estimate to the node clock and publish ~/thermal_state.

        A divergent propagation keeps the last good estimate (ERROR, counted); a clamped
        one is a WARN; a state that fails the physical-bounds check is never published.
        """
        t0 = time.perf_counter()
        self._last_update_wall = time.monotonic()
        now = self.get_clock().now()
        now_s = now.nanoseconds * 1e-9
        with self._changing_estimate() as est:
            try:
                est.propagate_to(now_s)
            except Exception as exc:     # noqa: BLE001 -- keep publishing, report in diagnostics
                est.counters.errors += 1
                est.counters.last_error = one_line(exc)
            c = est.counters
            errors, clamps, last_error = c.errors, c.clamps, c.last_error
            snap = est.snapshot()
        log = self.get_logger()
        if errors > self._errors_logged:
            log.error(f'propagation failed ({errors - self._errors_logged} new, {errors} in '
                      f'all), estimate kept at the last good one: {last_error}',
                      throttle_duration_sec=5.0)
            self._errors_logged = errors
        if clamps > self._clamps_logged:
            log.warning(f'estimate clamped to the physical bounds '
                        f'{self.bounds.describe()} ({clamps} times in all)',
                        throttle_duration_sec=5.0)
            self._clamps_logged = clamps
        try:
            check_temperatures('~/thermal_state', snap['temperatures_k'], self.sc)
        except ValueError as exc:
            self.withheld_states += 1
            log.error(f'~/thermal_state not published: {one_line(exc)}',
                      throttle_duration_sec=5.0)
            self.deadlines.record(now_s, time.perf_counter() - t0)
            return
        msg = ThermalState()
        msg.header.stamp = now.to_msg()
        msg.header.frame_id = self.values['frame_id']
        msg.model = self.models.in_use(self.values['estimator_model'])
        msg.surface_names = self.surface_names
        msg.nodalization = i32(snap['nodalization'])
        msg.temperatures_k = f64(snap['temperatures_k'])
        msg.surface_min_k = f64(snap['surface_min_k'])
        msg.surface_max_k = f64(snap['surface_max_k'])
        msg.surface_mean_k = f64(snap['surface_mean_k'])
        self.state_pub.publish(msg)
        self.deadlines.record(now_s, time.perf_counter() - t0)

    def diagnostics_callback(self) -> None:
        """
        Publish /diagnostics, on the steady clock.

        It goes on when the node clock stops (e.g. ``use_sim_time`` without /clock) and
        then reports the estimator as STALE.
        """
        now = self.get_clock().now()
        now_s = now.nanoseconds * 1e-9
        with self.lock:
            est = self.estimator
            mins, maxs, means = est.stats()
            finite = bool(np.all(np.isfinite(est.T)))
            last_input = est.last_input_s()
            c = dataclasses.replace(est.counters)
            source = est.loads_source
        prefix = self.get_name()
        hw = self.sc.name
        statuses = diagnostics.surface_statuses(
            check_limits(self.surface_names, mins, maxs, means, self.limits), prefix, hw)
        misses = self.deadlines.misses
        v = self.values
        with self.stats_lock:
            requests, failed = self.requests, self.failed_requests
        rejected = c.rejected_measurements + c.rejected_loads + c.rejected_orbit
        period = 1.0 / v['publish_rate_hz']
        info = diagnostics.HealthInfo(
            default_model=v['default_model'],
            default_model_in_use=self.models.in_use(v['default_model']),
            estimator_model=v['estimator_model'],
            estimator_model_in_use=self.models.in_use(v['estimator_model']),
            fallback_model=self.models.fallback,
            fallback_reasons=dict(self.models.fallback_reasons),
            physics_floor=self.models.floor_counts_of_served(),
            input_age_s=None if last_input is None else max(now_s - last_input, 0.0),
            input_timeout_s=v['input_timeout_s'], loads_source=source, clock_s=now_s,
            deadline_misses=misses, deadline_misses_recent=misses - self._misses_at_diag,
            last_tick_s=self.deadlines.last_duration_s, max_tick_s=self.deadlines.max_duration_s,
            propagation_errors=c.errors, last_error=c.last_error,
            error_recent=c.errors > self._errors_at_diag, estimate_finite=finite,
            measurements=c.measurements, rejected_measurements=c.rejected_measurements,
            requests=requests, failed_requests=failed, publish_rate_hz=v['publish_rate_hz'],
            rejected_frames=c.rejected_frames, rejected_bounds=c.rejected_bounds,
            rejected_gate=c.rejected_gate, reacquired=c.reacquired,
            rejected_loads=c.rejected_loads, rejected_orbit=c.rejected_orbit,
            rejected_future_stamp=c.rejected_future_stamp,
            rejected_too_late=c.rejected_too_late, late_inputs=c.late_inputs,
            inputs_rejected_recent=rejected - self._rejected_at_diag,
            clamps=c.clamps, clamps_recent=c.clamps - self._clamps_at_diag, resets=c.resets,
            withheld_states=self.withheld_states,
            update_age_s=time.monotonic() - self._last_update_wall,
            stale_after_s=max(3.0 * period, 1.0),
            use_sim_time=bool(self.get_parameter('use_sim_time').value))
        self._misses_at_diag, self._errors_at_diag = misses, c.errors
        self._rejected_at_diag, self._clamps_at_diag = rejected, c.clamps
        statuses.append(diagnostics.health_status(info, prefix, hw))
        self.diag_pub.publish(diagnostics.to_msg(statuses, now.to_msg()))

    # ------------------------------------------------------------------ service
    def _load_error_bounds(self, checkpoints: dict) -> ServedBounds:
        """
        Load error_bounds.json from the folder of piml-a's checkpoint (else shipped models/).

        A file that cannot be used is a warning: the node serves without bounds.
        """
        checkpoints = {n: checkpoints.get(n) or default_checkpoint(n) for n in LEARNED_MODELS}
        path = bounds_path(checkpoints['piml-a'])
        try:
            served = load_served_bounds(path, self.sc, checkpoints)
        except (ValueError, OSError) as exc:
            self.get_logger().warning(f'no error bounds: {one_line(exc)}')
            return ServedBounds(None, checkpoints, one_line(exc))
        if served.bounds is None:
            self.get_logger().info(f'no error bounds ({served.why})')
        return served

    @contextlib.contextmanager
    def _changing_estimate(self):
        """Hold the estimator lock; on leaving, publish the estimate to lock-free readers."""
        with self.lock:
            try:
                yield self.estimator
            finally:
                self._estimate = read_only(self.estimator.T)

    def _current_estimate(self) -> np.ndarray:
        """
        Return the estimate as of its last change, without waiting for the estimator lock.

        A request never waits for a propagation or a Kalman update in progress (1-7 ms
        under load); it gets the estimate from before it, as if it had come a moment
        earlier.
        """
        return self._estimate

    def _solve(self, prep):
        return solve_prepared(self.models, prep)

    def executor_threads(self) -> int:
        """
        Count the executor threads the node needs.

        Every request the pool may hold (queued or running) can block one while it waits
        for its answer, and the estimator's callbacks still find free ones (the pool
        refuses beyond ``service.max_pending``).
        """
        return self.pool.max_pending + self.pool.workers + 4

    def predict_callback(self, request, response):
        """~/predict_temperatures: a bad request gets success = false and says why."""
        v = self.values
        response.surface_names = self.surface_names
        try:
            prep = prepare_prediction(
                self.models, model=request.model, horizon_s=request.horizon_s,
                initial_temperatures_k=np.asarray(request.initial_temperatures_k, float),
                loads_w=np.asarray(request.loads_w, float), beta_deg=request.beta_deg,
                orbit_angle_deg=request.orbit_angle_deg, default_model=v['default_model'],
                default_horizon_s=v['default_horizon_s'],
                current_estimate=self._current_estimate, orbit_loads=self.orbit_loads)
            self.budget.max_compute_s = v['service.max_compute_s']
            self.budget.check(prep)
            res = self.pool.run('predict', self._solve, prep,
                                batch_key=self.batcher.batch_key(prep))
        except Exception as exc:     # noqa: BLE001 -- every failure is an answer, never a crash
            with self.stats_lock:
                self.requests += 1
                self.failed_requests += 1
            response.success = False
            response.message = one_line(exc)
            response.model = request.model
            self.get_logger().warning(f'predict_temperatures refused: {response.message}',
                                      throttle_duration_sec=1.0)
            return response
        with self.stats_lock:
            self.requests += 1
        response.success = True
        response.message = res.message
        response.model = res.model
        response.nodalization = i32(res.nodalization)
        response.temperatures_k = f64(res.temperatures_k)
        response.surface_min_k = f64(res.surface_min_k)
        response.surface_max_k = f64(res.surface_max_k)
        response.surface_mean_k = f64(res.surface_mean_k)
        response.compute_time_s = float(res.compute_time_s)
        bounds, coverage, note = self.error_bounds.lookup(res.model, prep.horizon_s,
                                                          res.bounds_regime)
        if bounds is not None:
            response.surface_error_bound_k = f64(bounds.max(axis=0))
            response.surface_min_error_bound_k = f64(bounds[0])
            response.surface_max_error_bound_k = f64(bounds[1])
            response.surface_mean_error_bound_k = f64(bounds[2])
        response.coverage = float(coverage)
        response.physics_floor = bool(res.physics_floor)
        response.message = with_bounds_note(response.message, note)
        return response

    def forecast_callback(self, request, response):
        """
        Answer ~/forecast_temperatures: request -> :func:`run_forecast` -> response.

        Every failure is an answer with success = false and one line.
        """
        response.surface_names = self.surface_names
        try:
            if request.use_current_orbit:
                with self.lock:
                    fix = self.estimator.orbit
                    if fix is None:
                        raise ValueError('use_current_orbit: no ~/orbit_state received yet')
                    beta, angle = fix.beta_deg, self.estimator.orbit_angle_at(self.clock_s())
            else:
                beta, angle = request.beta_deg, request.orbit_angle_deg
            job = functools.partial(
                run_forecast, self.models, model=request.model,
                default_model=self.values['default_model'],
                initial_temperatures_k=np.asarray(request.initial_temperatures_k, float),
                current_estimate=self._current_estimate, beta_deg=beta, orbit_angle_deg=angle,
                horizon_s=request.horizon_s, output_interval_s=request.output_interval_s,
                schedule_surface=list(request.schedule_surface),
                schedule_start_s=list(request.schedule_start_s),
                schedule_end_s=list(request.schedule_end_s),
                schedule_power_w=list(request.schedule_power_w),
                orbit_loads=self.orbit_loads, limits=dict(self.limits),
                want_dense=bool(request.want_dense), error_bounds=self.error_bounds)
            # within the request pool's bound, like predictions
            res = self.pool.run('forecast', lambda _: job(), None)
        except Exception as exc:     # noqa: BLE001 -- every failure is an answer, never a crash
            response.success = False
            response.message = one_line(exc)
            response.model = request.model
            self.get_logger().warning(f'forecast_temperatures refused: {response.message}',
                                      throttle_duration_sec=1.0)
            return response
        names = res.surface_names
        response.success = True
        response.message = res.message
        response.model = res.model
        response.times_s = f64(res.times_s)
        response.surface_min_k = f64(res.surface_min_k.reshape(-1))
        response.surface_max_k = f64(res.surface_max_k.reshape(-1))
        response.surface_mean_k = f64(res.surface_mean_k.reshape(-1))
        if res.temperatures_k is not None:
            response.temperatures_k = f64(res.temperatures_k.reshape(-1))
        for key in ('min_K', 'min_at_s', 'max_K', 'max_at_s'):
            setattr(response, f'extreme_{key.lower()}', f64([res.extremes[s][key] for s in names]))
        response.first_warn_s = f64([-1.0 if res.first_warn_s[s] is None else res.first_warn_s[s]
                                     for s in names])
        response.first_error_s = f64([-1.0 if res.first_error_s[s] is None
                                      else res.first_error_s[s] for s in names])
        response.segment_end_s = f64(res.segment_end_s)
        response.nodalizations = i32(np.asarray(res.nodalizations, int).reshape(-1))
        response.compute_time_s = float(res.compute_time_s)
        bounds = res.error_bounds_k
        if bounds is not None:                 # (T, 3, S) -> T * S row-major
            response.surface_error_bound_k = f64(bounds.max(axis=1).reshape(-1))
            response.surface_min_error_bound_k = f64(bounds[:, 0].reshape(-1))
            response.surface_max_error_bound_k = f64(bounds[:, 1].reshape(-1))
            response.surface_mean_error_bound_k = f64(bounds[:, 2].reshape(-1))
        response.coverage = float(res.coverage)
        response.physics_floor = bool(res.physics_floor)
        response.message = with_bounds_note(response.message,
                                            '' if bounds is not None else res.bounds_note)
        return response


def create_node() -> ThermalEstimatorNode:
    """
    Create the node, with the overrides declared automatically where rclpy can.

    Without them (an override is an empty list, which rclpy cannot declare) the node
    still starts, with one warning that unknown names go unreported.
    """
    try:
        return ThermalEstimatorNode()
    except parameters.OverridesNotDeclarable:
        return ThermalEstimatorNode(automatically_declare_parameters_from_overrides=False)


def freeze_start_up_objects() -> None:
    """
    Move the objects made at start-up out of the garbage collector's reach (``gc.freeze``).

    The models, compiled functions and tables are about 290,000 objects that live as long
    as the node. A full collection walked them all: 340 ms on this 2-core machine, a
    stall of every request in flight whenever Python's thresholds started one. Frozen,
    a full collection only walks what requests allocate.
    """
    gc.collect()
    gc.freeze()


def main(args=None) -> int:
    """Console script ``thermal_estimator``: exit 0 on SIGINT/SIGTERM, 2 on bad parameters."""
    limit_blas_threads()
    configure_jax()
    try:
        rclpy.init(args=args)
    except Exception as exc:     # noqa: BLE001 -- e.g. an unreadable params file
        print(f'{NODE_NAME}: error: {one_line(exc)}', file=sys.stderr)
        return 2
    node = None
    executor = None
    rc = 0
    try:
        node = create_node()
        freeze_start_up_objects()
        executor = MultiThreadedExecutor(num_threads=node.executor_threads())
        rclpy.spin(node, executor=executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except parameters.ParameterError as exc:
        print(f'{NODE_NAME}: error: {one_line(exc)}', file=sys.stderr)
        rc = 2
    except (ValueError, OSError) as exc:
        print(f'{NODE_NAME}: error: {one_line(exc)}', file=sys.stderr)
        rc = 1
    finally:
        if node is not None:
            node.close()
        if executor is not None:
            executor.shutdown(timeout_sec=0.5)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    _exit_if_callbacks_still_running(rc)
    return rc


def _exit_if_callbacks_still_running(rc: int) -> None:
    """
    End the process now when executor threads are still busy.

    E.g. a request with a six-hour horizon: the interpreter would otherwise join them,
    and a stop must take well under 2 s. Their answers could not be sent any more anyway.
    """
    busy = [t for t in threading.enumerate()
            if t is not threading.main_thread() and t.is_alive() and not t.daemon]
    if busy:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)


if __name__ == '__main__':
    sys.exit(main())
