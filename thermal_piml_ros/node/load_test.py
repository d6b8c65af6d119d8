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

r"""
Load benchmark of the thermal_estimator node: many client processes, one node.

    python -m thermal_piml_ros.node.load_test --clients 4 --rate 50 --duration 20 \
        --models piml-a,lf,hf --json load_test.json

For every model in ``--models`` (one phase each): ``--clients`` separate client
processes together send ``--rate`` requests per second for ``--duration`` seconds
(open loop, each client evenly spaced at ``rate / clients``; ``--phase staggered``,
the default, offsets client i by ``i / rate`` so that the node sees one request
every ``1 / rate`` s; ``--phase aligned`` sends from all clients at the same
instants), while the node publishes its estimate at ``--publish-rate`` Hz.
Reported per model: requests, failures (refused, errors, or no answer within
``--request-timeout``), of them ``lost`` (never answered at all, although the node
counted them: the node's ``requests`` counter from ``/diagnostics`` is reported
next to it), round-trip latency p50/p90/p99/max (ms, measured in the
client from the call to the answer), the node's compute time p50/p99, the model
that answered, and the measured rate of ``~/thermal_state`` during the phase
(counted by this process). ``--unseen-betas K`` adds a phase of K requests, one at
a time, each at a beta the node has not served before (the first-request latency).
``--forecast-rate HZ`` adds one more client process per phase that asks one-orbit
forecasts (``~/forecast_temperatures``, 5,400 s at 60 s outputs, model
``--forecast-model``) at that rate alongside the prediction load (reported under
``forecast``).
Clients use the same service QoS as the node (history depth 1000: with the default
10, Fast DDS may drop responses under bursts; docs/ros_node.md, "Serving").

By default the benchmark starts its own node (``--params`` file, plus
``publish_rate_hz``), stops it with SIGINT at the end and reports its exit
status; ``--no-start-node`` uses a node that is already running. Requests are
planner-like: the node's current estimate as the initial state and loads from
the orbit state (beta/orbit angle varying per request) when the node can derive
them, otherwise explicit synthetic loads.

Keep DDS local: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
``ROS_DOMAIN_ID`` of your own (the benchmark sets LOCALHOST when unset).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import subprocess
import sys
import threading
import time

BETAS = (0.0, 30.0, 60.0)
QOS_DEPTH = 1000          # the node's SERVICE_QOS depth
FORECAST_HORIZON_S = 5400.0   # one orbit of the shipped spacecraft (about 5,677 s)
FORECAST_INTERVAL_S = 60.0


def percentile(values, q: float) -> float:
    """Return the q-th percentile of a non-empty list, linearly interpolated (q in 0..100)."""
    xs = sorted(values)
    if not xs:
        return float('nan')
    pos = (len(xs) - 1) * q / 100.0
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def service_qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE)


def make_request(model: str, k: int, mode: str, n_dense: int):
    from thermal_piml_interfaces.srv import PredictTemperatures
    req = PredictTemperatures.Request(model=model)
    if mode == 'orbit':
        req.beta_deg = BETAS[k % len(BETAS)]
        req.orbit_angle_deg = float((37 * k) % 360)
    else:
        req.loads_w = [0.2 + 0.6 * ((i * 7919) % 100) / 100.0 for i in range(n_dense)]
    return req


def make_forecast_request(model: str, k: int):
    """Build a one-orbit forecast request (5,400 s, 60 s outputs) at a beta of :data:`BETAS`."""
    from thermal_piml_interfaces.srv import ForecastTemperatures
    return ForecastTemperatures.Request(model=model, beta_deg=BETAS[k % len(BETAS)],
                                        orbit_angle_deg=float((37 * k) % 360),
                                        horizon_s=FORECAST_HORIZON_S,
                                        output_interval_s=FORECAST_INTERVAL_S)


# ============================================================================ worker

def worker(args) -> int:
    """One client process: open-loop requests, JSON results on stdout."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from thermal_piml_interfaces.srv import ForecastTemperatures, PredictTemperatures

    rclpy.init(args=[])
    node = rclpy.create_node(f'load_client_{os.getpid()}')
    if args.service == 'forecast':
        client = node.create_client(ForecastTemperatures, f'{args.node}/forecast_temperatures',
                                    qos_profile=service_qos())

        def build(k):
            return make_forecast_request(args.model, k)
    else:
        client = node.create_client(PredictTemperatures, f'{args.node}/predict_temperatures',
                                    qos_profile=service_qos())

        def build(k):
            return make_request(args.model, k, args.mode, args.n_dense)
    lat, compute, answered_by, failures, messages = [], [], {}, 0, {}
    lock = threading.Lock()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        if not client.wait_for_service(timeout_sec=30.0):
            print(json.dumps({'error': 'service not found'}))
            return 2
        # Unmeasured warm-up calls (discovery of the reply path).
        for k in range(3):
            f = client.call_async(build(k))
            t_end = time.monotonic() + 10.0
            while not f.done() and time.monotonic() < t_end:
                time.sleep(0.002)
        pending = []

        def done(future, t_sent):
            nonlocal failures
            t = time.perf_counter() - t_sent
            res = future.result()
            with lock:
                if res is None or not res.success:
                    failures += 1
                    msg = 'no result' if res is None else res.message
                    messages[msg] = messages.get(msg, 0) + 1
                else:
                    lat.append(t)
                    compute.append(res.compute_time_s)
                    answered_by[res.model] = answered_by.get(res.model, 0) + 1

        while time.time() < args.start_at:
            time.sleep(0.001)
        period = 1.0 / args.rate
        # staggered: client i sends at offsets i / total rate, so the merged stream is evenly
        # spaced; aligned: every client sends at the same instants (bursts of --clients).
        t0 = time.perf_counter() + args.offset_s
        n = int(round(args.duration * args.rate))
        for k in range(n):
            target = t0 + k * period
            delay = target - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            req = build(k + args.index * 1000)
            t_sent = time.perf_counter()
            f = client.call_async(req)
            f.add_done_callback(lambda fut, ts=t_sent: done(fut, ts))
            pending.append((f, t_sent))
        deadline = time.perf_counter() + args.request_timeout
        while time.perf_counter() < deadline and not all(f.done() for f, _ in pending):
            time.sleep(0.005)
        timeouts = sum(1 for f, _ in pending if not f.done())
        for f, _ in pending:
            if not f.done():
                client.remove_pending_request(f)
        with lock:
            out = {'sent': n, 'latency_s': lat, 'compute_s': compute, 'failures': failures,
                   'timeouts': timeouts, 'answered_by': answered_by, 'messages': messages,
                   'send_span_s': time.perf_counter() - t0}
        print(json.dumps(out))
        return 0
    finally:
        executor.shutdown(timeout_sec=5.0)
        spin.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown()


