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

"""Inputs applied at their stamps: clock skew, late readings replayed, arrival order."""
from __future__ import annotations

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from thermal_piml_ros.estimation.estimator import EstimatorConfig, ThermalEstimator
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import PhysicsSolver

T0 = 100.0            # clock start (a zero stamp means "unset")
TICK = 0.1            # the node's update period


@pytest.fixture(scope='module')
def hf(sc):
    physics = PhysicsSolver(sc, view_factors=(np.zeros((sc.n_dense, sc.n_dense)),
                                              np.ones(sc.n_dense)))
    return create_model('hf', physics)


def make(sc, hf, **kw):
    """Estimator with the hf model, zero orbit loads and the gate of the defaults."""
    return ThermalEstimator(sc, hf, EstimatorConfig(**kw), 290.0,
                            orbit_loads=lambda b, a: (np.zeros(sc.n_dense), False))


def run(sc, hf, readings, loads, end_s, delays=None):
    """
    Tick from T0 to ``end_s``; each input arrives ``delay`` after its stamp.

    ``readings``: (stamp, node, K); ``loads``: (stamp, W per node). Inputs arriving at one
    time are delivered in the order given. Returns the estimator after the last tick.
    """
    est = make(sc, hf)
    inputs = [('m', *r) for r in readings] + [('l', *q) for q in loads]
    delays = delays or [0.0] * len(inputs)
    events = [(T0 + TICK * k, 0, i, None) for i, k in enumerate(
        range(int(round((end_s - T0) / TICK)) + 1))]
    events += [(inp[1] + d, 1, i, inp) for i, (inp, d) in enumerate(zip(inputs, delays))]
    for time_s, _, _, inp in sorted(events, key=lambda e: e[:3]):
        if inp is None:
            est.propagate_to(time_s)
            continue
        try:
            if inp[0] == 'm':
                est.receive_measurement(inp[2], inp[3], 0.25, inp[1], time_s)
            else:
                est.receive_loads(np.full(sc.n_dense, inp[2]), inp[1], time_s)
        except ValueError:
            pass            # gated: refusals depend on the order of the history alone
    est.propagate_to(end_s)
    return est


