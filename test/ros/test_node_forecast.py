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
Test ~/forecast_temperatures over DDS (a real node process).

The answer equals `thermal-piml forecast` of the same case (1e-9 K), and bad requests are
refused with one line naming the field while the node keeps serving. Select with
``pytest -m ros``.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time

from helpers import REPO_ROOT as REPO
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

PY = sys.executable
N_DENSE = 830
S = 11
SCHEDULE = [{'surface': 'optical_bench', 'start_s': 120.0, 'end_s': 900.0, 'power_W': 500.0}]


@pytest.fixture(scope='module')
def ros(running_node):
    with running_node() as (node, client):
        from thermal_piml_interfaces.srv import ForecastTemperatures
        fc = client.node.create_client(ForecastTemperatures,
                                       '/thermal_estimator/forecast_temperatures')
        assert fc.wait_for_service(timeout_sec=30.0)
        yield node, client, fc, ForecastTemperatures.Request


def call(ros, timeout=60.0, **fields):
    _, _, fc, Request = ros
    future = fc.call_async(Request(**fields))
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        time.sleep(0.002)
    if not future.done():
        pytest.fail(f'no answer from forecast_temperatures within {timeout:g} s')
    return future.result()


def schedule_fields(schedule):
    return {'schedule_surface': [e['surface'] for e in schedule],
            'schedule_start_s': [float(e['start_s']) for e in schedule],
            'schedule_end_s': [float(e['end_s']) for e in schedule],
            'schedule_power_w': [float(e['power_W']) for e in schedule]}


def initial_state():
    case = json.loads((REPO / 'config' / 'cases' / 'example_beta30.json').read_text())
    return case['initial_temperatures_K']


def test_service_equals_cli(ros, tmp_path, ros_env):
    T0 = initial_state()
    case = {'beta_deg': 30.0, 'orbit_angle_deg': 40.0, 'horizon_s': 1200.0,
            'output_interval_s': 60.0, 'initial_temperatures_K': T0, 'schedule': SCHEDULE}
    path = tmp_path / 'case.json'
    path.write_text(json.dumps(case))
    procs = {m: subprocess.Popen([PY, '-m', 'thermal_piml_ros.cli', 'forecast', str(path),
                                  '--model', m, '--dense'], cwd=REPO, env=ros_env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for m in ('lf', 'piml-a')}
    answers = {m: call(ros, model=m, initial_temperatures_k=T0, beta_deg=30.0,
                       orbit_angle_deg=40.0, horizon_s=1200.0, output_interval_s=60.0,
                       want_dense=True, **schedule_fields(SCHEDULE)) for m in procs}
    for m, p in procs.items():
        out, err = p.communicate(timeout=240)
        assert p.returncode == 0, f'{m}: {err}'
        ref, res = json.loads(out), answers[m]
        assert res.success, res.message
        assert res.model == ref['model']
        assert list(res.times_s) == ref['times_s']
        T = len(ref['times_s'])
        for key in ('surface_min', 'surface_max', 'surface_mean'):
            got = np.asarray(getattr(res, f'{key}_k')).reshape(T, S)
            assert np.max(np.abs(got - np.asarray(ref[f'{key}_K']))) <= 1e-9, (m, key)
        dense = np.asarray(res.temperatures_k).reshape(T, N_DENSE)
        assert np.max(np.abs(dense - np.asarray(ref['temperatures_K']))) <= 1e-9
        # error bounds per output time, as the CLI's; 0 at t = 0, positive and growing after
        for key in ('surface', 'surface_min', 'surface_max', 'surface_mean'):
            got = np.asarray(getattr(res, f'{key}_error_bound_k')).reshape(T, S)
            np.testing.assert_allclose(got, ref[f'{key}_error_bound_K'], rtol=0, atol=1e-12)
        b = np.asarray(res.surface_error_bound_k).reshape(T, S)
        assert np.all(b[0] == 0) and np.all(b[1:] > 0) and np.all(np.diff(b, axis=0) >= 0)
        assert res.coverage == ref['coverage'] == 0.9
        names = list(res.surface_names)
        for i, s in enumerate(names):
            e = ref['extremes'][s]
            assert abs(res.extreme_max_k[i] - e['max_K']) <= 1e-9
            assert res.extreme_max_at_s[i] == e['max_at_s']
            fe = ref['first_error_s'][s]
            assert res.first_error_s[i] == (-1.0 if fe is None else fe)
        nods = np.asarray(res.nodalizations).reshape(-1, S)
        assert nods.tolist() == ref['nodalizations']
        assert len(res.segment_end_s) == len(nods)
    # the 500 W on the bench drives it past its upper ERROR limit (318.15 K) in the window
    lf = answers['lf']
    i = list(lf.surface_names).index('optical_bench')
    assert lf.extreme_max_k[i] > 318.15 and 120.0 < lf.extreme_max_at_s[i] <= 960.0
    assert 0.0 <= lf.first_error_s[i] <= lf.extreme_max_at_s[i]


BAD = [
    ({'schedule_surface': ['nope']}, 'schedule[0].surface'),
    ({'schedule_power_w': [-3.0]}, 'schedule[0].power_W'),
    ({'schedule_power_w': [math.nan]}, 'schedule[0].power_W'),
    ({'schedule_end_s': [10.0]}, 'schedule[0].end_s'),
    ({'schedule_end_s': [5000.0]}, 'schedule[0].end_s'),
    ({'schedule_start_s': [1.0, 2.0]}, 'schedule'),
    ({'horizon_s': 0.0}, 'horizon_s'), ({'horizon_s': 1e9}, 'horizon_s'),
    ({'output_interval_s': 0.0}, 'output_interval_s'),
    ({'output_interval_s': 0.1}, 'output_interval_s'),
    ({'model': 'magic'}, 'unknown model'),
    ({'initial_temperatures_k': [290.0] * 5}, 'initial_temperatures_k'),
    ({'use_current_orbit': True}, 'use_current_orbit'),
]


def test_bad_requests_are_refused_and_the_node_keeps_serving(ros):
    node = ros[0]
    good = dict(model='lf', initial_temperatures_k=[], beta_deg=10.0, orbit_angle_deg=0.0,
                horizon_s=600.0, output_interval_s=60.0,
                **schedule_fields([dict(SCHEDULE[0], end_s=500.0)]))
    for change, field in BAD:
        res = call(ros, **dict(good, **change))
        assert not res.success, change
        assert field in res.message and '\n' not in res.message, (change, res.message)
        ok = call(ros, **good)
        assert ok.success, f'after {change}: {ok.message}'
    assert len(ok.times_s) == 11 and ok.times_s[-1] == 600.0
    assert node.alive()


def test_use_current_orbit_starts_at_the_last_orbit_state(ros):
    client = ros[1]
    msg = client.OrbitState(beta_deg=20.0, orbit_angle_deg=100.0)
    msg.header.stamp = client.node.get_clock().now().to_msg()
    fields = {'model': 'lf', 'use_current_orbit': True, 'horizon_s': 300.0,
              'output_interval_s': 60.0}

    def answered():            # the orbit state arrives asynchronously: publish until used
        client.orbit_pub.publish(msg)
        res = call(ros, **fields)
        return res if res.success else None
    res = client.wait_for(answered, 10.0, 'a forecast from the current orbit state')
    assert len(res.times_s) == 6 and res.model == 'lf'
