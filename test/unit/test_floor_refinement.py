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
The physics floor's refinement (models/floor_refinement.py, models/piml.py).

The misplaced load against hand values and its invariants, the rule on orbit-like and
concentrated loads, its storage, and PIML-A's floor with a local load on the optical bench
(no radiation between nodes here: the conduction and the load placement are what is
compared).
"""
from helpers import floor_segment_reference, no_radiation_physics, orbit_samples, REPO_ROOT
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from thermal_piml_ros.models import checkpoints
from thermal_piml_ros.models.floor_refinement import (FloorRefinement, misplaced_load,
                                                      REFINE_FACTOR, REFINE_MARGIN_W)
from thermal_piml_ros.models.novelty import NoveltyScore
from thermal_piml_ros.models.piml import floor_nodalization
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import batch_surface_stats
from thermal_piml_ros.physics.fine_structure import fine_structure

MODELS = REPO_ROOT / 'models'
PATCH = np.array([11, 12, 21, 22])        # a 2 x 2 block of a 10 x 10 surface


@pytest.fixture(scope='module')
def physics():
    return no_radiation_physics()


@pytest.fixture(scope='module')
def sc(physics):
    return physics.sc


@pytest.fixture(scope='module')
def lf(sc):
    return floor_nodalization(sc, None, 'lf')


@pytest.fixture(scope='module')
def train(sc):
    return orbit_samples(sc, np.arange(0.0, 61.0, 6.0), np.arange(0.0, 360.0, 15.0))


@pytest.fixture(scope='module')
def refinement(sc, lf, train):
    return FloorRefinement.fit(sc, lf, train[1])


def bench_patch(sc, watts):
    Q = np.zeros(sc.n_dense)
    Q[sc.dense_offsets[sc.surface_index('optical_bench')] + PATCH] = watts / len(PATCH)
    return Q


def test_misplaced_load_of_one_node_inside_a_cell_is_worked_out_by_hand(sc, lf):
    """P on dense node (0, 0), inside LF cell (0, 0) of 10/3 x 10/3 nodes: P (1 - 0.09)."""
    s = sc.surface_index('main_1')
    Q = np.zeros(sc.n_dense)
    Q[sc.dense_offsets[s]] = 7.0
    m = misplaced_load(sc, lf, Q)[0]
    assert m[s] == pytest.approx(7.0 * (1.0 - 1.0 / (10.0 / 3.0) ** 2), rel=1e-12)
    assert np.all(np.delete(m, s) == 0.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 500.0), min_size=11, max_size=11),
       st.integers(0, 2 ** 31 - 1), st.floats(0.01, 100.0))
def test_misplaced_load_is_zero_for_even_cells_nonnegative_bounded_and_linear(
        physics, lf, levels, seed, scale):
    sc = physics.sc
    off = sc.dense_offsets
    even = np.repeat(levels, np.diff(off)) / np.repeat(np.diff(off), np.diff(off))
    assert np.max(misplaced_load(sc, lf, even)) < 1e-9 * (1.0 + max(levels))
    Q = np.random.default_rng(seed).uniform(0.0, 5.0, sc.n_dense)
    m = misplaced_load(sc, lf, Q)[0]
    total = np.add.reduceat(Q, off[:-1])
    assert np.all(m >= 0.0) and np.all(m <= total + 1e-12)
    np.testing.assert_allclose(misplaced_load(sc, lf, scale * Q)[0], scale * m, rtol=1e-9,
                               atol=1e-12)
    assert np.max(misplaced_load(sc, sc.dense_nodalization, Q)) < 1e-9   # identity at dense


def test_the_rule_refines_only_a_load_beyond_the_training_range(sc, lf, train, refinement):
    np.testing.assert_allclose(refinement.limit_w, REFINE_FACTOR * misplaced_load(
        sc, lf, train[1]).max(axis=0) + REFINE_MARGIN_W, rtol=1e-12)
    nod, refined = refinement.refine(train[1])
    assert not refined.any() and np.all(nod == np.asarray(lf))       # the training loads
    Q = train[1][:3] + bench_patch(sc, 30.0)
    nod, refined = refinement.refine(Q)
    bench = sc.surface_index('optical_bench')
    assert refined[:, bench].all() and not np.delete(refined, bench, axis=1).any()
    assert np.all(nod[:, bench] == sc.dense_nodalization[bench])
    assert np.all(np.delete(nod, bench, axis=1) == np.delete(np.asarray(lf), bench))
    # an instrument spread by area over the bench misplaces nothing
    spread = np.zeros(sc.n_dense)
    sl = sc.dense_slices()[bench]
    spread[sl] = 40.0 / (sl.stop - sl.start)
    assert not refinement.refine(train[1][:3] + spread)[1].any()


def test_refinement_storage_round_trips_and_bad_data_is_refused_in_one_line(sc, refinement):
    back = FloorRefinement.from_dict(refinement.to_dict(), sc)
    assert np.array_equal(back.limit_w, refinement.limit_w) and back.base == refinement.base
    bad = [None, {}, {**refinement.to_dict(), 'version': 99},
           {**refinement.to_dict(), 'train_max_w': [1.0, 2.0]},
           {**refinement.to_dict(), 'train_max_w': [float('nan')] * len(sc.surfaces)},
           {**refinement.to_dict(), 'factor': 0.5},
           {k: v for k, v in refinement.to_dict().items() if k != 'margin_w'}]
    for d in bad:
        with pytest.raises(ValueError) as err:
            FloorRefinement.from_dict(d, sc)
        assert '\n' not in str(err.value) and 'floor refinement' in str(err.value)


def test_the_shipped_checkpoints_carry_a_refinement_at_lf(sc, lf):
    for name in ('piml_a.pt', 'piml_as.pt', 'piml_a_td.pt', 'piml_as_python.pt'):
        ckpt = checkpoints.read_checkpoint(MODELS / name)
        ref = checkpoints.checkpoint_floor_refinement(ckpt, MODELS / name, sc)
        assert ref is not None and ref.base == lf and ref.n_fit > 0


@pytest.fixture(scope='module')
def piml_a(physics, train, refinement):
    model = create_model('piml-a', physics, checkpoint=MODELS / 'piml_a.pt')
    model.novelty = NoveltyScore.fit(physics.sc, *train)
    model.refinement = refinement
    return model


def test_a_local_load_on_the_floor_solves_the_bench_dense_and_says_so(
        physics, sc, lf, train, piml_a):
    """The refined floor: LF's counts elsewhere, the bench dense; its hot spot kept."""
    T0 = np.full(sc.n_dense, 300.0)
    Q = train[1][0] + bench_patch(sc, 30.0)
    bench = sc.surface_index('optical_bench')
    pred = piml_a.predict(T0, Q, 300.0)
    want = np.array(lf)
    want[bench] = sc.dense_nodalization[bench]
    assert pred.nodalization == tuple(int(n) for n in want)
    want = physics.solve(T0, Q, pred.nodalization, 300.0, layout='padded')  # LF's output form
    fine = fine_structure(physics, pred.nodalization, T0, Q)
    assert np.array_equal(pred.temperatures_K, want if fine is None else fine.add_to(want, 300.0))
    assert 'physics floor (lf nodalization, no shift; dense mesh on optical_bench: load ' \
        'beyond training)' in pred.floor_note
    assert piml_a.floor_note(T0, Q) == pred.floor_note
    hf = create_model('hf', physics).predict(T0, Q, 300.0).temperatures_K
    lf_pred = create_model('lf', physics).predict(T0, Q, 300.0).temperatures_K
    err = {k: np.abs(batch_surface_stats(sc, v[None])[0, 1, bench] -
                     batch_surface_stats(sc, hf[None])[0, 1, bench])
           for k, v in (('refined', pred.temperatures_K), ('lf', lf_pred))}
    assert err['refined'] < 0.25 * err['lf'] and err['lf'] > 1.0     # the bench's maximum
    # without the local load the floor is one floor segment at LF's nodalization
    plain = piml_a.predict(T0, train[1][0], 300.0)
    assert plain.nodalization == lf and 'dense mesh' not in plain.floor_note
    net = physics.network(lf, 'fixed')
    want = floor_segment_reference(physics, net, *piml_a.floor_start(net, T0), train[1][0],
                                   [3000])[0][-1]
    np.testing.assert_allclose(plain.temperatures_K, want, rtol=1e-9, atol=1e-9)


def test_a_batch_refines_only_its_rows_with_the_local_load(physics, sc, lf, train, piml_a):
    T0 = np.stack([np.full(sc.n_dense, 300.0)] * 3)
    Q = np.stack([train[1][0], train[1][0] + bench_patch(sc, 30.0), train[1][1]])
    out, nods = piml_a.predict_batch(T0, Q, 50.0)
    assert nods[0] == nods[2] == lf and nods[1] != lf
    for i in range(3):
        assert np.array_equal(out[i], piml_a.predict(T0[i], Q[i], 50.0).temperatures_K)