# ============================================================================ parent

class TopicCounter:
    """Counts ~/thermal_state messages (spun in a background thread)."""

    def __init__(self, node_name: str):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from thermal_piml_interfaces.msg import ThermalState
        from thermal_piml_interfaces.srv import PredictTemperatures
        self.node = rclpy.create_node('load_test')
        self.count = 0
        self.n_dense = 0
        self.node_requests = None
        self.node.create_subscription(ThermalState, f'{node_name}/thermal_state', self._cb, 10)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag_cb, 10)
        self.client = self.node.create_client(PredictTemperatures,
                                              f'{node_name}/predict_temperatures',
                                              qos_profile=service_qos())
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _cb(self, msg) -> None:
        self.count += 1
        self.n_dense = len(msg.temperatures_k)

    def _diag_cb(self, msg) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key == 'requests':
                    try:
                        self.node_requests = int(kv.value)
                    except ValueError:
                        pass

    def wait_settled_requests(self, timeout: float = 15.0):
        """Return the node's request counter once it stops growing (two /diagnostics alike)."""
        last, end = None, time.monotonic() + timeout
        while time.monotonic() < end:
            time.sleep(1.2)
            now = self.node_requests
            if now is not None and now == last:
                return now
            last = now
        return last

    def call(self, req, timeout: float = 30.0):
        f = self.client.call_async(req)
        done = threading.Event()
        f.add_done_callback(lambda _: done.set())
        done.wait(timeout)
        return f.result() if f.done() else None

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()


