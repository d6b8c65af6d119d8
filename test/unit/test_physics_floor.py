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
The physics floor of the PIML models (models/novelty.py, models/piml.py).

The novelty score is fitted here on a self-made training split (smooth orbit-like states
and loads on the default spacecraft, no ray tracing); the networks are the shipped
checkpoints of the source tree (models/).
"""
import logging

from helpers import floor_segment_reference, no_radiation_physics, orbit_samples, REPO_ROOT
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from thermal_piml_ros.estimation.forecast import forecast, piece_loads
from thermal_piml_ros.estimation.model_set import ModelSet
from thermal_piml_ros.estimation.prediction_service import run_prediction
from thermal_piml_ros.models import checkpoints
from thermal_piml_ros.models.novelty import NoveltyScore, SHIFT_FULL_QUANTILE
from thermal_piml_ros.models.piml import floor_nodalization
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.node.diagnostics import health_status, HealthInfo
from thermal_piml_ros.physics.fine_structure import fine_part

MODELS = REPO_ROOT / 'models'


@pytest.fixture(scope='module')
def physics():
    return no_radiation_physics()


@pytest.fixture(scope='module')
def train(physics):
    return orbit_samples(physics.sc, np.arange(0.0, 61.0, 6.0), np.arange(0.0, 360.0, 15.0))


@pytest.fixture(scope='module')
def novelty(physics, train):
    return NoveltyScore.fit(physics.sc, *train)


@pytest.fixture(scope='module')
def models(physics, novelty):
    """PIML-A / PIML-AS with the floor and the same networks without it."""
    out = {}
    for name, fname in (('piml-a', 'piml_a.pt'), ('piml-as', 'piml_as.pt')):
        bare = create_model(name, physics, checkpoint=MODELS / fname)
        floored = create_model(name, physics, checkpoint=MODELS / fname)
        bare.novelty, floored.novelty = None, novelty
        out[name] = (bare, floored)
    return out


def hot_start(sc, train):
    return np.full(sc.n_dense, 340.0), train[1][0]


def test_score_is_zero_on_training_samples_and_large_on_a_hot_uniform_start(physics, train,
                                                                            novelty):
    assert np.max(novelty.score(*train)) < 1e-6 * novelty.threshold
    T0, Q = hot_start(physics.sc, train)
    assert novelty.score(T0, Q)[0] > 10 * novelty.threshold > 0
    # a state between two training orbits scores below the threshold
    between = orbit_samples(physics.sc, [21.0], [37.5])
    assert 0 < novelty.score(*between)[0] < novelty.threshold


def test_thresholds_are_the_leave_one_out_nearest_neighbour_distances(physics, train, novelty):
    z = novelty.reference
    d = np.sqrt(((z[:, None, :] - z[None, :, :]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    loo = d.min(axis=1)
    assert novelty.threshold == pytest.approx(loo.max(), rel=1e-9)
    assert novelty.shift_full == pytest.approx(np.quantile(loo, SHIFT_FULL_QUANTILE), rel=1e-9)


@pytest.mark.parametrize('name', ['piml-a', 'piml-as'])
def test_above_the_threshold_the_prediction_is_the_floor_solve_and_says_so(
        physics, train, models, name):
    bare, floored = models[name]
    sc = physics.sc
    T0, Q = hot_start(sc, train)
    lf = floor_nodalization(sc, floored.cfg, 'lf')
    assert lf == create_model('lf', physics).nodalization
    pred = floored.predict(T0, Q, 50.0)
    net = physics.network(lf, 'fixed')
    want = floor_segment_reference(physics, net, *floored.floor_start(net, T0), Q, [500])[0][-1]
    assert pred.nodalization == lf
    np.testing.assert_allclose(pred.temperatures_K, want, rtol=1e-9, atol=1e-9)  # a floor segment
    assert pred.floor_note == floored.floor_note(T0, Q) != ''
    assert not np.array_equal(bare.predict(T0, Q, 50.0).temperatures_K, want)

    def factory(n, phys, checkpoint=None):
        if n == name:
            return floored
        if n in checkpoints.DEFAULT_FILES:
            return create_model(n, phys, checkpoint=MODELS / checkpoints.DEFAULT_FILES[n])
        return create_model(n, phys)
    ms = ModelSet(physics, factory=factory, warm_up=False)
    res = run_prediction(ms, model=name, horizon_s=50.0, initial_temperatures_k=T0,
                         loads_w=Q, beta_deg=0.0, orbit_angle_deg=0.0, default_model=name,
                         default_horizon_s=50.0, current_estimate=None, orbit_loads=None)
    assert res.nodalization == lf and np.array_equal(res.temperatures_k, pred.temperatures_K)
    assert res.message.startswith(f'{name}: input outside training data (novelty ')
    assert 'physics floor (lf nodalization, no shift)' in res.message
    assert '\n' not in res.message
    assert ms.floor_snapshot() == {name: 1} and ms.floor_counts_of_served()[name] == 1
    inside = run_prediction(ms, model=name, horizon_s=50.0, initial_temperatures_k=train[0][3],
                            loads_w=train[1][3], beta_deg=0.0, orbit_angle_deg=0.0,
                            default_model=name, default_horizon_s=50.0,
                            current_estimate=None, orbit_loads=None)
    assert inside.message == 'ok' and ms.floor_snapshot() == {name: 1}


@pytest.mark.parametrize('name', ['piml-a', 'piml-as'])
def test_inside_the_data_the_prediction_is_unchanged_bit_for_bit(physics, train, models,
                                                                 name):
    bare, floored = models[name]
    T0, Q = train[0][5:9], train[1][5:9]
    assert np.all(floored.novelty.score(T0, Q) <= floored.novelty.shift_full)
    a, nod_a = bare.predict_batch(T0, Q, 50.0)
    b, nod_b = floored.predict_batch(T0, Q, 50.0)
    assert np.array_equal(a, b) and nod_a == nod_b
    one, one_bare = floored.predict(T0[0], Q[0], 50.0), bare.predict(T0[0], Q[0], 50.0)
    assert np.array_equal(one.temperatures_K, one_bare.temperatures_K)
    assert one.nodalization == one_bare.nodalization and one.floor_note == ''
    assert floored.floor_note(T0[0], Q[0]) == ''


def test_a_batch_floors_only_its_rows_outside_the_data(physics, train, models):
    bare, floored = models['piml-as']
    T0h, Qh = hot_start(physics.sc, train)
    T0 = np.stack([train[0][2], T0h])
    Q = np.stack([train[1][2], Qh])
    nod, shift = floored.choose(T0, Q)
    nod0, shift0 = bare.choose(T0, Q)
    assert tuple(nod[1]) == floored.floor_nodalization and np.all(shift[1] == 0.0)
    assert np.array_equal(nod[0], nod0[0]) and np.array_equal(shift[0], shift0[0])
    out, nods = floored.predict_batch(T0, Q, 50.0)
    np.testing.assert_allclose(out[0], bare.predict_batch(T0[:1], Q[:1], 50.0)[0][0],
                               rtol=0, atol=1e-9)   # the batch solver: single solves to 1e-9
    assert np.array_equal(out[1], floored.predict(T0h, Qh, 50.0).temperatures_K)
    assert nods[1] == floored.floor_nodalization


def test_a_forecast_floors_per_segment_and_names_the_nodalization_used(
        physics, train, models):
    _, floored = models['piml-a']
    T0, Q = hot_start(physics.sc, train)

    def loads(beta, angle):
        return Q, False
    res = forecast(floored, initial_temperatures_k=T0, beta_deg=0.0, orbit_angle_deg=0.0,
                   horizon_s=150.0, output_interval_s=50.0, orbit_loads=loads, limits={})
    assert res.message.startswith('piml-a: input outside training data in ')
    assert 'physics floor (lf nodalization, no shift) there' in res.message
    assert res.nodalizations[0] == list(floored.floor_nodalization)


def test_a_forecast_on_the_floor_throughout_chains_floor_segments_from_the_start(
        physics, train, models):
    """
    Carry the floor's coarse state and fine part from one floor segment to the next.

    No re-down-sampling between segments: the forecast equals the floor segments of the
    numpy reference chained from the start (a rough one, which re-down-sampling the
    up-sampled state at a segment start would move), and differs from LF's.
    """
    _, floored = models['piml-a']
    sc = physics.sc
    nod = floored.floor_nodalization
    Q = hot_start(sc, train)[1]
    T0 = np.random.default_rng(0).uniform(300.0, 380.0, sc.n_dense)

    def loads(beta, angle):       # the loads change every segment, as along an orbit
        return Q * (1.0 + 0.3 * np.sin(np.radians(angle))), False
    # beta 90: no eclipse edge, so the pieces are the 50 s segments
    args = {'initial_temperatures_k': T0, 'beta_deg': 90.0, 'orbit_angle_deg': 0.0,
            'horizon_s': 2000.0, 'output_interval_s': 50.0, 'orbit_loads': loads,
            'limits': {}, 'want_dense': True}
    res = forecast(floored, **args)
    lf = forecast(create_model('lf', physics), **args)
    assert len(res.nodalizations) == 40
    assert all(n == list(nod) for n in res.nodalizations)
    assert res.times_s[0] == 0.0 and np.array_equal(res.temperatures_k[0], T0)
    Q_seg = piece_loads(sc, res.times_s, beta_deg=90.0, angle0_deg=0.0, schedule=(),
                        orbit_loads=loads)
    net = physics.network(nod, 'fixed')
    state = floored.floor_start(net, T0)
    for k in range(1, len(res.times_s)):          # one 50 s segment per output
        dense, *state = floor_segment_reference(physics, net, *state, Q_seg[k - 1], [500])
        np.testing.assert_allclose(res.temperatures_k[k], dense[-1], rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(res.temperatures_k[1:] - lf.temperatures_k[1:])) > 1.0


def test_a_floor_prediction_is_one_floor_segment_and_never_piles_up_fine_structure(
        physics, train, models):
    _, floored = models['piml-a']
    sc = physics.sc
    nod = floored.floor_nodalization
    Q = hot_start(sc, train)[1]
    T0 = 320.0 + 15.0 * np.sin(np.arange(sc.n_dense) * 0.7)    # rough: outside the data
    assert floored.floor_note(T0, Q) != ''
    net = physics.network(nod, 'fixed')
    for h in (0.0, 50.0):
        want, _, F_end, _ = floor_segment_reference(physics, net, *floored.floor_start(net, T0),
                                                    Q, [int(round(h / sc.solver.dt))])
        np.testing.assert_allclose(floored.predict(T0, Q, h).temperatures_K, want[-1],
                                   rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(floored.predict(T0, Q, 0.0).temperatures_K, T0, rtol=0,
                               atol=1e-9)                   # no jump at the start
    # chained predictions: the fine part of each output is the segment's own; the
    # up-sampling of the coarse solve adds none
    T1 = floored.predict(T0, Q, 50.0).temperatures_K
    np.testing.assert_allclose(fine_part(sc, nod, T1), F_end, rtol=0, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(0.0, 100.0), min_size=2, max_size=20))
def test_the_shift_factor_is_one_inside_zero_beyond_and_monotone(novelty, scores):
    s = np.sort(np.concatenate([scores, [novelty.shift_full, novelty.threshold]]))
    f = novelty.shift_factor(s)
    assert np.all((f >= 0) & (f <= 1))
    assert np.all(np.diff(f) <= 0)
    assert np.all(f[s <= novelty.shift_full] == 1.0)
    assert np.all(f[s >= novelty.threshold] == 0.0)


@settings(max_examples=15, deadline=None)
@given(st.randoms(use_true_random=False), st.floats(-60.0, 60.0), st.floats(0.0, 2.0))
def test_the_score_is_finite_non_negative_and_independent_of_the_fit_order(
        physics, train, novelty, rng, offset_k, load_scale):
    order = list(range(len(train[0])))
    rng.shuffle(order)
    other = NoveltyScore.fit(physics.sc, train[0][order], train[1][order])
    T0 = train[0][::7] + offset_k
    Q = train[1][::7] * load_scale
    a, b = novelty.score(T0, Q), other.score(T0, Q)
    assert np.all(np.isfinite(a)) and np.all(a >= 0)
    np.testing.assert_allclose(b, a, rtol=1e-7, atol=1e-9)
    assert other.threshold == pytest.approx(novelty.threshold, rel=1e-9)


def test_a_checkpoint_without_novelty_loads_and_has_no_floor(
        physics, tmp_path, caplog, train, novelty):
    ckpt = checkpoints.read_checkpoint(MODELS / 'piml_a.pt')
    assert 'novelty' in ckpt                       # the shipped ones carry it
    old = tmp_path / 'old.pt'
    checkpoints.save_checkpoint(old, {k: v for k, v in ckpt.items() if k != 'novelty'})
    with caplog.at_level(logging.WARNING, logger='thermal_piml_ros.models.checkpoints'):
        a = create_model('piml-a', physics, checkpoint=old)
        create_model('piml-a', physics, checkpoint=old)
    assert a.novelty is None
    assert sum('no novelty score' in r.getMessage() for r in caplog.records) == 1
    T0, Q = hot_start(physics.sc, train)
    assert a.floor_note(T0, Q) == ''
    # added without retraining: stored, and read back to the same score
    checkpoints.add_novelty(old, physics.sc, novelty)
    b = create_model('piml-a', physics, checkpoint=old)
    assert b.novelty.threshold == novelty.threshold
    assert np.array_equal(b.novelty.score(T0, Q), novelty.score(T0, Q))


def test_bad_novelty_data_is_refused_in_one_line(physics, novelty):
    d = novelty.to_dict()
    with pytest.raises(ValueError, match='shapes do not fit'):
        NoveltyScore.from_dict(dict(d, mean=d['mean'][:-1]), physics.sc)
    with pytest.raises(ValueError, match='thresholds'):
        NoveltyScore.from_dict(dict(d, shift_full=d['threshold'] + 1.0), physics.sc)
    with pytest.raises(checkpoints.CheckpointError, match='novelty score'):
        checkpoints.checkpoint_novelty({'novelty': dict(d, version=0)}, 'x.pt', physics.sc)


def test_diagnostics_count_the_floor(physics):
    h = HealthInfo(default_model='piml-a', default_model_in_use='piml-a',
                   estimator_model='lf', estimator_model_in_use='lf', fallback_model='lf',
                   physics_floor={'piml-a': 3, 'piml-as': 0}, input_age_s=0.0)
    values = dict(health_status(h, 'n', 'hw').values)
    assert values['physics_floor.piml-a'] == '3' and values['physics_floor.piml-as'] == '0'
