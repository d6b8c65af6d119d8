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
The live thermal_estimator against malformed and extreme inputs (issue 15).

A bounded fuzz of its topics with a few requests (the node stays up, every published
temperature is physical, refusals are counted in /diagnostics), refused runtime parameter
names, ``use_sim_time`` without /clock reported as STALE, and start-up checks of the
parameters.

One node process on the shipped parameters (hf estimator, innovation gate on) with 5 Hz
diagnostics; no /clock in this module.
"""
from __future__ import annotations

import math
import random
import subprocess
import sys
import threading
import time

from helpers import REPO_ROOT
import numpy as np
import pytest

from thermal_piml_ros.estimation.limits import STALE
from thermal_piml_ros.physics.physical_bounds import physical_bounds

EST = 'thermal_estimator: estimator'
N = 830


@pytest.fixture(scope='module')
def ros(running_node):
    with running_node({'diagnostics_rate_hz': 5.0}) as (node, client):
        yield node, client


@pytest.fixture(scope='module')
def published(ros):
    """Every ~/thermal_state temperature the client receives: [min, max, count, finite]."""
    from thermal_piml_interfaces.msg import ThermalState
    _, client = ros
    seen = {'min': math.inf, 'max': -math.inf, 'count': 0, 'finite': True}
    lock = threading.Lock()

    def record(msg):
        T = np.asarray(msg.temperatures_k, float)
        with lock:
            seen['count'] += 1
            seen['finite'] &= bool(np.all(np.isfinite(T))) and T.size == N
            if T.size:
                seen['min'] = min(seen['min'], float(T.min()))
                seen['max'] = max(seen['max'], float(T.max()))
    client.node.create_subscription(ThermalState, '/thermal_estimator/thermal_state', record,
                                    100)
    return seen


def estimator_status(client, predicate, timeout, what, after=0.0):
    def check():
        d = client.latest_diagnostics(after=after)
        return d[EST] if d is not None and EST in d and predicate(d[EST]) else None
    return client.wait_for(check, timeout, what)


def counter(status, key) -> int:
    return int(status.value(key))


FRAMES = ['main_1/44', 'gimbal_1/5', 'main_1/4_4', 'main_1/\uff14\uff14', 'main_1/-1',
          'nope/1', '', '/', 'main_1/', 'main_1/100', 'x' * 5000, 'optical_bench/99']
CELSIUS = [20.0, 25.0, 300.0, 100.0, 1e6, -1e6, math.nan, math.inf, -math.inf, -300.0,
           1e308, 5e-324]


def fuzz_messages(client, rng: random.Random, count: int) -> dict:
    """Publish ``count`` mixed messages; returns how many of each kind were sent."""
    sent = {'measurement': 0, 'loads': 0, 'orbit': 0}
    for i in range(count):
        kind = rng.choices(('measurement', 'loads', 'orbit'), (6, 2, 2))[0]
        if kind == 'measurement':
            msg = client.Temperature()
            msg.header.frame_id = rng.choice(FRAMES)
            msg.temperature = rng.choice(CELSIUS + [rng.uniform(-500.0, 800.0)])
            msg.variance = rng.choice([0.0, 0.25, -1.0, math.nan, math.inf, 1e6])
            client.temp_pub.publish(msg)
        elif kind == 'loads':
            msg = client.ThermalLoads()
            msg.loads_w = rng.choice([
                [1e12] * N, [math.nan] * N, [-1.0] * N, [1.0] * 3, [], [math.inf] * N,
                [0.5] * N, [1e6] * N])
            client.loads_pub.publish(msg)
        else:
            msg = client.OrbitState()
            msg.beta_deg = rng.choice([30.0, 1000.0, math.nan, -91.0, math.inf])
            msg.orbit_angle_deg = rng.choice([90.0, math.nan, 1e300, -math.inf, 370.0])
            client.orbit_pub.publish(msg)
        sent[kind] += 1
        if i % 20 == 0:
            time.sleep(0.02)          # keep the subscription queues from overflowing
    return sent


@pytest.mark.ros
def test_fuzzed_inputs_leave_the_node_up_and_every_published_temperature_physical(
        ros, published, sc):
    node, client = ros
    b = physical_bounds(sc)
    client.wait_for(lambda: published['count'] > 0, 20.0, 'a first ~/thermal_state')
    t = time.monotonic()
    sent = fuzz_messages(client, random.Random(15), 300)
    requests = [{'model': 'lf', 'horizon_s': 10.0, 'beta_deg': 30.0, 'orbit_angle_deg': 90.0},
                {'model': 'hf', 'horizon_s': 5.0},                      # from the estimate
                {'model': 'lf', 'horizon_s': -1.0},
                {'model': 'persistence', 'initial_temperatures_k': [math.nan] * N}]
    answers = [client.call(timeout=60.0, **r) for r in requests]
    assert [a.success for a in answers] == [True, True, False, False]
    status = estimator_status(
        client, lambda s: counter(s, 'loads_rejected') > 0 and counter(s, 'orbit_rejected') > 0
        and counter(s, 'measurements_rejected_bounds') > 0
        and counter(s, 'measurements_rejected_frame') > 0, 15.0,
        'refused loads, orbit states and readings counted in /diagnostics', after=t)
    assert counter(status, 'loads_rejected') <= sent['loads']
    assert counter(status, 'propagation_errors') == 0, status.value('last_error')
    assert status.value('states_withheld') == '0'
    # Valid loads after 1e12 W ones are used (the node no longer ends up "unstable").
    t = time.monotonic()
    for _ in range(5):
        client.publish_loads([1.0] * N)
        time.sleep(0.1)
    ok = estimator_status(client, lambda s: s.value('loads_source') == 'loads', 10.0,
                          'valid loads used after the fuzz', after=t)
    assert counter(ok, 'propagation_errors') == 0
    count = published['count']
    client.wait_for(lambda: published['count'] >= count + 10, 10.0, 'states after the fuzz')
    assert node.alive(), node.log_text()[-2000:]
    assert published['finite']
    assert b.min_measurement_k <= published['min'] and published['max'] <= b.max_k, published
    # The shipped gate refused the 300 C reading that used to break main_1 for good.
    assert counter(ok, 'measurements_rejected_gate') > 0


@pytest.mark.ros
def test_runtime_parameters_with_empty_or_unknown_names_are_refused(ros):
    from rcl_interfaces.srv import ListParameters
    _, client = ros
    res = client.set_parameters({'': 5})       # rclpy's own check lets '' through
    assert not res[0].successful and 'not a parameter' in res[0].reason, res[0].reason
    assert not client.set_parameters({'no_such_parameter': 5})[0].successful
    cli = client.node.create_client(ListParameters, '/thermal_estimator/list_parameters')
    try:
        assert cli.wait_for_service(timeout_sec=10.0)
        future = cli.call_async(ListParameters.Request())
        client.wait_for(future.done, 10.0, 'list_parameters')
        names = future.result().result.names
    finally:
        client.node.destroy_client(cli)
    assert '' not in names and 'no_such_parameter' not in names
    assert 'estimator.innovation_gate_sigma' in names


@pytest.mark.ros
def test_use_sim_time_without_clock_is_reported_stale(ros, published):
    node, client = ros
    res = client.set_parameters({'use_sim_time': True})
    assert res[0].successful
    t = time.monotonic()
    try:
        stale = estimator_status(client, lambda s: s.level == STALE, 10.0,
                                 'STALE estimator status without /clock', after=t)
        assert '/clock' in stale.message and stale.value('use_sim_time') == 'true'
    finally:
        client.set_parameters({'use_sim_time': False})
    count = published['count']
    client.wait_for(lambda: published['count'] > count + 5, 10.0,
                    '~/thermal_state again on the system clock')
    estimator_status(client, lambda s: s.level != STALE, 10.0, 'estimator status not STALE',
                     after=time.monotonic())
    assert node.alive()


@pytest.mark.ros
def test_parameters_the_models_cannot_serve_are_refused_at_start(ros_env):
    cases = {'estimator_model': ('estimator_model:=ann', '50 s ahead only'),
             'initial_temperature_k': ('initial_temperature_k:=5000.0', 'physical bounds')}
    quick = ['-p', 'checkpoints.piml_a:=/nonexistent.pt', '-p',      # fallbacks start faster
             'checkpoints.piml_as:=/nonexistent.pt']
    procs = {name: subprocess.Popen(
        [sys.executable, '-m', 'thermal_piml_ros.node.estimator_node', '--ros-args',
         '--params-file', str(REPO_ROOT / 'config' / 'thermal_estimator.yaml'), '-p', arg]
        + quick,
        cwd=REPO_ROOT, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for name, (arg, _) in cases.items()}
    try:
        for name, p in procs.items():
            out, err = p.communicate(timeout=120)
            assert p.returncode == 2, (name, err[-1000:])
            lines = [x for x in err.splitlines() if x.strip()]
            assert lines[-1].startswith(f"thermal_estimator: error: parameter '{name}'"), err
            assert cases[name][1] in lines[-1] and 'Traceback' not in err
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