def start_node(args, env):
    cmd = [sys.executable, '-m', 'thermal_piml_ros.node.estimator_node', '--ros-args']
    if args.params:
        cmd += ['--params-file', args.params]
    cmd += ['-p', f'publish_rate_hz:={float(args.publish_rate)}']
    for item in args.param:
        cmd += ['-p', item]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def run_phase(args, model: str, mode: str, n_dense: int, counter: TopicCounter, env) -> dict:
    per_client = args.rate / args.clients
    start_at = time.time() + args.spawn_s
    procs = []
    for i in range(args.clients):
        cmd = [sys.executable, '-m', 'thermal_piml_ros.node.load_test', '--worker',
               '--node', args.node, '--model', model, '--mode', mode,
               '--n-dense', str(n_dense), '--rate', str(per_client),
               '--duration', str(args.duration), '--start-at', repr(start_at),
               '--index', str(i), '--request-timeout', str(args.request_timeout),
               '--offset-s', repr(i / args.rate if args.phase == 'staggered' else 0.0)]
        procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True))
    forecast = None
    if args.forecast_rate > 0:
        cmd = [sys.executable, '-m', 'thermal_piml_ros.node.load_test', '--worker',
               '--service', 'forecast', '--node', args.node, '--model', args.forecast_model,
               '--rate', str(args.forecast_rate), '--duration', str(args.duration),
               '--start-at', repr(start_at), '--index', '0',
               '--request-timeout', str(args.request_timeout)]
        forecast = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
    while time.time() < start_at:
        time.sleep(0.01)
    counted0 = counter.node_requests
    c0, t0 = counter.count, time.monotonic()
    time.sleep(args.duration)
    c1, t1 = counter.count, time.monotonic()
    results = [_worker_result(p, args) for p in procs]
    counted1 = counter.wait_settled_requests()
    sent = sum(r.get('sent', 0) for r in results)
    lat = [x for r in results for x in r.get('latency_s', [])]
    comp = [x for r in results for x in r.get('compute_s', [])]
    unanswered = sum(r.get('timeouts', 0) for r in results)
    received = sent - unanswered
    counted = None if counted0 is None or counted1 is None else counted1 - counted0
    # lost: answered by the node (it counts a request when its answer is sent) but never
    # received by the client
    lost = None if counted is None else max(0, min(counted, sent) - received)
    fails = sum(r.get('failures', 0) + r.get('timeouts', 0) for r in results)
    errors = [r['error'] for r in results if 'error' in r]
    answered, messages = {}, {}
    for r in results:
        for k, v in r.get('answered_by', {}).items():
            answered[k] = answered.get(k, 0) + v
        for k, v in r.get('messages', {}).items():
            messages[k] = messages.get(k, 0) + v
    span = max((r.get('send_span_s', 0.0) for r in results), default=0.0)
    return {
        'requests': sent + len(errors) * round(args.duration * per_client),
        'answered': len(lat),
        'failures': fails + len(errors) * round(args.duration * per_client),
        'unanswered': unanswered, 'lost': lost, 'node_counted': counted,
        'client_errors': errors, 'failure_messages': messages, 'answered_by': answered,
        'achieved_rate_hz': sent / span if span > 0 else 0.0,
        'latency_ms': {'p50': 1e3 * percentile(lat, 50), 'p90': 1e3 * percentile(lat, 90),
                       'p99': 1e3 * percentile(lat, 99), 'max': 1e3 * max(lat, default=math.nan),
                       'mean': 1e3 * (sum(lat) / len(lat)) if lat else math.nan},
        'compute_ms': {'p50': 1e3 * percentile(comp, 50), 'p99': 1e3 * percentile(comp, 99)},
        'topic_rate_hz': (c1 - c0) / (t1 - t0),
        'forecast': None if forecast is None else _forecast_summary(
            _worker_result(forecast, args), args),
    }


