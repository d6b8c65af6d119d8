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
Acceptance tests of ~/predict_temperatures and ~/thermal_state over DDS (real processes).

One node process (shipped params file) serves the whole module; the last test
stops it with SIGINT. Select with ``pytest -m ros``.
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

from helpers import REPO_ROOT as REPO
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]

MODEL_NAMES = ('piml-a', 'piml-as', 'ann', 'hf', 'lf', 'persistence')
CHECKPOINTS = {'piml-a': 'models/piml_a.pt', 'piml-as': 'models/piml_as.pt',
               'ann': 'models/ann_python.pt'}
N_DENSE = 830
PY = sys.executable


@pytest.fixture(scope='module')
def ros(running_node):
    with running_node() as (node, client):
        yield node, client


def case_arrays():
    i = np.arange(N_DENSE)
    T0 = 285.0 + 12.0 * np.sin(0.37 * i)                  # K, varied over the nodes
    Q = 0.2 + 0.6 * ((i * 7919) % 100) / 100.0            # W per dense node
    return T0, Q


def physically_sensible(res, T0) -> None:
    T = np.asarray(res.temperatures_k)
    assert T.shape == (N_DENSE,)
    assert np.all(np.isfinite(T))
    assert T.min() > 0.5 * T0.min() and T.max() < 1.5 * T0.max()
    assert len(res.surface_names) == 11 and len(res.nodalization) == 11
    mins, maxs, means = (np.asarray(x) for x in (res.surface_min_k, res.surface_max_k,
                                                 res.surface_mean_k))
    assert np.all(mins <= means + 1e-9) and np.all(means <= maxs + 1e-9)
    assert res.compute_time_s >= 0


def example_case():
    """Return the shipped example: an HF orbit state and its loads (inside the training data)."""
    case = json.loads((REPO / 'config' / 'cases' / 'example_beta30.json').read_text())
    return np.asarray(case['initial_temperatures_K']), np.asarray(case['loads_W'])


