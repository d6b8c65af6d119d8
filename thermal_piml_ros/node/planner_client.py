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
A planner-style client of ``~/predict_temperatures`` and ``~/forecast_temperatures``.

It runs as its own process:

    python -m thermal_piml_ros.node.planner_client [--node /thermal_estimator]
        [--models piml-a,hf,lf,persistence] [--forecast-model piml-a] [--timeout 30]

It asks the node a few planning questions with several models and prints, per
request, the model that answered, the message, the per-surface nodalization
and min/max/mean temperatures, the compute time on the node and the round
trip. It ends with one deliberately bad request to show that the node refuses
it (success = false, with a reason) and keeps serving.

Cases:

* ``now+orbit``: from the node's current estimate, loads from the orbit state
  (beta 30 deg, orbit angle 0 deg), node default horizon. Needs orbit-derived
  loads on the node (the precompute module); reported as skipped otherwise.
* ``hot``: 300 K everywhere, 0.5 W absorbed on every dense node, 300 s ahead.
* ``cold``: 250 K everywhere, no loads (eclipse), 600 s ahead.
* ``forecast``: one orbit (5,400 s, 60 s outputs) from the node's current estimate at
  beta 30 deg, orbit angle 0 deg, with the instrument on: 40 W on the optical bench
  from t+10 min for 20 min. Prints the first predicted limit crossing (WARN or ERROR,
  which surface, when) or that there is none, and the per-surface extremes.

Exit status: 0 when every good request succeeded (or was skipped as above)
and the bad one was refused; 1 otherwise; 2 when the service is not found.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import rclpy
from rclpy.node import Node
from thermal_piml_interfaces.msg import ThermalState
from thermal_piml_interfaces.srv import ForecastTemperatures, PredictTemperatures

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K

DEFAULT_MODELS = ('piml-a', 'hf', 'lf', 'persistence')
INSTRUMENT = ('optical_bench', 600.0, 1800.0, 40.0)   # surface, start s, end s, W


def call(node: Node, client, request, timeout: float):
    """(response or None, round-trip seconds)."""
    t = time.perf_counter()
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    dt = time.perf_counter() - t
    if not future.done():
        client.remove_pending_request(future)
        return None, dt
    return future.result(), dt


def print_response(case: str, requested: str, res, rtt: float) -> None:
    head = f'[{case}] model {requested or "(node default)"}'
    if res is None:
        print(f'{head}: no response (timeout)')
        return
    if not res.success:
        print(f'{head}: REFUSED: {res.message}')
        return
    print(f'{head} -> answered by {res.model}: {res.message}')
    print(f'    compute {1e3 * res.compute_time_s:.2f} ms on the node, round trip '
          f'{1e3 * rtt:.2f} ms, {len(res.temperatures_k)} dense temperatures, '
          f'nodes per dimension {list(res.nodalization)}')
    print(f'    {"surface":<16}{"nodes":>6}{"min K":>10}{"max K":>10}{"mean K":>10}')
    for name, n, lo, hi, mean in zip(res.surface_names, res.nodalization, res.surface_min_k,
                                     res.surface_max_k, res.surface_mean_k):
        print(f'    {name:<16}{n:>6}{lo:>10.2f}{hi:>10.2f}{mean:>10.2f}')


def forecast_request(model: str) -> ForecastTemperatures.Request:
    surface, start, end, power = INSTRUMENT
    return ForecastTemperatures.Request(
        model=model, beta_deg=30.0, orbit_angle_deg=0.0, horizon_s=5400.0,
        output_interval_s=60.0, schedule_surface=[surface], schedule_start_s=[start],
        schedule_end_s=[end], schedule_power_w=[power])


def first_crossing(res):
    """(seconds, level name, surface) of the earliest WARN or ERROR crossing, or None."""
    hits = [(t, 'ERROR', s) for s, t in zip(res.surface_names, res.first_error_s) if t >= 0]
    hits += [(t, 'WARN', s) for s, t in zip(res.surface_names, res.first_warn_s) if t >= 0]
    return min(hits) if hits else None