def _worker_result(proc, args) -> dict:
    """Return the JSON line a worker process printed, parsed (or an error entry)."""
    try:
        out, err = proc.communicate(timeout=args.duration + args.spawn_s + 60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    line = out.strip().splitlines()[-1] if out.strip() else ''
    try:
        return json.loads(line)
    except json.JSONDecodeError:
        return {'error': (err or 'no output').strip()[-300:]}


def _forecast_summary(r: dict, args) -> dict:
    """Summarize the forecast stream of a phase: requests, failures, latency."""
    lat = r.get('latency_s', [])
    return {'model': args.forecast_model, 'rate_hz': args.forecast_rate,
            'horizon_s': FORECAST_HORIZON_S, 'output_interval_s': FORECAST_INTERVAL_S,
            'requests': r.get('sent', 0), 'answered': len(lat),
            'failures': r.get('failures', 0) + r.get('timeouts', 0),
            'error': r.get('error'), 'failure_messages': r.get('messages', {}),
            'latency_ms': {'p50': 1e3 * percentile(lat, 50), 'p99': 1e3 * percentile(lat, 99),
                           'max': 1e3 * max(lat, default=math.nan)},
            'compute_ms': {'p50': 1e3 * percentile(r.get('compute_s', []), 50)}}


def unseen_beta_phase(counter: TopicCounter, k: int, model: str) -> dict:
    """``k`` requests one at a time, each at a beta not served before (nor on the grid)."""
    from thermal_piml_interfaces.srv import PredictTemperatures
    lat, fails = [], 0
    for i in range(k):
        beta = -89.0 + (178.0 * (i + 0.5) / k) + 0.123457     # never a grid beta
        req = PredictTemperatures.Request(model=model, beta_deg=beta,
                                          orbit_angle_deg=float((53 * i) % 360))
        t = time.perf_counter()
        res = counter.call(req)
        dt = time.perf_counter() - t
        if res is None or not res.success:
            fails += 1
        else:
            lat.append(dt)
        time.sleep(0.05)
    return {'requests': k, 'failures': fails, 'model': model,
            'latency_ms': {'p50': 1e3 * percentile(lat, 50), 'p99': 1e3 * percentile(lat, 99),
                           'max': 1e3 * max(lat, default=math.nan)}}


def parent(args) -> int:
    import rclpy
    from thermal_piml_interfaces.srv import PredictTemperatures

    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update(env)
    models = [m.strip() for m in args.models.split(',') if m.strip()]
    proc = start_node(args, env) if args.start_node else None
    rclpy.init(args=[])
    counter = TopicCounter(args.node)
    report = {'config': {'clients': args.clients, 'rate_hz': args.rate, 'phase': args.phase,
                         'duration_s': args.duration, 'publish_rate_hz': args.publish_rate,
                         'models': models, 'node': args.node,
                         'params': args.params if args.start_node else None,
                         'node_params': args.param if args.start_node else [],
                         'command': ' '.join([os.path.basename(sys.executable), '-m',
                                              'thermal_piml_ros.node.load_test'] + sys.argv[1:])},
              'machine': {'platform': platform.platform(), 'cpus': os.cpu_count(),
                          'python': platform.python_version(),
                          'ros_domain_id': env.get('ROS_DOMAIN_ID', '0')},
              'models': {}}
    rc = 0
    try:
        if not counter.client.wait_for_service(timeout_sec=args.startup_timeout):
            err = proc.stderr.read() if proc and proc.poll() is not None else ''
            print(f'load_test: the service did not appear within {args.startup_timeout:g} s '
                  f'{err.strip()[-500:]}', file=sys.stderr)
            return 2
        t_end = time.monotonic() + 10.0
        while counter.n_dense == 0 and time.monotonic() < t_end:
            time.sleep(0.05)
        n_dense = counter.n_dense
        probe = counter.call(PredictTemperatures.Request(model='persistence', beta_deg=0.0))
        mode = 'orbit' if probe is not None and probe.success else 'synthetic'
        if mode == 'orbit':   # first call per beta builds/loads its table: not part of the timing
            for b in BETAS:
                counter.call(PredictTemperatures.Request(model='persistence', beta_deg=b))
        report['config']['loads'] = mode
        report['config']['n_dense'] = n_dense
        for model in models:
            print(f'load_test: {model}: {args.clients} clients x {args.rate / args.clients:g} '
                  f'req/s for {args.duration:g} s ({mode} loads)', file=sys.stderr, flush=True)
            res = run_phase(args, model, mode, n_dense, counter, env)
            report['models'][model] = res
            lat = res['latency_ms']
            print(f'load_test: {model} (answered by {",".join(res["answered_by"]) or "-"}): '
                  f'{res["requests"]} requests, {res["failures"]} failures, '
                  f'p50 {lat["p50"]:.2f} ms, p99 {lat["p99"]:.2f} ms, max {lat["max"]:.2f} ms; '
                  f'thermal_state {res["topic_rate_hz"]:.2f} Hz', file=sys.stderr, flush=True)
            print(f'load_test: {model}: {res["unanswered"]} unanswered within '
                  f'--request-timeout, {res["lost"]} lost (answered by the node, never '
                  f'received; node counted {res["node_counted"]})', file=sys.stderr, flush=True)
            fc = res['forecast']
            if fc is not None:
                print(f'load_test: {model}: forecasts ({fc["model"]}, {fc["horizon_s"]:g} s at '
                      f'{fc["rate_hz"]:g} req/s alongside): {fc["requests"]} requests, '
                      f'{fc["failures"]} failures, p50 {fc["latency_ms"]["p50"]:.1f} ms, '
                      f'p99 {fc["latency_ms"]["p99"]:.1f} ms', file=sys.stderr, flush=True)
            if res['failures'] or res['client_errors'] or (fc is not None and (
                    fc['failures'] or fc['error'])):
                rc = 1
        if args.unseen_betas and mode == 'orbit':
            res = unseen_beta_phase(counter, args.unseen_betas, models[0])
            report['unseen_beta'] = res
            print(f'load_test: first request at {res["requests"]} unseen betas ({res["model"]}): '
                  f'p50 {res["latency_ms"]["p50"]:.2f} ms, p99 {res["latency_ms"]["p99"]:.2f} '
                  f'ms, max {res["latency_ms"]["max"]:.2f} ms, {res["failures"]} failures',
                  file=sys.stderr, flush=True)
            if res['failures']:
                rc = 1
    finally:
        counter.close()
        rclpy.try_shutdown()
        if proc is not None:
            t = time.monotonic()
            proc.send_signal(signal.SIGINT)
            try:
                code = proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                code = proc.wait()
            report['node_exit'] = {'code': code, 'stop_s': time.monotonic() - t}
            if code != 0:
                rc = 1
    text = json.dumps(report, indent=2)
    if args.json:
        from thermal_piml_ros.common.io_utils import write_text_atomic
        write_text_atomic(args.json, text + '\n')
    print(text)
    return rc


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    p.add_argument('--node', default='/thermal_estimator', help='node name (with namespace)')
    p.add_argument('--clients', type=int, default=4, help='client processes (default 4)')
    p.add_argument('--rate', type=float, default=50.0, help='total requests/s (default 50)')
    p.add_argument('--duration', type=float, default=20.0, help='seconds per model (default 20)')
    p.add_argument('--models', default='piml-a,lf,hf', help='models, one phase each')
    p.add_argument('--publish-rate', type=float, default=10.0,
                   help='estimator publish rate of the started node, Hz (default 10)')
    p.add_argument('--params', default='config/thermal_estimator.yaml',
                   help='params file of the started node')
    p.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='extra parameter of the started node (repeatable), e.g. '
                        'checkpoints.piml_a:=/path/piml_a.pt')
    p.add_argument('--no-start-node', dest='start_node', action='store_false',
                   help='use a node that is already running')
    p.add_argument('--startup-timeout', type=float, default=120.0)
    p.add_argument('--request-timeout', type=float, default=10.0,
                   help='an answer later than this after the last send is a failure')
    p.add_argument('--spawn-s', type=float, default=4.0,
                   help='time given to the client processes to start and discover the node')
    p.add_argument('--phase', choices=('staggered', 'aligned'), default='staggered',
                   help='staggered (default): the clients take turns, so the node sees one '
                        'request every 1/rate s; aligned: all clients send at the same '
                        'instants, bursts of --clients requests (worst case)')
    p.add_argument('--unseen-betas', type=int, default=0, metavar='K',
                   help='after the phases: K requests, each at a beta not served before')
    p.add_argument('--json', default=None, help='also write the JSON report here')
    p.add_argument('--forecast-rate', type=float, default=0.0, metavar='HZ',
                   help='also send one-orbit forecasts at this rate during every phase '
                        '(one more client process; default 0: none)')
    p.add_argument('--forecast-model', default='piml-a', help='model of those forecasts')
    # worker-only options
    p.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    p.add_argument('--service', default='predict', help=argparse.SUPPRESS)
    p.add_argument('--model', default='lf', help=argparse.SUPPRESS)
    p.add_argument('--mode', default='synthetic', help=argparse.SUPPRESS)
    p.add_argument('--n-dense', type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument('--start-at', type=float, default=0.0, help=argparse.SUPPRESS)
    p.add_argument('--index', type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument('--offset-s', type=float, default=0.0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.clients < 1 or args.rate <= 0 or args.duration <= 0:
        p.error('--clients, --rate and --duration must be positive')
    return worker(args) if args.worker else parent(args)


if __name__ == '__main__':
    code = main()
    # Everything is written and flushed by now. Skip the interpreter's finalization: a DDS
    # thread still alive there aborted the process once under a loaded suite ("terminate
    # called without an active exception", exit -6) after a complete, correct run.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