def test_round_trip_every_model_matches_cli(ros, tmp_path, ros_env):
    """
    Every model answers; the answer equals `thermal-piml predict` of the same case.

    A realistic state: the data-driven ANN is only meaningful inside its training data
    (far outside it, it returns hundreds of kelvin of error, as the report shows).
    """
    _, client = ros
    T0, Q = example_case()
    case = tmp_path / 'case.json'
    case.write_text(json.dumps({'initial_temperatures_K': T0.tolist(), 'loads_W': Q.tolist(),
                                'horizon_s': 50.0}))
    answers = {}
    for model in MODEL_NAMES:
        res = client.call(model=model, horizon_s=50.0, initial_temperatures_k=T0.tolist(),
                          loads_w=Q.tolist())
        assert res.success, f'{model}: {res.message}'
        physically_sensible(res, T0)
        if res.model != model:        # documented fallback of a learned model
            assert model in ('piml-a', 'piml-as', 'ann')
            assert res.model in ('hf', 'lf', 'persistence')
            assert 'fallback' in res.message and model in res.message
        answers[model] = res
    # The CLI, one process per distinct answering model (in parallel).
    procs = {}
    for model, res in answers.items():
        key = (res.model, CHECKPOINTS.get(res.model))
        if key in procs:
            continue
        cmd = [PY, '-m', 'thermal_piml_ros.cli', 'predict', str(case), '--model', res.model]
        if key[1]:
            cmd += ['--checkpoint', str(REPO / key[1])]
        procs[key] = subprocess.Popen(cmd, cwd=REPO, env=ros_env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
    cli = {}
    for key, p in procs.items():
        out, err = p.communicate(timeout=180)
        assert p.returncode == 0, f'{key}: {err}'
        cli[key[0]] = json.loads(out)
    for model, res in answers.items():
        ref = cli[res.model]
        assert ref['model'] == res.model
        assert list(res.nodalization) == ref['nodalization']
        assert list(res.surface_names) == ref['surface_names']
        diff = np.max(np.abs(np.asarray(res.temperatures_k) - np.asarray(ref['temperatures_K'])))
        assert diff <= 1e-6, f'{model}: node and CLI differ by {diff:.3g} K'
        # the error bounds: the same table as the CLI (models/error_bounds.json)
        for key in ('surface', 'surface_min', 'surface_max', 'surface_mean'):
            np.testing.assert_allclose(getattr(res, f'{key}_error_bound_k'),
                                       ref[f'{key}_error_bound_K'], rtol=0, atol=1e-12)
        assert res.coverage == ref['coverage'] or (math.isnan(res.coverage) and
                                                   ref['coverage'] is None)
    for model in ('lf', 'piml-a'):       # the shipped bounds file covers the shipped models
        b = np.asarray(answers[model].surface_error_bound_k)
        assert b.shape == (11,) and np.all(np.isfinite(b)) and np.all(b >= 0), model
        assert np.sum(b > 0) >= 10, model     # main_5 of the python data: 0 K at 50 s
        assert answers[model].coverage == 0.9 and answers[model].message == 'ok'
    # persistence returns the initial temperatures exactly
    np.testing.assert_array_equal(np.asarray(answers['persistence'].temperatures_k), T0)


def test_empty_request_fields_use_default_model_horizon_estimate_and_orbit_loads(ros):
    _, client = ros
    T0, Q = case_arrays()
    full = {'initial_temperatures_k': T0.tolist(), 'loads_w': Q.tolist()}
    # model "" -> node default; horizon 0 -> 50 s default
    a = client.call(model='', horizon_s=0.0, **full)
    b = client.call(model='piml-a', horizon_s=50.0, **full)
    assert a.success and b.success, (a.message, b.message)
    assert a.model == b.model
    np.testing.assert_allclose(a.temperatures_k, b.temperatures_k, rtol=0, atol=1e-9)
    # empty initial temperatures -> the node's current estimate
    state = client.wait_for(client.latest_state, 10.0, 'a thermal_state message')
    est = client.call(model='persistence', initial_temperatures_k=[], loads_w=Q.tolist())
    assert est.success, est.message
    np.testing.assert_allclose(est.temperatures_k, state.temperatures_k, atol=2.0)
    # empty loads -> loads from beta / orbit angle (the precompute module)
    o1 = client.call(model='hf', initial_temperatures_k=T0.tolist(), loads_w=[],
                     beta_deg=30.0, orbit_angle_deg=45.0)
    if not o1.success and 'not available' in o1.message:
        pytest.skip(f'orbit-derived loads unavailable: {o1.message}')
    assert o1.success, o1.message
    o2 = client.call(model='hf', initial_temperatures_k=T0.tolist(), loads_w=[],
                     beta_deg=30.0, orbit_angle_deg=405.0)
    np.testing.assert_allclose(o1.temperatures_k, o2.temperatures_k, atol=1e-9)
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    from thermal_piml_ros.radiation.cache import loads_at
    loads, _ = loads_at(load_spacecraft(), 30.0, 45.0)
    o3 = client.call(model='hf', initial_temperatures_k=T0.tolist(), loads_w=loads.tolist())
    np.testing.assert_allclose(o1.temperatures_k, o3.temperatures_k, atol=1e-6)
    night = client.call(model='hf', initial_temperatures_k=T0.tolist(), loads_w=[],
                        beta_deg=0.0, orbit_angle_deg=180.0)
    assert night.success and np.mean(night.temperatures_k) < np.mean(o1.temperatures_k)


BAD_REQUESTS = [
    ('wrong length', {'model': 'hf', 'initial_temperatures_k': [290.0] * 5,
                      'loads_w': [0.0] * 830}, 'initial_temperatures_k'),
    ('wrong loads length', {'model': 'lf', 'initial_temperatures_k': [290.0] * 830,
                            'loads_w': [0.0] * 831}, 'loads_w'),
    ('NaN temperature', {'model': 'hf', 'initial_temperatures_k': [290.0] * 829 + [math.nan],
                         'loads_w': [0.0] * 830}, 'non-finite'),
    ('NaN load', {'model': 'hf', 'initial_temperatures_k': [290.0] * 830,
                  'loads_w': [math.nan] + [0.0] * 829}, 'non-finite'),
    ('negative kelvin', {'model': 'lf', 'initial_temperatures_k': [-1.0] + [290.0] * 829,
                         'loads_w': [0.0] * 830}, 'negative'),
    ('unknown model', {'model': 'magic', 'loads_w': [0.0] * 830}, 'unknown model'),
    ('negative horizon', {'model': 'hf', 'horizon_s': -5.0, 'loads_w': [0.0] * 830},
     'horizon_s'),
    ('huge horizon', {'model': 'hf', 'horizon_s': 1e9, 'loads_w': [0.0] * 830}, 'horizon_s'),
    ('NaN horizon', {'model': 'hf', 'horizon_s': math.nan, 'loads_w': [0.0] * 830},
     'horizon_s'),
    ('beta out of range', {'model': 'hf', 'loads_w': [], 'beta_deg': 120.0}, 'beta_deg'),
]


def test_bad_requests_are_refused_and_node_keeps_serving(ros):
    node, client = ros
    good = {'model': 'lf', 'initial_temperatures_k': [290.0] * 830, 'loads_w': [0.5] * 830}
    for label, fields, expect in BAD_REQUESTS:
        res = client.call(**fields)
        assert not res.success, label
        assert expect in res.message, f'{label}: {res.message!r}'
        assert '\n' not in res.message
        ok = client.call(**good)
        assert ok.success, f'after {label}: {ok.message}'
    assert node.alive()


def test_a_request_outside_the_training_data_takes_the_physics_floor(ros, tmp_path, ros_env):
    """A uniform hot start: piml-a answers with its floor (as the CLI), says so, is counted."""
    _, client = ros
    _, Q = example_case()
    res = client.call(model='piml-a', horizon_s=50.0, initial_temperatures_k=[340.0] * N_DENSE,
                      loads_w=Q.tolist())
    assert res.success and res.model == 'piml-a', res.message
    assert res.message.startswith('piml-a: input outside training data (novelty ')
    assert res.message.endswith('physics floor (lf nodalization, no shift)')
    assert list(res.nodalization) == [3] * len(res.nodalization)
    case = tmp_path / 'hot.json'
    case.write_text(json.dumps({'initial_temperatures_K': [340.0] * N_DENSE,
                                'loads_W': Q.tolist(), 'horizon_s': 50.0}))
    p = subprocess.run([PY, '-m', 'thermal_piml_ros.cli', 'predict', str(case), '--model',
                        'piml-a'], cwd=REPO, env=ros_env, capture_output=True, text=True,
                       timeout=180)
    assert p.returncode == 0, p.stderr
    ref = json.loads(p.stdout)
    assert ref['physics_floor'] is True
    diff = np.max(np.abs(np.asarray(res.temperatures_k) - np.asarray(ref['temperatures_K'])))
    assert diff <= 1e-6, f'node and CLI differ by {diff:.3g} K'
    lf = client.call(model='lf', horizon_s=50.0, initial_temperatures_k=[340.0] * N_DENSE,
                     loads_w=Q.tolist())
    # the floor is LF's network corrected, plus the fine part: not LF's answer
    assert np.max(np.abs(np.asarray(res.temperatures_k) - np.asarray(lf.temperatures_k))) > 1e-3
    assert res.physics_floor and not lf.physics_floor
    assert len(res.surface_error_bound_k) == len(res.surface_names)
    assert list(res.surface_error_bound_k) == list(lf.surface_error_bound_k)   # lf's bounds
    t = time.monotonic()

    def counted():
        d = client.latest_diagnostics(after=t)
        est = None if d is None else d.get('thermal_estimator: estimator')
        return est if est is not None and est.value('physics_floor.piml-a') not in (None, '0') \
            else None
    client.wait_for(counted, 20.0, 'physics_floor.piml-a in /diagnostics')


def test_thermal_state_is_published_at_about_10_hz_with_the_hf_estimate(ros):
    _, client = ros
    t0 = time.monotonic()
    time.sleep(2.0)
    with client.lock:
        msgs = [m for t, m in client.states if t >= t0]
    rate = len(msgs) / 2.0
    assert 6.0 <= rate <= 14.0, f'thermal_state at {rate:.1f} Hz, expected about 10'
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    m = msgs[-1]
    assert m.model == 'hf' and len(m.temperatures_k) == N_DENSE
    assert list(m.nodalization) == [10] * 11 and len(m.surface_names) == 11


def test_loads_topic_drives_the_estimate(ros):
    """Huge loads on gimbal_1 heat that surface in the published estimate, not the others."""
    _, client = ros
    names = list(client.wait_for(client.latest_state, 10, 'thermal_state').surface_names)
    g = names.index('gimbal_1')
    m1 = names.index('main_1')
    start = client.latest_state()
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    loads = np.zeros(N_DENSE)
    loads[load_spacecraft().dense_slices()[g]] = 40.0      # W on every gimbal_1 node
    deadline = time.monotonic() + 10.0
    hot = None
    while time.monotonic() < deadline:
        client.publish_loads(loads)
        time.sleep(0.2)
        s = client.latest_state()
        if s.surface_mean_k[g] > start.surface_mean_k[g] + 3.0:
            hot = s
            break
    client.publish_loads(np.zeros(N_DENSE))
    assert hot is not None, 'gimbal_1 did not heat up under 40 W per node'
    assert abs(hot.surface_mean_k[m1] - start.surface_mean_k[m1]) < 1.0


KILLED_CLIENT = r"""
import sys, time, rclpy
from thermal_piml_interfaces.srv import PredictTemperatures
rclpy.init()
node = rclpy.create_node('doomed_client')
cli = node.create_client(PredictTemperatures, '/thermal_estimator/predict_temperatures')
assert cli.wait_for_service(timeout_sec=30)
fut = cli.call_async(PredictTemperatures.Request(model='hf', horizon_s=3600.0,
                     initial_temperatures_k=[290.0] * 830, loads_w=[1.0] * 830))
print('SENT', flush=True)
rclpy.spin_until_future_complete(node, fut, timeout_sec=60)
print('DONE', flush=True)
"""


def test_client_killed_mid_call_does_not_affect_node(ros, ros_env, run_client_script):
    node, client = ros
    p = subprocess.Popen([PY, '-c', KILLED_CLIENT], env=ros_env, cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        # Fast DDS may log to stdout first (e.g. a shared-memory port another process left)
        seen = []
        while (line := p.stdout.readline()) and line.strip() != 'SENT':
            seen.append(line.strip())
        assert line.strip() == 'SENT', '\n'.join(seen) + p.stderr.read()
        time.sleep(0.3)                                     # the node is computing 36000 steps
        p.kill()
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    # The node keeps answering (also while the orphaned request may still run) and publishing.
    for _ in range(3):
        ok = client.call(model='lf', initial_temperatures_k=[290.0] * 830, loads_w=[0.0] * 830)
        assert ok.success, ok.message
    t = time.monotonic()
    client.wait_for(lambda: client.latest_state(after=t), 10, 'thermal_state after the kill')
    assert node.alive()
    # A separate client process also still gets answers.
    r = run_client_script(KILLED_CLIENT.replace('horizon_s=3600.0', 'horizon_s=10.0'))
    assert r.returncode == 0 and 'DONE' in r.stdout, r.stderr


def test_load_benchmark_answers_every_request_and_writes_its_report(ros, tmp_path, ros_env):
    """
    Run the load benchmark briefly; it answers every request and writes its JSON report.

    A short run: 2 client processes, staggered, and a forecast client alongside.
    """
    out = tmp_path / 'load.json'
    r = subprocess.run([PY, '-m', 'thermal_piml_ros.node.load_test', '--no-start-node',
                        '--clients', '2', '--rate', '20', '--duration', '2', '--models', 'lf',
                        '--forecast-rate', '1', '--forecast-model', 'lf',
                        '--spawn-s', '6', '--json', str(out)],
                       env=ros_env, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads(out.read_text())
    assert report['config']['phase'] == 'staggered' and report['config']['clients'] == 2
    res = report['models']['lf']
    assert res['requests'] == 40 and res['failures'] == 0 and res['answered'] == 40
    assert res['answered_by'] == {'lf': 40}
    assert 0 < res['latency_ms']['p50'] <= res['latency_ms']['p99'] <= res['latency_ms']['max']
    assert res['topic_rate_hz'] > 0
    fc = res['forecast']        # one-orbit forecasts alongside, from one more client
    assert fc['model'] == 'lf' and fc['requests'] == 2 and fc['answered'] == 2
    assert fc['failures'] == 0 and fc['latency_ms']['p50'] > 0


def test_sigint_stops_node_with_exit_0_within_2s(ros):
    """
    Stop on SIGINT with exit 0 within 2 s, also while a long request is in flight.

    The request has a 6 h horizon (seconds of compute); the compute budget, which would
    refuse it at once, is lifted first.
    """
    node, client = ros
    assert all(r.successful for r in client.set_parameters({'service.max_compute_s': 0.0}))
    client.client.call_async(client.Request(model='hf', horizon_s=21600.0,
                                            initial_temperatures_k=[290.0] * 830,
                                            loads_w=[1.0] * 830))
    time.sleep(0.5)
    rc, seconds = node.stop(signal.SIGINT, timeout=10.0)
    assert rc == 0, node.log_text()[-2000:]
    assert seconds < 2.0, f'node took {seconds:.2f} s to stop'
