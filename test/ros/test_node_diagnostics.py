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
/diagnostics, fallback, limits scenario, parameters and sim time of thermal_estimator.

The ROS tests share one node process started with a corrupt piml-a checkpoint
(fallback path), the persistence model as estimator (the estimate changes only
through the test's measurements, so levels are deterministic), 5 Hz
diagnostics, ``use_sim_time`` with /clock published by the test and a sensor table of
one sensor (``tc_bench_01``: optical_bench, dense index 12). The pure
status building (no ROS graph) is tested in test/unit/test_node_diagnostics_status.py.
"""
from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

from helpers import REPO_ROOT
import pytest
from thermal_piml_ros.estimation.limits import ERROR, OK, WARN

SIM_START = 1000.0
EST = 'thermal_estimator: estimator'


@pytest.fixture(scope='module')
def corrupt_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp('ckpt') / 'corrupt_piml_a.pt'
    path.write_bytes(b'PK\x03\x04 this is not a torch checkpoint' * 10)
    return path


@pytest.fixture(scope='module')
def ros(corrupt_checkpoint, running_node):
    params = {'checkpoints.piml_a': str(corrupt_checkpoint), 'default_model': 'piml-a',
              'estimator_model': 'persistence', 'diagnostics_rate_hz': 5.0,
              'use_sim_time': 'true', 'sensors.names': '[tc_bench_01]',
              'sensors.tc_bench_01.surface': 'optical_bench', 'sensors.tc_bench_01.index': 12}
    with running_node(params, clock=True) as (node, client):
        yield node, client


def diag_where(client, predicate, timeout, what, after=0.0):
    def check():
        d = client.latest_diagnostics(after=after)
        return d if d is not None and predicate(d) else None
    return client.wait_for(check, timeout, what)


@pytest.mark.ros
def test_fallback_is_warn_naming_the_reason(ros, corrupt_checkpoint):
    _, client = ros
    # a status after the first sim-time state: one from before the node's first /clock
    # (or its first update, on a loaded machine) is rightly STALE
    client.wait_for(client.latest_state, 30.0, 'a state')
    t = time.monotonic()
    d = diag_where(client, lambda d: EST in d, 20.0, 'estimator status', after=t)
    est = d[EST]
    assert est.level == WARN
    assert 'piml-a' in est.message and 'fallback' in est.message
    assert corrupt_checkpoint.name in est.message          # names the reason (the bad file)
    assert corrupt_checkpoint.name in est.value('fallback_reason.piml-a')
    assert est.value('default_model') == 'piml-a'
    assert est.value('default_model_in_use') == 'lf'
    res = client.call(model='piml-a', initial_temperatures_k=[290.0] * 830, loads_w=[0.0] * 830)
    assert res.success and res.model == 'lf'
    assert 'fallback' in res.message and corrupt_checkpoint.name in res.message
    # no error_bounds.json next to piml-a's checkpoint: no bounds, and the message says so
    assert list(res.surface_error_bound_k) == [] and math.isnan(res.coverage)
    assert 'no error bounds' in res.message and '\n' not in res.message


@pytest.mark.ros
def test_sim_time_drives_stamps(ros):
    _, client = ros
    state = client.wait_for(client.latest_state, 20.0, 'thermal_state')
    stamp = state.header.stamp.sec + 1e-9 * state.header.stamp.nanosec
    assert SIM_START <= stamp < SIM_START + 3600.0, stamp      # /clock time, not wall time
    # A status published before the node's first /clock message rightly says 0;
    # the one asked for here comes after a sim-time stamped state was seen.
    d = diag_where(client, lambda d: EST in d, 10.0, 'estimator status',
                   after=time.monotonic())
    assert SIM_START <= float(d[EST].value('clock_s')) < SIM_START + 3600.0


@pytest.mark.ros
def test_the_state_frame_is_base_link_by_default(ros):
    """REP-105 body frame, the same as in the bags of ``generate`` (test/unit/test_bags.py)."""
    _, client = ros
    state = client.wait_for(client.latest_state, 20.0, 'thermal_state')
    assert state.header.frame_id == 'base_link'


@pytest.mark.ros
def test_scenario_warn_then_error_on_one_surface_only(ros):
    """Measurements drive gimbal_1 into its warn margin, then past its max limit."""
    _, client = ros
    d0 = diag_where(client, lambda d: sum(n.startswith('thermal_estimator: surface ')
                                          for n in d) == 11, 20.0, '11 surface statuses')
    surfaces = [n for n in d0 if n.startswith('thermal_estimator: surface ')]
    target = 'thermal_estimator: surface gimbal_1'
    assert all(d0[n].level == OK for n in surfaces), {n: d0[n].message for n in surfaces}
    limit_max = float(d0[target].value('limit_max_K'))
    margin = float(d0[target].value('warn_margin_K'))
    for kelvin, level in ((limit_max - margin / 2, WARN), (limit_max + 10.0, ERROR)):
        t = time.monotonic()
        deadline = t + 15.0
        got = None
        while time.monotonic() < deadline and got is None:
            client.publish_measurement('gimbal_1/5', kelvin)
            time.sleep(0.05)
            d = client.latest_diagnostics(after=t)
            if d is not None and target in d and d[target].level == level:
                got = d
        assert got is not None, f'gimbal_1 never reached level {level} at {kelvin} K'
        others = {n: got[n].level for n in surfaces if n != target}
        assert set(others.values()) == {OK}, others
        assert 'max limit' in got[target].message
    est = got[EST]
    assert int(est.value('measurements_applied')) > 0
    assert est.value('input_age_s') != 'none'
    # Unknown sensor frames are rejected and counted, the node carries on.
    client.publish_measurement('no_such_surface/1', 300.0)
    client.publish_measurement('gimbal_1/999', 300.0)
    diag_where(client, lambda d: int(d[EST].value('measurements_rejected')) >= 2, 10.0,
               'rejected measurements counted')


@pytest.mark.ros
def test_orbit_state_becomes_the_loads_source(ros):
    _, client = ros
    msg = client.OrbitState()
    msg.orbit_number = 3
    msg.beta_deg = 30.0
    msg.orbit_angle_deg = 90.0
    t = time.monotonic()

    def orbit_used():
        client.orbit_pub.publish(msg)
        d = client.latest_diagnostics(after=t)
        return d if d is not None and d[EST].value('loads_source') == 'orbit' else None
    d = client.wait_for(orbit_used, 20.0, 'loads_source = orbit in /diagnostics')
    assert float(d[EST].value('input_age_s')) < 5.0


@pytest.mark.ros
def test_best_effort_sensor_readings_reach_the_estimator(ros):
    """
    Match a driver publishing with SensorDataQoS (best effort): its readings are applied.

    A reliable-only subscription would be incompatible and apply none.
    """
    from rclpy.qos import qos_profile_sensor_data
    _, client = ros
    pub = client.node.create_publisher(client.Temperature,
                                       '/thermal_estimator/measured_temperatures',
                                       qos_profile_sensor_data)
    try:
        t = time.monotonic()
        d0 = client.wait_for(lambda: client.latest_diagnostics(after=t), 20.0, '/diagnostics')
        before = int(d0[EST].value('measurements_applied'))

        def applied():
            msg = client.Temperature()
            msg.header.frame_id = 'main_1/44'          # main_1 is dense nodes 0..99
            state = client.latest_state()
            msg.temperature = float(state.temperatures_k[44]) - 273.15   # inside the gate
            msg.variance = 0.25
            pub.publish(msg)
            d = client.latest_diagnostics(after=time.monotonic() - 1.0)
            return d if d is not None and int(
                d[EST].value('measurements_applied')) > before else None
        client.wait_for(applied, 20.0, 'a best-effort reading applied')
    finally:
        client.node.destroy_publisher(pub)


@pytest.mark.ros
def test_runtime_parameter_updates_are_validated(ros):
    node, client = ros
    bad = client.set_parameters({'publish_rate_hz': -1.0})
    assert not bad[0].successful
    bad = client.set_parameters({'limits.main_1.min_k': 400.0})      # above max_k
    assert not bad[0].successful and 'limits.main_1' in bad[0].reason
    bad = client.set_parameters({'default_model': 'magic'})
    assert not bad[0].successful and 'default_model' in bad[0].reason
    ro = client.set_parameters({'fallback_model': 'hf'})                # read-only
    assert not ro[0].successful
    ok = client.set_parameters({'default_model': 'hf', 'limits.main_2.warn_margin_k': 5.0})
    assert all(r.successful for r in ok), [r.reason for r in ok]
    res = client.call(model='', initial_temperatures_k=[290.0] * 830, loads_w=[0.0] * 830)
    assert res.success and res.model == 'hf'
    t = time.monotonic()
    d = diag_where(client, lambda d: d['thermal_estimator: surface main_2'].value(
        'warn_margin_K') == '5', 10.0, 'new warn margin in /diagnostics', after=t)
    assert d[EST].value('default_model') == 'hf'
    assert node.alive()


def _counters(d) -> dict:
    keys = ('measurements_applied', 'inputs_applied_late', 'inputs_rejected_too_late',
            'inputs_rejected_future_stamp', 'measurements_rejected_frame')
    return {k: int(d[EST].value(k)) for k in keys}


@pytest.mark.ros
def test_readings_are_applied_at_their_stamps_and_the_sensor_table_maps_frames(ros):
    """
    Check that readings are applied at their stamps and table frames are mapped.

    A reading stamped 1.5 s back (a delayed message) is applied at its stamp (rolled back
    and replayed: counted as applied late); 30 s back is too late, 10 s ahead a future
    stamp, both refused; a sensor-table frame is applied. The receipt-time code applied
    all three stamped readings and refused the table frame.
    """
    _, client = ros
    bench = 500                                      # optical_bench: dense nodes 500..599

    def send(frame: str, offset_s: float | None, node: int) -> None:
        state = client.latest_state()
        msg = client.Temperature()
        msg.header.frame_id = frame
        if offset_s is not None:                     # None: stamp unset (= receipt)
            ns = state.header.stamp.sec * 10 ** 9 + state.header.stamp.nanosec
            ns += int(offset_s * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10 ** 9)
        msg.temperature = float(state.temperatures_k[node]) - 273.15   # inside the gate
        msg.variance = 0.25
        client.temp_pub.publish(msg)

    def after_sending(frame, offset_s, node, grown: str, what: str) -> tuple:
        # The counters before: from a status built after the readings of the previous step
        # (sent while polling for its counter) were all handled.
        before = settled_counters()

        def done():
            send(frame, offset_s, node)
            d = client.latest_diagnostics(after=time.monotonic() - 0.5)
            return d if d is not None and _counters(d)[grown] > before[grown] else None
        return before, _counters(client.wait_for(done, 20.0, what))

    def settled_counters() -> dict:
        def same_twice():
            t = time.monotonic()
            first = client.wait_for(lambda: client.latest_diagnostics(after=t), 20.0,
                                    '/diagnostics')
            time.sleep(0.5)
            t = time.monotonic()
            second = client.wait_for(lambda: client.latest_diagnostics(after=t), 20.0,
                                     '/diagnostics')
            c1, c2 = _counters(first), _counters(second)
            return c2 if c1 == c2 else None
        return client.wait_for(same_twice, 30.0, 'settled counters')

    client.wait_for(client.latest_state, 20.0, 'a state')
    b, a = after_sending('main_1/44', -1.5, 44, 'inputs_applied_late', 'a late reading')
    assert a['measurements_applied'] > b['measurements_applied']
    for offset, counter in ((-30.0, 'inputs_rejected_too_late'),
                            (10.0, 'inputs_rejected_future_stamp')):
        b, a = after_sending('main_1/44', offset, 44, counter, counter)
        assert a['measurements_applied'] == b['measurements_applied'], counter
    b, a = after_sending('tc_bench_01', None, bench + 12, 'measurements_applied',
                         'a reading of tc_bench_01')
    assert a['measurements_rejected_frame'] == b['measurements_rejected_frame']


@pytest.mark.ros
def test_sigint_stops_the_node_with_exit_0_within_2s(ros):
    node, _ = ros
    rc, seconds = node.stop(signal.SIGINT)
    assert rc == 0 and seconds < 2.0, (rc, seconds, node.log_text()[-2000:])


@pytest.mark.ros
def test_invalid_params_file_exits_naming_the_parameter(tmp_path, ros_env, node_params_file):
    """
    Stop the node on a bad value of a known parameter, naming it.

    Unknown names only warn (test/ros/test_node_namespace.py).
    """
    text = node_params_file.read_text()
    cases = {
        'publish_rate_hz': text.replace('publish_rate_hz: 10.0', 'publish_rate_hz: -5.0'),
        'materials.main.emissivity': text.replace('emissivity: 0.82', 'emissivity: 1.5'),
        'limits.gimbal_1': text.replace('gimbal_1:      {min_k: 213.15',
                                        'gimbal_1:      {min_k: 413.15'),
    }
    procs = {}
    for name, content in cases.items():
        f = tmp_path / f'{name}.yaml'
        f.write_text(content)
        assert content != text
        procs[name] = subprocess.Popen(
            [sys.executable, '-m', 'thermal_piml_ros.node.estimator_node', '--ros-args',
             '--params-file', str(f)], cwd=REPO_ROOT, env=ros_env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
    try:
        for name, p in procs.items():
            out, err = p.communicate(timeout=120)
            assert p.returncode not in (0, None), name
            assert f"'{name}'" in err, f'{name}: {err[-500:]}'
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
