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
The /diagnostics status building of the node, tested without a ROS graph.

Surface limit statuses, the estimator health status, and the DiagnosticArray message
round trip.

(The same statuses published by a running node are tested in test/ros/test_node_diagnostics.py.)
"""
from thermal_piml_ros.estimation.limits import check_limits, ERROR, OK, STALE, SurfaceLimits, WARN
from thermal_piml_ros.node import diagnostics


def test_surface_statuses_carry_the_limit_levels_and_values():
    lim = {'a': SurfaceLimits(200.0, 300.0, 10.0), 'b': SurfaceLimits(200.0, 300.0, 10.0),
           'c': SurfaceLimits(200.0, 300.0, 10.0), 'd': SurfaceLimits(200.0, 300.0, 10.0)}
    checks = check_limits(['a', 'b', 'c', 'd'], [250, 205, 150, 250], [260, 260, 260, 295],
                          [255, 230, 200, 270], lim)
    st = diagnostics.surface_statuses(checks, 'n', 'sc')
    assert [s.level for s in st] == [OK, WARN, ERROR, WARN]
    assert st[0].name == 'n: surface a' and st[0].hardware_id == 'sc'
    assert st[2].value('min_K') == '150' and st[2].value('limit_min_K') == '200'
    assert 'below min' in st[2].message and 'min limit' in st[1].message


def test_health_status_warns_on_fallback_stale_input_and_deadlines_errors_on_failure():
    base = {'default_model': 'piml-a', 'default_model_in_use': 'piml-a',
            'estimator_model': 'hf', 'estimator_model_in_use': 'hf', 'fallback_model': 'lf',
            'input_age_s': 0.5}
    ok = diagnostics.health_status(diagnostics.HealthInfo(**base), 'n', 'sc')
    assert ok.level == OK and ok.name == 'n: estimator'
    fb = diagnostics.health_status(diagnostics.HealthInfo(
        **{**base, 'default_model_in_use': 'lf'},
        fallback_reasons={'piml-a': 'checkpoint x.pt: CheckpointError: truncated'}), 'n', 'sc')
    assert fb.level == WARN and 'x.pt' in fb.message and 'piml-a' in fb.message
    stale = diagnostics.health_status(diagnostics.HealthInfo(
        **{**base, 'input_age_s': 60.0}), 'n', 'sc')
    assert stale.level == WARN and 'stale' in stale.message
    none = diagnostics.health_status(diagnostics.HealthInfo(**{**base, 'input_age_s': None}),
                                     'n', 'sc')
    assert none.level == WARN and none.value('input_age_s') == 'none'
    late = diagnostics.health_status(diagnostics.HealthInfo(
        **base, deadline_misses=4, deadline_misses_recent=2), 'n', 'sc')
    assert late.level == WARN and 'deadline' in late.message
    err = diagnostics.health_status(diagnostics.HealthInfo(
        **base, error_recent=True, last_error='boom'), 'n', 'sc')
    assert err.level == ERROR and 'boom' in err.message


def test_statuses_round_trip_through_a_diagnostic_array_message():
    st = [diagnostics.Status('n: surface a', WARN, 'hot', 'sc', (('max_K', '301'),)),
          diagnostics.Status('n: estimator', OK, 'fine', 'sc')]
    from builtin_interfaces.msg import Time
    msg = diagnostics.to_msg(st, Time(sec=5, nanosec=0))
    assert msg.header.stamp.sec == 5 and len(msg.status) == 2
    assert msg.status[0].level == bytes([WARN])
    back = [diagnostics.from_msg(s) for s in msg.status]
    assert back == st


def _health(**kw):
    base = {'default_model': 'piml-a', 'default_model_in_use': 'piml-a',
            'estimator_model': 'hf', 'estimator_model_in_use': 'hf', 'fallback_model': 'lf',
            'input_age_s': 0.5}
    return diagnostics.health_status(diagnostics.HealthInfo(**{**base, **kw}), 'n', 'sc')


def test_a_stopped_clock_is_stale_and_names_use_sim_time():
    """use_sim_time set without /clock silently stopped both publishers (issue 15, item 10)."""
    assert _health(update_age_s=0.2, stale_after_s=1.0).level == OK
    st = _health(update_age_s=7.5, stale_after_s=1.0, use_sim_time=True)
    assert st.level == STALE and st.level_name == 'STALE'
    assert 'not updated for 7.5 s' in st.message and '/clock' in st.message
    assert st.value('use_sim_time') == 'true' and st.value('update_age_s') == '7.5'
    assert _health(update_age_s=7.5, stale_after_s=1.0).level == STALE


def test_refused_inputs_clamps_and_resets_are_counted_and_raise_the_level():
    """Rejected loads / orbit messages were only logged (issue 15, item 11)."""
    st = _health(rejected_measurements=4, rejected_bounds=2, rejected_gate=1, rejected_frames=1,
                 rejected_loads=3, rejected_orbit=2, inputs_rejected_recent=9)
    assert st.level == WARN and '9 inputs refused' in st.message
    assert (st.value('loads_rejected'), st.value('orbit_rejected')) == ('3', '2')
    assert (st.value('measurements_rejected_bounds'), st.value('measurements_rejected_gate'),
            st.value('measurements_rejected_frame')) == ('2', '1', '1')
    quiet = _health(rejected_loads=3, inputs_rejected_recent=0)
    assert quiet.level == OK and quiet.value('loads_rejected') == '3'
    clamp = _health(clamps=1, clamps_recent=1)
    assert clamp.level == WARN and 'clamped' in clamp.message
    reset = _health(resets=2, propagation_errors=2, error_recent=True, last_error='divergent')
    assert reset.level == ERROR and 'last good' in reset.message
    assert reset.value('propagation_resets') == '2'
