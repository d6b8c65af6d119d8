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

"""The node's pure core without ROS: estimator, request handling, limits, parameter table."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thermal_piml_ros.estimation.deadline import DeadlineMonitor
from thermal_piml_ros.estimation.estimator import EstimatorConfig, ThermalEstimator
from thermal_piml_ros.estimation.limits import (check_limits, ERROR, limit_level, OK,
                                                SurfaceLimits, WARN)
from thermal_piml_ros.estimation.model_set import ModelSet
from thermal_piml_ros.estimation.prediction_service import run_prediction
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.node import parameters
from thermal_piml_ros.physics.embedded_model import PhysicsSolver


@pytest.fixture(scope='module')
def physics(sc):
    # No inter-surface radiation: fast, and independent of the ray tracer's cache.
    return PhysicsSolver(sc, view_factors=(np.zeros((sc.n_dense, sc.n_dense)),
                                           np.ones(sc.n_dense)))


@pytest.fixture(scope='module')
def hf(physics):
    return create_model('hf', physics)


class FakeOrbit:
    """orbit_loads stand-in: loads = angle / 100 W on every node; records the calls."""

    def __init__(self, n):
        self.n = n
        self.calls = []

    def __call__(self, beta, angle):
        self.calls.append((beta, angle))
        return np.full(self.n, angle / 100.0), angle > 180.0


# ---------------------------------------------------------------------------- limits

def test_limit_levels_at_the_boundaries():
    lim = SurfaceLimits(200.0, 300.0, 10.0)
    assert limit_level(250, 250, lim)[0] == OK
    assert limit_level(250, 290, lim)[0] == OK
    assert limit_level(250, 290.01, lim)[0] == WARN
    assert limit_level(250, 300.0, lim)[0] == WARN
    assert limit_level(250, 300.01, lim)[0] == ERROR
    assert limit_level(209.99, 250, lim)[0] == WARN
    assert limit_level(199.99, 250, lim)[0] == ERROR
    assert limit_level(math.nan, 250, lim)[0] == ERROR
    assert limit_level(250, 300.0, SurfaceLimits(200.0, 300.0, 0.0))[0] == OK


def test_check_limits_reports_each_limited_surface_out_of_range():
    lim = {'a': SurfaceLimits(200, 300, 5), 'b': SurfaceLimits(200, 300, 5)}
    out = check_limits(['a', 'b', 'c'], [250, 250, 0], [299, 310, 1e9], [260, 260, 0], lim)
    assert [(c.surface, c.level) for c in out] == [('a', WARN), ('b', ERROR)]


@pytest.mark.parametrize('args, word', [((300, 200, 1), 'max_k'), ((200, 300, -1), 'warn'),
                                        ((200, 300, 60), 'half'), ((-1, 300, 1), 'min_k'),
                                        ((200, math.inf, 1), 'finite')])
def test_inconsistent_surface_limits_name_the_problem(args, word):
    assert word in SurfaceLimits(*args).problem()


# ---------------------------------------------------------------------------- propagation

def test_propagation_in_ticks_equals_one_long_prediction(sc, hf):
    est = ThermalEstimator(sc, hf, initial_temperature_k=300.0, orbit_loads=FakeOrbit(sc.n_dense))
    Q = np.linspace(0.0, 2.0, sc.n_dense)
    est.set_loads(Q, 0.0)
    est.propagate_to(0.0)
    for k in range(1, 21):
        est.propagate_to(0.1 * k)
    ref = hf.predict(np.full(sc.n_dense, 300.0), Q, 2.0).temperatures_K
    np.testing.assert_allclose(est.T, ref, rtol=0, atol=1e-9)
    assert est.counters.steps == 20 and est.loads_source == 'loads'
    assert est.T.mean() < 300.0                          # radiates to space


def test_propagation_carries_the_remainder(sc, hf):
    est = ThermalEstimator(sc, hf, orbit_loads=FakeOrbit(sc.n_dense))
    est.propagate_to(5.0)
    steps = sum(est.propagate_to(5.0 + 0.03 * k) for k in range(1, 11))
    assert steps == 3                                    # 0.3 s of 0.1 s steps


def test_clock_going_back_or_jumping_reanchors(sc, hf):
    est = ThermalEstimator(sc, hf, EstimatorConfig(max_gap_s=100.0),
                           orbit_loads=FakeOrbit(sc.n_dense))
    est.propagate_to(50.0)
    T = est.T.copy()
    assert est.propagate_to(10.0) == 0 and est.counters.clock_resets == 1
    P = est.P.copy()
    assert est.propagate_to(1000.0) == 0 and est.counters.gap_skips == 1
    np.testing.assert_array_equal(est.T, T)
    assert np.all(est.P > P)                             # but less certain
    assert est.propagate_to(1000.5) == 5


def test_orbit_loads_follow_the_orbit_angle(sc, hf):
    fake = FakeOrbit(sc.n_dense)
    est = ThermalEstimator(sc, hf, EstimatorConfig(input_timeout_s=5.0), orbit_loads=fake)
    est.propagate_to(0.0)
    est.set_orbit(20.0, 10.0, 0.0)
    t = est.period_s / 36.0                              # 10 degrees later
    est.propagate_to(t)
    beta, angle = fake.calls[-1]
    assert beta == 20.0 and angle == pytest.approx(20.0, abs=1e-6)
    assert est.loads_source == 'orbit'
    # Fresh loads win over the orbit state; stale ones give way to it again.
    est.set_loads(np.full(sc.n_dense, 7.0), t)
    est.propagate_to(t + 1.0)
    assert est.loads_source == 'loads'
    est.propagate_to(t + 10.0)
    assert est.loads_source == 'orbit' and est.Q[0] != 7.0
    with pytest.raises(ValueError, match='beta_deg'):
        est.set_orbit(95.0, 0.0, t)


def test_bad_loads_are_refused(sc, hf):
    est = ThermalEstimator(sc, hf, orbit_loads=FakeOrbit(sc.n_dense))
    with pytest.raises(ValueError, match='expected 830'):
        est.set_loads(np.zeros(3), 0.0)
    with pytest.raises(ValueError, match='non-finite'):
        est.set_loads(np.full(sc.n_dense, np.nan), 0.0)


# ---------------------------------------------------------------------------- correction

def test_kalman_correction_spreads_within_the_surface_only(sc, hf):
    cfg = EstimatorConfig(initial_variance_k2=25.0, measurement_variance_k2=0.25,
                          correlation_length_m=0.15)
    est = ThermalEstimator(sc, hf, cfg, initial_temperature_k=290.0,
                           orbit_loads=FakeOrbit(sc.n_dense))
    names = sc.surface_names
    sl = sc.dense_slices()[names.index('main_1')]
    k = est.parse_frame_id('main_1/44')
    assert k == sl.start + 44
    y = est.correct(k, 300.0)
    assert y == pytest.approx(10.0)
    assert est.T[k] - 290.0 == pytest.approx(10.0 * 25.0 / 25.25)
    moved = est.T[sl] - 290.0
    assert np.all(moved >= 0) and np.all(moved <= moved[44] + 1e-12)
    far = np.argmax(np.linalg.norm(est.positions[sl] - est.positions[k], axis=1))
    assert moved[far] < moved[44] / 2                    # decays with distance
    others = np.ones(sc.n_dense, bool)
    others[sl] = False
    assert np.all(est.T[others] == 290.0)                # no other surface moves
    assert est.P[k] == pytest.approx(25.0 * 0.25 / 25.25)
    # Repeated measurements converge on the measured value.
    for _ in range(20):
        est.correct(k, 300.0, variance_k2=0.25)
    assert est.T[k] == pytest.approx(300.0, abs=0.05)


def test_message_variance_weights_the_update_and_the_gate_rejects_outliers(sc, hf):
    est = ThermalEstimator(sc, hf, EstimatorConfig(innovation_gate_sigma=3.0),
                           orbit_loads=FakeOrbit(sc.n_dense))
    k = est.parse_frame_id('gimbal_2/0')
    est.correct(k, 291.0, variance_k2=25.0)              # R = P: half-way
    assert est.T[k] == pytest.approx(290.5)
    with pytest.raises(ValueError, match='gate'):
        est.correct(k, 500.0)
    assert est.counters.rejected_measurements == 1
    with pytest.raises(ValueError, match='valid temperature'):
        est.correct(k, -3.0)


@pytest.mark.parametrize('frame', ['main_1', 'nope/1', 'main_1/100', 'main_1/x', '/3',
                                   'gimbal_1/10'])
def test_bad_sensor_frame_ids_are_refused(sc, hf, frame):
    est = ThermalEstimator(sc, hf, orbit_loads=FakeOrbit(sc.n_dense))
    with pytest.raises(ValueError, match='frame_id'):
        est.parse_frame_id(frame)


def test_deadline_monitor_counts_overruns_and_late_ticks():
    d = DeadlineMonitor(0.1)
    d.record(0.0, 0.01)
    d.record(0.1, 0.2)        # overran its period
    d.record(0.5, 0.01)       # came late (more than 2 periods)
    assert (d.overruns, d.late, d.misses, d.ticks) == (1, 1, 2, 3)


# ---------------------------------------------------------------------------- requests

@pytest.fixture(scope='module')
def models(physics):
    def factory(name, physics, checkpoint=None):
        if name in ('piml-a', 'piml-as', 'ann'):
            raise OSError(f'cannot read {checkpoint}')
        return create_model(name, physics)
    return ModelSet(physics, {'piml-a': 'x.pt'}, fallback='lf', factory=factory)


def test_model_set_falls_back_with_reason(models):
    assert set(models.fallback_reasons) == {'piml-a', 'piml-as', 'ann'}
    assert 'x.pt' in models.fallback_reasons['piml-a']
    model, note = models.get('piml-a')
    assert model is models.models['lf'] and 'fallback model lf' in note
    assert models.in_use('piml-a') == 'lf' and models.in_use('hf') == 'hf'
    with pytest.raises(ValueError, match='unknown model'):
        models.get('magic')
    with pytest.raises(ValueError, match='fallback'):
        ModelSet(models.physics, fallback='piml-a')


def request(models, sc, **kw):
    fake = kw.pop('fake', FakeOrbit(sc.n_dense))
    base = {'model': 'hf', 'horizon_s': 10.0, 'initial_temperatures_k': np.full(sc.n_dense, 290.0),
            'loads_w': np.zeros(sc.n_dense), 'beta_deg': 0.0, 'orbit_angle_deg': 0.0,
            'default_model': 'lf', 'default_horizon_s': 50.0,
            'current_estimate': lambda: np.full(sc.n_dense, 250.0), 'orbit_loads': fake}
    base.update(kw)
    return run_prediction(models, **base)


def test_run_prediction_fills_empty_fields_with_defaults(models, sc):
    r = request(models, sc, model='', horizon_s=0.0)
    ref = request(models, sc, model='lf', horizon_s=50.0)
    assert r.model == 'lf' and r.message == 'ok'
    np.testing.assert_array_equal(r.temperatures_k, ref.temperatures_k)
    est = request(models, sc, model='persistence', initial_temperatures_k=[])
    assert np.all(est.temperatures_k == 250.0)
    fake = FakeOrbit(sc.n_dense)
    request(models, sc, loads_w=[], beta_deg=10.0, orbit_angle_deg=370.0, fake=fake)
    assert fake.calls == [(10.0, 10.0)]
    fb = request(models, sc, model='piml-a')
    assert fb.model == 'lf' and 'x.pt' in fb.message
    assert len(fb.surface_min_k) == 11 and fb.nodalization == (3,) * 11


@pytest.mark.parametrize('kw, word', [
    ({'model': 'magic'}, 'unknown model'),
    ({'horizon_s': -1.0}, 'horizon_s'),
    ({'horizon_s': math.nan}, 'horizon_s'),
    ({'horizon_s': 1e12}, 'horizon_s'),
    ({'initial_temperatures_k': [290.0] * 3}, 'initial_temperatures_k: expected 830'),
    ({'initial_temperatures_k': [math.nan] * 830}, 'non-finite'),
    ({'initial_temperatures_k': [-5.0] * 830}, 'negative kelvin'),
    ({'loads_w': [math.inf] * 830}, 'loads_w: non-finite'),
    ({'loads_w': [], 'beta_deg': 91.0}, 'beta_deg'),
    ({'loads_w': [], 'orbit_angle_deg': math.nan}, 'orbit_angle_deg'),
])
def test_run_prediction_refuses_bad_input(models, sc, kw, word):
    with pytest.raises(ValueError, match=word):
        request(models, sc, **kw)


# ---------------------------------------------------------------------------- parameters

def test_parameter_table_expands_per_material_and_surface_and_checks_values(sc):
    values = {p.name: p.default for p in parameters.phase1_rows()}
    rows = parameters.expanded_rows(sc, values)
    names = [p.name for p in rows]
    assert len(rows) == 6 * len(sc.materials) + 3 * len(sc.surfaces) + 4 + 1
    assert 'materials.gimbal.conductivity' in names and 'limits.gimbal_1.max_k' in names
    by = {p.name: p for p in rows}
    assert by['materials.main.emissivity'].default == 0.82
    assert by['limits.main_1.min_k'].default == values['default_limits.min_k']
    assert by['node_limits.max'].hi == sc.node_limits.dense
    p = parameters.rows_by_name(parameters.phase1_rows())
    assert parameters.value_problem(p['publish_rate_hz'], 0.0)
    assert parameters.value_problem(p['publish_rate_hz'], 10.0) is None
    assert parameters.value_problem(p['default_model'], 'magic')
    assert parameters.value_problem(p['default_horizon_s'], 0.0)        # open lower bound
    assert parameters.value_problem(by['node_limits.min'], 2.5)         # integer
    assert parameters.value_problem(by['materials.main.density'], 0.0)
    cross = parameters.cross_problems({'node_limits.min': 6, 'node_limits.max': 4,
                                       'limits.a.min_k': 300.0, 'limits.a.max_k': 200.0,
                                       'limits.a.warn_margin_k': 1.0}, ['a'])
    assert [n for n, _ in cross] == ['node_limits.min', 'limits.a']
    with pytest.raises(parameters.ParameterError, match="'publish_rate_hz'"):
        parameters.check_values(parameters.phase1_rows(), {**values, 'publish_rate_hz': -1.0})


def test_spacecraft_overrides_give_a_new_spacecraft_only_when_values_change(sc):
    values = {f'materials.{m}.{k}': getattr(mat, k) for m, mat in sc.materials.items()
              for k in ('emissivity', 'absorptivity', 'specific_heat', 'conductivity',
                        'density', 'thickness')}
    assert parameters.apply_spacecraft_overrides(sc, values) is sc      # unchanged: same object
    out = parameters.apply_spacecraft_overrides(sc, {**values, 'materials.main.emissivity': 0.5,
                                                     'node_limits.max': 6})
    assert out.materials['main'].emissivity == 0.5 and out.node_limits.max == 6
    assert out.materials['gimbal'] == sc.materials['gimbal']
    assert out.sha256 != sc.sha256                     # caches keyed by it are not reused
    assert sc.materials['main'].emissivity == 0.82
