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

"""Augmented training samples (``train --augment``): split, targets, seeding, the kinds."""
from helpers import no_radiation_physics
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from thermal_piml_ros.cli.main import main as cli_main
from thermal_piml_ros.estimation.forecast import surface_weights
from thermal_piml_ros.radiation.view_factors import node_surface
from thermal_piml_ros.training import augmentation as aug
from thermal_piml_ros.training.dataset_format import ARRAYS, save_dataset
from thermal_piml_ros.training.synthetic_samples import analytic_dataset


@pytest.fixture(scope='module')
def physics():
    return no_radiation_physics()


@pytest.fixture(scope='module')
def dataset(physics):
    return analytic_dataset(physics, n_orbits=4, samples_per_orbit=4, sources=('python', 'td'))


def test_augmented_samples_join_the_training_split_with_hf_targets(physics, dataset):
    n = 6
    out = aug.augment(dataset, physics, n, seed=3)
    m = len(dataset)
    assert len(out) == m + n
    for k in ARRAYS:                                   # the recorded samples are untouched
        np.testing.assert_array_equal(getattr(out, k)[:m], getattr(dataset, k))
    new = out.subset(np.arange(m + n) >= m)
    assert np.all(new.source == 'python') and np.all(new.is_train)
    held = dataset.split('test')
    np.testing.assert_array_equal(out.split('test').T0, held.T0)     # held-out orbits as they were
    sc = physics.sc
    expect = physics.solve(new.T0, new.Q, sc.dense_nodalization, sc.solver.horizon,
                           layout='fixed')
    np.testing.assert_allclose(new.T_target, expect, rtol=0, atol=1e-9)
    assert np.all((new.T0 >= aug.MIN_K) & (new.T0 <= aug.MAX_K))
    assert out.meta['augmented'] == {'samples': n, 'seed': 3, 'source': 'python',
                                     'module': aug.__name__}
    assert aug.augment(dataset, physics, 0) is dataset


def test_augment_is_seeded(physics, dataset):
    a = aug.augment(dataset, physics, 4, seed=1)
    b = aug.augment(dataset, physics, 4, seed=1)
    c = aug.augment(dataset, physics, 4, seed=2)
    np.testing.assert_array_equal(a.T0, b.T0)
    np.testing.assert_array_equal(a.Q, b.Q)
    assert not np.array_equal(a.T0, c.T0)


def test_augment_refuses_what_it_cannot_make(physics, dataset, tmp_path, capsys):
    with pytest.raises(ValueError, match='>= 0'):
        aug.augment(dataset, physics, -1)
    with pytest.raises(ValueError, match='no python training samples'):
        aug.augment(dataset.by_source('td'), physics, 3)
    path = tmp_path / 'ds.npz'
    save_dataset(path, dataset)
    for extra in (['--model', 'piml-as', '--source', 'td', '--augment', '3'],
                  ['--model', 'piml-a', '--augment', '-2']):
        rc = cli_main(['train', '--dataset', str(path), '--preset', 'tiny', '--no-progress',
                       '--out', str(tmp_path / 'x.pt'), *extra])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and '--augment' in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / 'x.pt').exists()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(1, 6))
def test_perturbations_are_the_documented_kinds(sc, seed, n):
    rng = np.random.default_rng(seed)
    T0 = rng.uniform(200.0, 350.0, (n, sc.n_dense))
    Q = rng.uniform(0.0, 2.0, (n, sc.n_dense))
    swap = rng.uniform(0.0, 2.0, (n, sc.n_dense))
    T, L, kinds, swapped = aug.perturbed_inputs(sc, T0, Q, swap, np.random.default_rng(seed + 1))
    assert np.all(np.isfinite(T)) and np.all((T >= aug.MIN_K) & (T <= aug.MAX_K))
    W = surface_weights(sc)
    owner = node_surface(sc)
    for i in range(n):
        extra = L[i] - (swap[i] if swapped[i] else Q[i])
        assert np.all(extra >= -1e-12)
        per_surface = np.bincount(owner, weights=extra, minlength=len(sc.surfaces))
        # extra power is spread by area: each surface's share is proportional to W
        for j, p in enumerate(per_surface):
            if p > 1e-9:
                np.testing.assert_allclose(extra[owner == j], p * W[j][owner == j], atol=1e-9)
        assert per_surface.sum() <= 2 * aug.MAX_DISSIPATION_W + 1e-9
        assert (np.count_nonzero(per_surface > 1e-9) > 0) == (kinds[i] in (1, 2))
        offset = T[i] - T0[i]
        if kinds[i] == 1:
            np.testing.assert_array_equal(T[i], T0[i])
        elif np.all((T0[i] + offset > aug.MIN_K) & (T0[i] + offset < aug.MAX_K)):
            # a global plus a per-surface offset: constant on every surface
            for j in range(len(sc.surfaces)):
                d = offset[owner == j]
                assert np.ptp(d) < 1e-9
            assert np.all(np.abs(offset) <= aug.GLOBAL_OFFSET_K + aug.SURFACE_OFFSET_K + 1e-9)
