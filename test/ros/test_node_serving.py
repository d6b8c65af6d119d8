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
Test serving (issues 12 and 15) on a real node process.

Long requests cannot starve the estimate, the compute budget refuses what costs too much,
and a request at an unseen beta does no ray tracing.
"""
import json
import re
import signal
import subprocess
import sys
import threading
import time

from helpers import REPO_ROOT

RATE_HZ = 10.0


def _longest_allowed_hf(client) -> float:
    r = client.call(model='hf', horizon_s=21600.0, timeout=30.0)
    assert not r.success and 'service.max_compute_s' in r.message, r.message
    m = re.search(r'horizon up to (\d+) s', r.message)
    assert m, r.message
    return min(0.95 * float(m.group(1)), 21600.0)


def test_state_rate_holds_while_six_clients_send_the_longest_allowed_requests(running_node):
    with running_node({'publish_rate_hz': RATE_HZ}) as (node, client):
        longest = _longest_allowed_hf(client)
        first = client.call(model='hf', horizon_s=longest, timeout=60.0)
        assert first.success, first.message
        stop = threading.Event()
        answers, lock = [], threading.Lock()

        def requester():      # one of six clients: always one longest request in flight
            while not stop.is_set():
                fut = client.client.call_async(client.Request(model='hf', horizon_s=longest))
                end = time.monotonic() + 60.0
                while not fut.done() and time.monotonic() < end and not stop.is_set():
                    time.sleep(0.005)
                if fut.done():
                    with lock:
                        answers.append(fut.result().success)
                else:
                    client.client.remove_pending_request(fut)

        threads = [threading.Thread(target=requester, daemon=True) for _ in range(6)]
        for t in threads:
            t.start()
        try:
            time.sleep(1.5)                             # the queue fills up
            t0 = time.monotonic()
            time.sleep(10.0)
            t1 = time.monotonic()
        finally:
            stop.set()
            for t in threads:
                t.join(5.0)
        with client.lock:
            n = sum(1 for t, _ in client.states if t0 <= t <= t1)
        rate = n / (t1 - t0)
        assert rate >= 0.9 * RATE_HZ, f'~/thermal_state at {rate:.2f} Hz under load'
        assert len(answers) >= 3 and all(answers), answers     # requests were served too
        assert node.alive()


def test_request_at_an_unseen_beta_uses_the_beta_grid_and_no_ray_tracing(running_node):
    with running_node({'orbit_loads.beta_step_deg': 30.0}) as (node, client):
        client.wait_for(lambda: 'beta grid of' in node.log_text() and
                        'ready' in node.log_text(), 120.0, 'the beta grid')
        r = client.call(model='lf', beta_deg=17.3, orbit_angle_deg=123.0)
        assert r.success, r.message
        r2 = client.call(model='lf', beta_deg=17.3000001, orbit_angle_deg=123.0)
        assert r2.success, r2.message
        log = node.log_text()
        assert 'at beta 17.3' not in log                  # no per-beta table built or loaded
        assert re.search(r'orbit loads of .* at beta 30 deg: (disk|computed) in \d+ ms', log)
        assert node.alive()


def test_the_load_test_measures_the_serving_floor_server(ros_env, tmp_path):
    """scripts/serving_floor_server.py answers the load test as the README runs it."""
    server = subprocess.Popen([sys.executable, str(REPO_ROOT / 'scripts' /
                                                   'serving_floor_server.py')],
                              env=ros_env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        out = tmp_path / 'floor.json'
        run = subprocess.run([sys.executable, '-m', 'thermal_piml_ros.node.load_test',
                              '--no-start-node', '--clients', '2', '--rate', '10',
                              '--duration', '2', '--models', 'persistence', '--phase',
                              'aligned', '--startup-timeout', '30', '--json', str(out)],
                             env=ros_env, capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr[-2000:]
        phase = json.loads(out.read_text())['models']['persistence']
        assert phase['failures'] == 0 and phase['answered'] == phase['requests'] > 0
        assert phase['node_counted'] == phase['requests']     # its /diagnostics counter
        assert phase['topic_rate_hz'] > 5.0                    # its ~/thermal_state
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
