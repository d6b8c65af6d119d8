"""The /diagnostics status building of the node, without a ROS graph: surface limit
statuses, the estimator health status, and the DiagnosticArray message round trip.

(The same statuses published by a running node are tested in test/ros/test_node_diagnostics.py.)
"""
from thermal_piml_ros.estimation.limits import ERROR, OK, WARN, SurfaceLimits, check_limits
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
    base = dict(default_model='piml-a', default_model_in_use='piml-a', estimator_model='hf',
                estimator_model_in_use='hf', fallback_model='lf', input_age_s=0.5)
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