def test_a_late_reading_gives_the_on_time_estimate(sc, hf):
    k1, k2 = sc.dense_slices()[0].start + 7, sc.dense_slices()[2].start + 31
    readings = [(T0 + 0.75, k1, 293.0), (T0 + 1.33, k2, 287.5)]
    loads = [(T0 + 0.5, 0.02), (T0 + 1.05, 0.05)]
    on_time = run(sc, hf, readings, loads, T0 + 3.0)
    late = run(sc, hf, readings, loads, T0 + 3.0, delays=[2.1, 1.5, 1.9, 0.35])
    assert late.counters.late_inputs == 4 and late.counters.replayed_steps > 0
    assert on_time.counters.late_inputs == 0
    assert late.counters.measurements == on_time.counters.measurements == 2
    np.testing.assert_allclose(late.T, on_time.T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(late.P, on_time.P, rtol=0, atol=1e-9)
    # the test tells: the same readings applied at their receipt give another estimate
    at_receipt = run(sc, hf, [(t + d, k, z) for (t, k, z), d in zip(readings, (2.1, 1.5))],
                     [(t + d, q) for (t, q), d in zip(loads, (1.9, 0.35))], T0 + 3.0)
    assert np.max(np.abs(at_receipt.T - on_time.T)) > 1e-3


def test_stamps_beyond_the_clock_skew_are_refused_within_it_applied_at_receipt(sc, hf):
    est = make(sc, hf, max_clock_skew_s=0.5)
    est.propagate_to(T0)
    k = sc.dense_slices()[0].start
    with pytest.raises(ValueError, match='future_stamp'):
        est.receive_measurement(k, 291.0, 0.0, T0 + 1.2 + 0.51, T0 + 1.2)
    with pytest.raises(ValueError, match='future_stamp'):
        est.receive_loads(np.zeros(sc.n_dense), T0 + 2.0, T0 + 1.2)
    c = est.counters
    assert (c.rejected_future_stamp, c.rejected_measurements, c.rejected_loads) == (2, 1, 1)
    assert c.measurements == 0
    est.receive_measurement(k, 291.0, 0.0, T0 + 1.2 + 0.49, T0 + 1.2)
    assert est.time_s == pytest.approx(T0 + 1.2) and est.counters.measurements == 1
    assert est.last_input_s() == pytest.approx(T0 + 1.2)
    est.receive_measurement(k, 291.0, 0.0, 0.0, T0 + 1.3)            # unset stamp: now
    assert est.time_s == pytest.approx(T0 + 1.3)


def test_readings_older_than_the_delay_bound_are_refused(sc, hf):
    est = make(sc, hf, max_delay_s=2.0)
    for k in range(31):
        est.propagate_to(T0 + TICK * k)
    node = sc.dense_slices()[1].start
    before = est.T.copy()
    with pytest.raises(ValueError, match='too_late'):
        est.receive_measurement(node, 295.0, 0.0, T0 + 0.9, T0 + 3.0)   # 2.1 s old
    with pytest.raises(ValueError, match='too_late'):
        est.receive_orbit(10.0, 20.0, T0 + 0.5, T0 + 3.0)
    c = est.counters
    assert (c.rejected_too_late, c.rejected_measurements, c.rejected_orbit) == (2, 1, 1)
    np.testing.assert_array_equal(est.T, before)
    est.receive_measurement(node, 295.0, 0.0, T0 + 1.1, T0 + 3.0)       # 1.9 s old
    assert est.counters.late_inputs == 1 and est.time_s == pytest.approx(T0 + 3.0)
    assert est.T[node] > before[node]
    # before the first propagation nothing can be rolled back to
    fresh = make(sc, hf)
    fresh.propagate_to(T0)
    with pytest.raises(ValueError, match='too_late'):
        fresh.receive_measurement(node, 295.0, 0.0, T0 - 0.5, T0)


@settings(max_examples=12, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 24), st.integers(0, 3), st.floats(-3.0, 3.0),
                          st.floats(0.0, 2.5)), min_size=2, max_size=6),
       st.randoms(use_true_random=False))
def test_any_arrival_order_gives_the_time_ordered_estimate(sc, hf, draws, rnd):
    """
    Check that readings arriving in any order give the time-ordered estimate.

    Readings (stamp tick, sensor, offset K, delay s) arrive in any order within the
    delay bound. The replay re-runs the same float operations in the same order (ties
    broken by node and value, not arrival), so the results agree to rounding: 1e-9 K is
    far below any physical meaning and far above 0, which the test meets exactly in
    practice.
    """
    nodes = [sc.dense_slices()[s].start + 5 * s for s in range(4)]
    readings = [(T0 + TICK * tick + 0.037, nodes[s], 290.0 + z) for tick, s, z, _ in draws]
    order = list(range(len(readings)))
    rnd.shuffle(order)
    shuffled = [readings[i] for i in order]
    delays = [draws[i][3] for i in order]
    ordered = run(sc, hf, sorted(readings), [], T0 + 5.0)
    arrived = run(sc, hf, shuffled, [], T0 + 5.0, delays=delays)
    np.testing.assert_allclose(arrived.T, ordered.T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arrived.P, ordered.P, rtol=0, atol=1e-9)


def test_turning_the_history_off_and_on_at_runtime_starts_it_afresh(sc, hf):
    est = make(sc, hf)
    node = sc.dense_slices()[0].start
    for k in range(5):
        est.propagate_to(T0 + TICK * k)
    est.config.max_delay_s = 0.0
    est.propagate_to(T0 + 0.5)
    with pytest.raises(ValueError, match='too_late'):
        est.receive_measurement(node, 291.0, 0.0, T0 + 0.45, T0 + 0.5)
    est.config.max_delay_s = 5.0
    with pytest.raises(ValueError, match='too_late'):      # before the history's start
        est.receive_measurement(node, 291.0, 0.0, T0 + 0.45, T0 + 0.5)
    for k in range(6, 10):
        est.propagate_to(T0 + TICK * k)
    est.receive_measurement(node, 291.0, 0.0, T0 + 0.75, T0 + 0.9)
    assert est.counters.late_inputs == 1 and est.time_s == pytest.approx(T0 + 0.9)