def print_forecast(res, rtt: float) -> None:
    surface, start, end, power = INSTRUMENT
    head = (f'[forecast] one orbit, {power:g} W on {surface} from t+{start / 60:g} min to '
            f't+{end / 60:g} min')
    if res is None:
        print(f'{head}: no response (timeout)')
        return
    if not res.success:
        print(f'{head}: REFUSED: {res.message}')
        return
    print(f'{head} -> answered by {res.model}: {res.message}')
    print(f'    compute {1e3 * res.compute_time_s:.1f} ms on the node, round trip '
          f'{1e3 * rtt:.1f} ms, {len(res.times_s)} output times, '
          f'{len(res.segment_end_s)} segments')
    hit = first_crossing(res)
    if hit is None:
        print('    first predicted limit crossing: none within the horizon')
    else:
        t, level, name = hit
        print(f'    first predicted limit crossing: {level} on {name} at t+{t:.0f} s '
              f'({t / 60:.1f} min)')
    print(f'    {"surface":<16}{"min K":>9}{"at s":>8}{"max K":>9}{"at s":>8}'
          f'{"WARN s":>9}{"ERROR s":>9}')
    for i, name in enumerate(res.surface_names):
        w, e = res.first_warn_s[i], res.first_error_s[i]
        print(f'    {name:<16}{res.extreme_min_k[i]:>9.2f}{res.extreme_min_at_s[i]:>8.0f}'
              f'{res.extreme_max_k[i]:>9.2f}{res.extreme_max_at_s[i]:>8.0f}'
              f'{w if w >= 0 else "-":>9}{e if e >= 0 else "-":>9}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--node', default='/thermal_estimator', help='node name (with namespace)')
    parser.add_argument('--models', default=','.join(DEFAULT_MODELS),
                        help='comma-separated models to ask (default: %(default)s)')
    parser.add_argument('--forecast-model', default='piml-a',
                        help='model of the forecast request ("" = node default, "none" to '
                             'skip; default: %(default)s)')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='seconds to wait for the service and for each answer')
    args, ros_args = parser.parse_known_args(argv)
    models = [m.strip() for m in args.models.split(',') if m.strip()]
    rclpy.init(args=ros_args)
    node = rclpy.create_node('planner_client')
    rc = 0
    try:
        client = node.create_client(PredictTemperatures, f'{args.node}/predict_temperatures')
        if not client.wait_for_service(timeout_sec=args.timeout):
            print(f'planner_client: service {args.node}/predict_temperatures not found within '
                  f'{args.timeout:g} s', file=sys.stderr)
            return 2
        # Dense size from the node's own estimate topic.
        states = []
        sub = node.create_subscription(ThermalState, f'{args.node}/thermal_state',
                                       states.append, 1)
        deadline = time.monotonic() + args.timeout
        while not states and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        node.destroy_subscription(sub)
        if not states:
            print(f'planner_client: no message on {args.node}/thermal_state within '
                  f'{args.timeout:g} s', file=sys.stderr)
            return 2
        n_dense = len(states[0].temperatures_k)
        print(f'planner_client: {args.node} serves {n_dense} dense nodes')
        cases = [
            ('now+orbit', {'beta_deg': 30.0, 'orbit_angle_deg': 0.0}),
            ('hot', {'horizon_s': 300.0, 'initial_temperatures_k': [300.0] * n_dense,
                     'loads_w': [0.5] * n_dense}),
            ('cold', {'horizon_s': 600.0, 'initial_temperatures_k': [250.0] * n_dense,
                      'loads_w': [0.0] * n_dense}),
        ]
        for case, fields in cases:
            for model in models:
                res, rtt = call(node, client, PredictTemperatures.Request(model=model, **fields),
                                args.timeout)
                print_response(case, model, res, rtt)
                if res is None:
                    rc = 1
                elif not res.success:
                    if case == 'now+orbit' and 'not available' in res.message:
                        print('    (skipped: the node has no orbit-derived loads yet)')
                        break
                    rc = 1
                elif not all(math.isfinite(t) and t > 0 for t in res.temperatures_k):
                    print('    non-physical temperatures in the answer')
                    rc = 1
        if args.forecast_model != 'none':
            fclient = node.create_client(ForecastTemperatures,
                                         f'{args.node}/forecast_temperatures')
            if not fclient.wait_for_service(timeout_sec=args.timeout):
                print(f'[forecast] service {args.node}/forecast_temperatures not found')
                rc = 1
            else:
                res, rtt = call(node, fclient, forecast_request(args.forecast_model),
                                args.timeout)
                print_forecast(res, rtt)
                if res is None or not res.success:
                    rc = 1
        bad = [DEFAULT_TEMPERATURE_K] * n_dense
        bad[5] = float('nan')
        res, rtt = call(node, client, PredictTemperatures.Request(
            model='hf', initial_temperatures_k=bad, loads_w=[0.0] * n_dense), args.timeout)
        print_response('bad request (NaN, expected to be refused)', 'hf', res, rtt)
        if res is None or res.success:
            rc = 1
        res, rtt = call(node, client, PredictTemperatures.Request(
            model='hf', initial_temperatures_k=[DEFAULT_TEMPERATURE_K] * n_dense,
            loads_w=[0.0] * n_dense),
            args.timeout)
        ok = res is not None and res.success
        print(f'[after the bad request] hf: {"ok" if ok else "FAILED"} '
              f'({1e3 * rtt:.2f} ms round trip)')
        rc = rc if ok else 1
        print(f'planner_client: {"all requests answered as expected" if rc == 0 else "FAILURES"}')
        return rc
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
