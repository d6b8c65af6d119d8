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
The node under a namespace: parameter files, unknown keys, frame_id and input QoS.

One node process runs as ``/sat1/thermal_estimator`` with the shipped parameter file
(keyed ``/**:``) and then a shared ``/**:`` file as a deployment might hold: keys of
other nodes the table does not know, and this spacecraft's ``frame_id``. Each test
would have caught a finding of issue 11: the shipped file keyed ``thermal_estimator:``
was ignored under a namespace (default limits applied), an unknown key stopped the node
(exit 2), a best-effort publisher of loads or orbit state was incompatible.
"""
from __future__ import annotations

import time

import pytest
import yaml

NS = '/sat1'
EST = 'thermal_estimator: estimator'
BENCH = 'thermal_estimator: surface optical_bench'
UNKNOWN = ('camera_driver.exposure_ms', 'other_node_rate_hz')
FRAME = 'sat1_base_link'


@pytest.fixture(scope='module')
def shared_params_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('params') / 'shared.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'camera_driver': {'exposure_ms': 4}, 'other_node_rate_hz': 30.0,
        'frame_id': FRAME}}}))
    return path


@pytest.fixture(scope='module')
def ros(running_node, shared_params_file):
    quick = {'checkpoints.piml_a': '/nonexistent.pt',      # fallbacks start faster
             'checkpoints.piml_as': '/nonexistent.pt', 'diagnostics_rate_hz': 5.0}
    with running_node(quick, namespace=NS,
                      extra_params_files=[shared_params_file]) as (node, client):
        yield node, client


@pytest.mark.ros
def test_the_shipped_file_applies_under_a_namespace(ros, node_params_file):
    _, client = ros
    shipped = yaml.safe_load(node_params_file.read_text())
    (params,) = [v['ros__parameters'] for v in shipped.values()]
    file_max = params['limits']['optical_bench']['max_k']
    default_max = params['default_limits']['max_k']
    assert file_max == 318.15 and default_max == 373.15      # the two are told apart
    got = client.get_parameters(['limits.optical_bench.max_k', 'default_model'])
    assert got == {'limits.optical_bench.max_k': file_max, 'default_model': 'piml-a'}

    def bench():
        d = client.latest_diagnostics()
        return d[BENCH] if d is not None and BENCH in d else None
    status = client.wait_for(bench, 20.0, 'the optical_bench status on /diagnostics')
    assert float(status.value('limit_max_K')) == pytest.approx(file_max)
    assert list(shipped) == ['/**']        # any namespace, any node name (docs/ros_node.md)


@pytest.mark.ros
def test_unknown_keys_of_a_shared_file_warn_and_the_node_runs(ros):
    node, client = ros
    assert node.alive()
    warnings = [line for line in node.log_text().splitlines()
                if 'does not know' in line]
    assert len(warnings) == 1, warnings                     # one warning for all of them
    assert '[WARN]' in warnings[0]
    assert all(name in warnings[0] for name in UNKNOWN), warnings[0]
    names = client.list_parameters()
    assert 'limits.optical_bench.max_k' in names and 'frame_id' in names
    assert not set(UNKNOWN) & set(names)                    # not kept as parameters


@pytest.mark.ros
def test_the_state_frame_follows_the_frame_id_parameter(ros):
    _, client = ros
    state = client.wait_for(client.latest_state, 20.0, f'{NS}/thermal_estimator/thermal_state')
    assert state.header.frame_id == FRAME                   # from the shared file
    assert client.set_parameters({'frame_id': 'spacecraft_body'})[0].successful
    t = time.monotonic()
    state = client.wait_for(lambda: client.latest_state(after=t + 0.5), 10.0, 'a new state')
    assert state.header.frame_id == 'spacecraft_body'
    refused = client.set_parameters({'frame_id': '/base_link'})[0]
    assert not refused.successful and 'frame_id' in refused.reason
    assert client.get_parameters(['frame_id']) == {'frame_id': 'spacecraft_body'}


@pytest.mark.ros
def test_best_effort_loads_and_orbit_reach_the_estimator(ros):
    """
    Match publishers with SensorDataQoS (best effort) on both inputs.

    Orbit state, then loads become the estimator's loads source (a reliable-only
    subscription would see neither).
    """
    from rclpy.qos import qos_profile_sensor_data
    _, client = ros
    base = f'{NS}/thermal_estimator'
    orbit_pub = client.node.create_publisher(client.OrbitState, f'{base}/orbit_state',
                                             qos_profile_sensor_data)
    loads_pub = client.node.create_publisher(client.ThermalLoads, f'{base}/thermal_loads',
                                             qos_profile_sensor_data)
    try:
        orbit = client.OrbitState(orbit_number=1, beta_deg=30.0, orbit_angle_deg=90.0)
        loads = client.ThermalLoads(loads_w=[1.0] * 830)
        for pub, msg, source in ((orbit_pub, orbit, 'orbit'), (loads_pub, loads, 'loads')):
            t = time.monotonic()

            def used(pub=pub, msg=msg, source=source, t=t):
                pub.publish(msg)
                d = client.latest_diagnostics(after=t)
                return d if d is not None and d[EST].value('loads_source') == source else None
            client.wait_for(used, 20.0, f'loads_source = {source} from a best-effort publisher')
    finally:
        client.node.destroy_publisher(orbit_pub)
        client.node.destroy_publisher(loads_pub)
