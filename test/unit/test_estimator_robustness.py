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
The estimator against bad inputs (issue 15, items 1, 10, 11).

Physical bounds on readings, loads and the state, the innovation gate, a correction that
cannot overshoot, divergent propagation, strict sensor frames, start-up checks; and
Hypothesis properties: random reading sequences never leave the physical bounds, and the
estimate recovers from outliers.
"""
from __future__ import annotations

import math

from helpers import REPO_ROOT
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from thermal_piml_ros.common.constants import KELVIN_OFFSET
from thermal_piml_ros.estimation.covariance import SurfaceCovariance
from thermal_piml_ros.estimation.estimator import EstimatorConfig, ThermalEstimator
from thermal_piml_ros.models.base import Prediction
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.node import parameters
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.physical_bounds import physical_bounds
import yaml

C = KELVIN_OFFSET


@pytest.fixture(scope='module')
def physics(sc):
    return PhysicsSolver(sc, view_factors=(np.zeros((sc.n_dense, sc.n_dense)),
                                           np.ones(sc.n_dense)))


@pytest.fixture(scope='module')
def hf(physics):
    return create_model('hf', physics)


@pytest.fixture(scope='module')
def persistence(physics):
    return create_model('persistence', physics)


def zero_orbit(sc):
    return lambda beta, angle: (np.zeros(sc.n_dense), False)


def estimator(sc, model, **cfg):
    return ThermalEstimator(sc, model, EstimatorConfig(**cfg), initial_temperature_k=290.0,
                            orbit_loads=zero_orbit(sc))


def surface(est, name):
    return est.slices[est.surface_names.index(name)]


def in_bounds(est) -> bool:
    b = physical_bounds(est.sc)
    return bool(np.all(np.isfinite(est.T)) and np.all(est.T >= b.min_measurement_k)
                and np.all(est.T <= b.max_k))


# ---------------------------------------------------------------------------- item 1

def test_a_finite_outlier_then_a_normal_reading_keeps_the_surface_physical(sc, hf):
    """300 C on main_1/44 then 20 C drove main_1 to -201 K (the old update)."""
    for gate in (0.0, 5.0):
        est = estimator(sc, hf, innovation_gate_sigma=gate)
        k = est.parse_frame_id('main_1/44')
        for t, z in ((0.1, 300.0 + C), (0.2, 20.0 + C)):
            est.propagate_to(t)
            try:
                est.correct(k, z)
            except ValueError:
                assert gate > 0
        sl = surface(est, 'main_1')
        assert np.all(est.T[sl] >= 285.0) and np.all(est.T[sl] <= 300.0 + C), gate
        est.propagate_to(1.0)
        assert est.counters.errors == 0 and in_bounds(est)


def test_repeated_readings_do_not_overshoot_the_neighbours(sc, persistence):
    """
    Every node of the surface stays within [prior, readings] after repeated readings.

    100 C then five 20 C readings drove neighbours to 9.6 K; now every node stays within
    [prior, readings] (gate off, so every reading is applied).
    """
    est = estimator(sc, persistence, innovation_gate_sigma=0.0)
    k = est.parse_frame_id('main_1/44')
    readings = [100.0 + C] + [20.0 + C] * 5
    for z in readings:
        est.correct(k, z)
    sl = surface(est, 'main_1')
    lo, hi = min(290.0, *readings), max(290.0, *readings)
    assert np.all(est.T[sl] >= lo - 1e-9) and np.all(est.T[sl] <= hi + 1e-9)
    moved = est.T[sl] - 290.0
    assert np.all(moved <= moved[44] + 1e-9)            # nobody moves more than the sensor node
    assert est.counters.measurements == 6


@pytest.mark.parametrize('celsius', [1e6, -1e6, math.nan, math.inf, -math.inf, -273.0, 600.0])
def test_readings_outside_the_physical_bounds_are_refused_and_counted(sc, persistence,
                                                                      celsius):
    est = estimator(sc, persistence, innovation_gate_sigma=0.0)
    k = est.parse_frame_id('main_1/44')
    with pytest.raises(ValueError, match='physical bounds'):
        est.correct(k, celsius + C)
    assert np.all(est.T == 290.0)
    assert est.counters.rejected_bounds == 1 and est.counters.rejected_measurements == 1


def test_a_bad_reading_variance_is_refused(sc, persistence):
    est = estimator(sc, persistence)
    for v in (math.nan, math.inf, -1.0):
        with pytest.raises(ValueError, match='variance'):
            est.correct(0, 291.0, variance_k2=v)
    assert np.all(est.T == 290.0) and est.counters.rejected_measurements == 3


def test_loads_of_1e12_w_are_refused_and_later_valid_loads_work(sc, hf):
    """1e12 W per node gave 1.2e10 K in one tick; later valid loads were then ignored."""
    est = estimator(sc, hf)
    est.propagate_to(0.0)
    with pytest.raises(ValueError, match='physical bound'):
        est.set_loads(np.full(sc.n_dense, 1e12), 0.0)
    assert est.counters.rejected_loads == 1
    est.propagate_to(0.5)
    assert in_bounds(est) and est.T.max() <= 290.0       # integrated nothing of it
    Q = np.full(sc.n_dense, 2.0)
    est.set_loads(Q, 0.5)
    ref = estimator(sc, hf)
    ref.propagate_to(0.5)
    ref.T = est.T.copy()
    ref.set_loads(Q, 0.5)
    for e in (est, ref):
        e.propagate_to(2.5)
    np.testing.assert_allclose(est.T, ref.T, rtol=0, atol=1e-9)
    assert est.counters.errors == 0 and est.loads_source == 'loads'


def test_orbit_states_outside_their_ranges_are_counted(sc, hf):
    est = estimator(sc, hf)
    for beta, angle in ((95.0, 0.0), (math.nan, 0.0), (0.0, math.inf)):
        with pytest.raises(ValueError):
            est.set_orbit(beta, angle, 0.0)
    assert est.counters.rejected_orbit == 3 and est.orbit is None


def test_the_innovation_gate_is_on_by_default_with_the_documented_threshold(sc):
    cfg = yaml.safe_load((REPO_ROOT / 'config' / 'thermal_estimator.yaml').read_text())
    tuning = cfg['/**']['ros__parameters']['estimator']
    row = parameters.rows_by_name(parameters.phase1_rows())['estimator.innovation_gate_sigma']
    assert EstimatorConfig().innovation_gate_sigma == row.default == 5.0
    assert tuning['innovation_gate_sigma'] == 5.0
    assert tuning['reacquire_count'] == EstimatorConfig().reacquire_count == 5
    doc = (REPO_ROOT / 'docs' / 'ros_node.md').read_text()
    assert '`estimator.innovation_gate_sigma` | 5.0' in doc


def test_consistent_gated_readings_are_believed_inconsistent_ones_are_not(sc, persistence):
    est = estimator(sc, persistence)
    k = est.parse_frame_id('gimbal_1/5')
    for z in (350.0, 420.0, 350.0, 420.0, 350.0, 420.0):      # a flapping sensor: refused
        with pytest.raises(ValueError, match='gate'):
            est.correct(k, z)
    assert est.T[k] == 290.0 and est.counters.rejected_gate == 6
    for i in range(4):                                       # a true change: believed
        with pytest.raises(ValueError, match='gate'):
            est.correct(k, 350.0 + 0.1 * i)
    est.correct(k, 350.0)
    assert est.counters.reacquired == 1
    assert est.T[k] == pytest.approx(350.0, abs=0.1)
    sl = surface(est, 'gimbal_1')
    assert np.all(est.T[sl] >= 290.0 - 1e-9) and np.all(est.T[sl] <= 350.0 + 1e-9)
    est.correct(k, 350.2)                                    # tracked from now on
    assert est.counters.rejected_gate == 10


# ---------------------------------------------------------------------------- propagation

class ScriptedModel:
    """A model that returns ``make(T0)`` (or raises it, when it is an exception)."""

    def __init__(self, make):
        self.make = make

    def predict(self, T0, Q, horizon_s):
        out = self.make(np.asarray(T0, float))
        if isinstance(out, Exception):
            raise out
        return Prediction('scripted', out, (3,) * 11, 0.0)


@pytest.mark.parametrize('make, word', [
    (lambda T: np.full_like(T, math.nan), 'non-finite'),
    (lambda T: np.full_like(T, 1.2e10), 'divergent'),
    (lambda T: -T, 'divergent'),
    (lambda T: ValueError('unstable explicit step'), 'unstable'),
])
def test_a_divergent_propagation_keeps_the_last_good_estimate(sc, make, word):
    est = estimator(sc, ScriptedModel(make))
    est.T[:] = np.linspace(250.0, 300.0, sc.n_dense)
    good = est.T.copy()
    est.propagate_to(0.0)
    assert est.propagate_to(0.3) == 3
    np.testing.assert_array_equal(est.T, good)
    assert est.counters.resets == est.counters.errors == 1
    assert word in est.counters.last_error
    assert est.P.min() > EstimatorConfig().initial_variance_k2     # less certain after it


def test_a_propagation_past_the_bounds_is_clamped_and_counted(sc):
    b = physical_bounds(sc)
    est = estimator(sc, ScriptedModel(lambda T: np.where(np.arange(T.size) % 2, 1.5 * b.max_k,
                                                         1.0)))
    est.propagate_to(0.0)
    est.propagate_to(0.1)
    assert est.counters.clamps == 1 and est.counters.resets == 0
    assert est.T.max() == b.max_k and est.T.min() == b.min_measurement_k


def test_the_start_up_check_refuses_a_model_that_cannot_propagate_a_tick(sc, physics):
    ann = create_model('ann', physics, checkpoint=str(REPO_ROOT / 'models' / 'ann_python.pt'))
    with pytest.raises(ValueError, match='50 s ahead only'):
        estimator(sc, ann).check_model(0.1)
    estimator(sc, create_model('lf', physics)).check_model(0.1)


def test_initial_temperature_outside_the_physical_bounds_is_refused(sc, hf):
    values = {p.name: p.default for p in parameters.phase1_rows()}
    row = parameters.rows_by_name(parameters.expanded_rows(sc, values))['initial_temperature_k']
    b = physical_bounds(sc)
    assert row.lo == b.min_measurement_k and b.max_k - 0.1 < row.hi <= b.max_k
    assert 'physical bounds' in parameters.value_problem(row, 5000.0)
    assert parameters.value_problem(row, 290.0) is None
    assert 'physical bounds' in parameters.value_problem(row, 1.0)
    with pytest.raises(ValueError, match='non-physical'):
        ThermalEstimator(sc, hf, initial_temperature_k=5000.0, orbit_loads=zero_orbit(sc))


def test_a_huge_parameter_value_is_not_echoed_back():
    row = parameters.rows_by_name(parameters.phase1_rows())['default_model']
    problem = parameters.value_problem(row, 'x' * 10_000)
    assert len(problem) < 200 and '10002 characters' in problem
    rate = parameters.rows_by_name(parameters.phase1_rows())['publish_rate_hz']
    assert 'finite' in parameters.value_problem(rate, 10 ** 400)


# ---------------------------------------------------------------------------- frames

@pytest.mark.parametrize('frame', ['main_1/4_4', 'main_1/\uff14\uff14', 'main_1/+4', 'main_1/-0',
                                   ' main_1/44', 'main_1/44 ', 'main_1/044', 'main_1/4 4',
                                   'main_1/\u0664\u0664', 'main_1//4', 'x' * 10_000 + '/1'])
def test_loose_frame_ids_are_refused_and_counted(sc, persistence, frame):
    est = estimator(sc, persistence)
    with pytest.raises(ValueError, match='frame_id') as info:
        est.parse_frame_id(frame)
    assert len(str(info.value)) < 300
    assert est.counters.rejected_frames == est.counters.rejected_measurements == 1
    assert est.parse_frame_id('main_1/44') == surface(est, 'main_1').start + 44
    assert est.parse_frame_id('main_1/0') == surface(est, 'main_1').start


# ---------------------------------------------------------------------------- covariance

def test_joseph_updates_keep_every_block_symmetric_positive_semidefinite(sc, persistence):
    est = estimator(sc, persistence, innovation_gate_sigma=0.0)
    rng = np.random.default_rng(3)
    sl = surface(est, 'main_2')
    for i in range(400):
        k = sl.start + int(rng.integers(0, 100))
        est.correct(k, 290.0 + rng.normal(0, 2.0), variance_k2=float(rng.choice([1e-4, 0.25, 9])))
        if i % 50 == 0:
            est.propagate_to(0.1 * i)
    for block in est.cov.blocks:
        np.testing.assert_allclose(block, block.T, atol=0)
        eig = np.linalg.eigvalsh(block)
        assert eig.min() >= -1e-9 * max(eig.max(), 1.0)
    assert np.all(est.P >= EstimatorConfig().min_variance_k2)


def test_the_variance_cap_keeps_the_correlation():
    pos = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]])
    cov = SurfaceCovariance(pos, [slice(0, 3)], 1.0, 0.15, max_variance_k2=10.0)
    d = np.diag(cov.blocks[0])
    corr = cov.blocks[0] / np.sqrt(np.outer(d, d))
    cov.grow(1e6, 0.15)
    assert np.allclose(np.diag(cov.blocks[0]), 10.0)
    d = np.diag(cov.blocks[0])
    np.testing.assert_allclose(cov.blocks[0] / np.sqrt(np.outer(d, d)), corr, atol=1e-6)


# ---------------------------------------------------------------------------- properties

SENSORS = ('main_1/44', 'main_1/45', 'main_2/0', 'optical_bench/55', 'solar_array_1/12',
           'gimbal_1/5', 'protrusion/3', 'main_5/99')
OUTLIERS = st.one_of(st.sampled_from([1e6 + C, -1e6 + C, math.nan, math.inf, -math.inf]),
                     st.floats(-400.0, 500.0).map(lambda c: c + C),
                     st.floats(allow_nan=True, allow_infinity=True, width=32))
READING = st.tuples(st.integers(0, len(SENSORS) - 1), st.floats(-1.0, 1.0), st.booleans(),
                    OUTLIERS)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(readings=st.lists(READING, min_size=1, max_size=120), gate=st.sampled_from([0.0, 5.0]),
       variance=st.sampled_from([0.0, 1e-6, 0.25, 1e6]))
def test_random_reading_sequences_never_leave_the_physical_bounds(sc, hf, readings, gate,
                                                                  variance):
    est = estimator(sc, hf, innovation_gate_sigma=gate)
    nodes = [est.parse_frame_id(f) for f in SENSORS]
    est.propagate_to(0.0)
    for i, (s, noise, outlier, value) in enumerate(readings):
        if i % 10 == 0:
            est.propagate_to(0.01 * i)
        try:
            est.correct(nodes[s], value if outlier else 290.0 + noise, variance_k2=variance)
        except ValueError:
            pass
        assert in_bounds(est)
    assert est.counters.errors == 0


def run_readings(est, nodes, readings, t0=0.0, rate_hz=10.0):
    t = t0
    for s, value in readings:
        t += 1.0 / rate_hz
        est.propagate_to(t)
        try:
            est.correct(nodes[s], value)
        except ValueError:
            pass
    return t


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(truth=st.lists(st.floats(250.0, 330.0), min_size=len(SENSORS), max_size=len(SENSORS)),
       seed=st.integers(0, 2 ** 32 - 1),
       outliers=st.lists(st.tuples(st.integers(0, 999), OUTLIERS), min_size=1, max_size=150))
def test_after_1000_readings_with_outliers_the_estimate_recovers(sc, persistence, truth,
                                                                 seed, outliers):
    """
    Acceptance of issue 15: after 1,000 readings with outliers the estimate recovers.

    1,000 readings of 8 sensors at 10 Hz, some replaced by outliers (+-1e6 C, NaN, inf,
    anything finite); then every sensor reads clean values for ``reacquire_count + 1``
    readings (the stated recovery time: 6 readings of each sensor, 4.8 s at 10 Hz over 8
    sensors) and the estimate is within 1 K of the outlier-free run's, and within the
    physical bounds all along.
    """
    noise = np.random.default_rng(seed).uniform(-1.0, 1.0, 1000)       # sensor noise, K
    clean = [(i % len(SENSORS), truth[i % len(SENSORS)] + noise[i]) for i in range(1000)]
    dirty = list(clean)
    for i, value in outliers:
        dirty[i] = (dirty[i][0], value)
    est_clean, est_dirty = estimator(sc, persistence), estimator(sc, persistence)
    nodes = [est_clean.parse_frame_id(f) for f in SENSORS]
    t = run_readings(est_clean, nodes, clean)
    run_readings(est_dirty, nodes, dirty)
    assert in_bounds(est_dirty)
    rounds = EstimatorConfig().reacquire_count + 1
    tail = [(i % len(SENSORS), truth[i % len(SENSORS)] + noise[i])
            for i in range(rounds * len(SENSORS))]
    run_readings(est_clean, nodes, tail, t0=t)
    run_readings(est_dirty, nodes, tail, t0=t)
    assert np.abs(est_dirty.T - est_clean.T).max() <= 1.0
    assert in_bounds(est_dirty)
