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
The out-of-distribution suite of ``thermal-piml evaluate`` (training/evaluation/ood.py).

A reduced suite (two step scenarios at 50 and 100 s, one orbit case over 200 s) on the
default spacecraft without view factors, with self-made loads and start states (no ray
tracing): the JSON keys, HF against its own truth, persistence against an independent
solve, the surface-extreme metric on a hand-made example, and the distribution check.
"""
import json

from helpers import no_radiation_physics
import numpy as np
import pytest

from thermal_piml_ros.cli.main import main as cli_main
from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.training.dataset_format import Dataset, save_dataset
from thermal_piml_ros.training.evaluation import ood
from thermal_piml_ros.training.evaluation.evaluate import evaluate

METRICS = ('mae_K', 'rmse_K', 'surface_max_err_K', 'surface_min_err_K')
STEP = tuple(c for c in ood.STEP_CASES if c.name in ('hot_start', 'instrument_on'))
ORBIT = tuple(c for c in ood.ORBIT_CASES if c.name == 'orbit_instrument')
SUITE = {'horizons': (50.0, 100.0), 'step_cases': STEP, 'orbit_cases': ORBIT,
         'orbit_horizon': 200.0}


@pytest.fixture(scope='module')
def physics():
    return no_radiation_physics()


class Orbit:
    """Self-made orbit loads and states: smooth in (beta, angle), a phase per surface."""

    def __init__(self, sc):
        self.sc = sc
        mesh = dense_mesh(sc)
        self.area = mesh.areas
        s = mesh.surface_of
        self.phase = np.radians(33.0 * s)
        self.side = np.where(s % 2 == 0, 1.0, -1.0)
        self.pattern = 3.0 * np.sin(7.0 * mesh.positions[:, 0] + 5.0 * mesh.positions[:, 1])

    def loads(self, beta_deg, angle_deg):
        th, b = np.radians(angle_deg), np.radians(beta_deg)
        sun = np.clip(np.cos(th - self.phase), 0.0, None) * np.cos(b)
        Q = self.area * (150.0 + 350.0 * sun + 60.0 * np.sin(b) * (1.0 + self.side)) * (
            1.0 + 0.1 * self.pattern)
        return Q, bool(np.cos(th) < -0.6)

    def state(self, physics, beta_deg, angle_deg, orbit_loads=None):
        th, b = np.radians(angle_deg), np.radians(beta_deg)
        return (270.0 + 25.0 * np.cos(th - self.phase - 0.6) * np.cos(b)
                + 12.0 * np.sin(b) * self.side + self.pattern)

    def dataset(self):
        """Orbits k = 0..18 at beta 5 k deg, a sample every 10 deg; even orbits train."""
        rows = [(k, 5.0 * k, a) for k in range(19) for a in np.arange(0.0, 360.0, 10.0)]
        T0 = np.array([self.state(None, b, a) for _, b, a in rows])
        Q = np.array([self.loads(b, a)[0] for _, b, a in rows])
        return Dataset(T0=T0, Q=Q, T_target=T0.copy(), orbit=np.array([r[0] for r in rows]),
                       beta_deg=np.array([r[1] for r in rows]),
                       orbit_angle_deg=np.array([r[2] for r in rows]),
                       time_s=np.zeros(len(rows)), source=np.full(len(rows), 'python'),
                       meta={'spacecraft_sha256': self.sc.sha256})


@pytest.fixture(scope='module')
def orbit(physics):
    return Orbit(physics.sc)


@pytest.fixture(scope='module')
def suite(physics, orbit):
    cases, skipped = ood.build_cases(physics, orbit.loads, periodic=orbit.state, **SUITE)
    models = {n: create_model(n, physics) for n in ('piml-a', 'hf', 'lf', 'persistence')}
    res = ood.run_suite(physics, models, orbit.loads, ood.HfTruth(physics), cases=cases,
                        skipped=skipped)
    return cases, res


def test_evaluate_ood_only_writes_the_suite_under_ood_in_the_json(physics, orbit, tmp_path):
    ds = orbit.dataset()
    path = tmp_path / 'ds.npz'
    save_dataset(path, ds)
    js = tmp_path / 'ood.json'
    out = evaluate(physics, ds, str(path), sources=['python'], json_path=js,
                   in_distribution=False, orbit_loads=orbit.loads,
                   ood_suite=dict(SUITE, periodic=orbit.state))
    data = json.loads(js.read_text())
    assert 'models' not in data and data['ood'] == json.loads(json.dumps(out['ood']))
    cases = data['ood']['cases']
    assert set(cases) == {'hot_start_50s', 'hot_start_100s', 'instrument_on_50s',
                          'instrument_on_100s', 'orbit_instrument'}
    names = {'piml-a', 'piml-as', 'ann', 'hf', 'lf', 'persistence'}
    for name, case in cases.items():
        assert case['description'] and isinstance(case['description'], str), name
        assert set(case['models']) == names, name
        for model, m in case['models'].items():
            if 'failed' in m:        # a non-physical forecast (the ann here) is named as such
                assert set(m) == {'failed'} and 'forecast' in m['failed'], (name, model)
                continue
            assert set(METRICS) <= set(m), (name, model)
            assert all(np.isfinite(m[k]) and m[k] >= 0 for k in METRICS), (name, model)
        lf = case['models']['lf']['mae_K']
        assert case['worse_than_lf'] == sorted(
            n for n, m in case['models'].items() if n != 'lf' and (
                'failed' in m or m['mae_K'] > lf + ood.FLOAT_NOISE_K))
        assert 'training_distance' in case and 'outside_training' in case
    assert cases['orbit_instrument']['rows'] == 4          # every 50 s over 200 s
    assert '20 W on optical_bench' in cases['instrument_on_50s']['description']
    assert set(data['ood']['summary']) == names


def test_hf_against_hf_truth_has_zero_error(suite):
    _, res = suite
    for name, case in res['cases'].items():
        for k in METRICS:
            assert case['models']['hf'][k] == 0.0, (name, k)
        # a model that is not the truth does err
        assert case['models']['lf']['mae_K'] > 1e-4, name


def test_persistence_error_is_the_mean_change_of_an_independent_hf_solve(physics, orbit,
                                                                         suite):
    cases, res = suite
    sc = physics.sc
    bench = sc.dense_slices()[sc.surface_index('optical_bench')]
    for case in cases:
        if case.orbit:
            continue
        Q = orbit.loads(*{'hot_start': (45.0, 0.0),
                          'instrument_on': (45.0, 90.0)}[case.scenario])[0].copy()
        if case.scenario == 'instrument_on':        # 20 W spread by area over the bench
            a = dense_mesh(sc).areas[bench]
            Q[bench] += 20.0 * a / a.sum()
        truth = physics.solve(case.T0, Q, sc.dense_nodalization, case.rows_s[0], layout='fixed')
        expected = np.mean(np.abs(case.T0 - truth))
        got = res['cases'][case.name]['models']['persistence']['mae_K']
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-12), case.name
        assert expected > 0.01


def test_surface_extreme_errors_on_a_hand_made_example():
    sc = load_spacecraft()
    sl = dict(zip(sc.surface_names, sc.dense_slices()))
    truth = np.full((2, sc.n_dense), 300.0)
    truth[1, sl['main_1']] = np.linspace(280.0, 320.0, sl['main_1'].stop - sl['main_1'].start)
    pred = truth.copy()
    pred[0, sl['main_2'].start + 3] += 5.0        # main_2's max: 305 against 300
    pred[0, sl['gimbal_1'].start] -= 2.0          # gimbal_1's min: 298 against 300
    pred[0, sl['main_3'].start] -= 1.0            # main_3's max unchanged, its min -1
    pred[1, sl['main_1'].stop - 1] += 7.0         # main_1's max node: 327 against 320
    pred[1, sl['main_1'].start + 1] += 0.5        # not an extreme of main_1
    m = ood.case_metrics(sc, pred, truth)
    assert m['surface_max_err_K'] == pytest.approx(7.0)
    assert m['surface_min_err_K'] == pytest.approx(2.0)
    assert m['mae_K'] == pytest.approx((5.0 + 2.0 + 1.0 + 7.0 + 0.5) / (2 * sc.n_dense))
    assert m['rmse_K'] == pytest.approx(np.sqrt((25 + 4 + 1 + 49 + 0.25) / (2 * sc.n_dense)))
    one = ood.case_metrics(sc, pred[0], truth[0])         # one row: the first row's figures
    assert one['surface_max_err_K'] == pytest.approx(5.0)
    assert one['surface_min_err_K'] == pytest.approx(2.0)
    # extremes, not nodes: the hottest node 7 K too cold leaves the next one as the max
    pred = truth[1].copy()
    pred[sl['main_1'].stop - 1] -= 7.0
    step = 40.0 / (sl['main_1'].stop - sl['main_1'].start - 1)
    assert ood.case_metrics(sc, pred, truth[1])['surface_max_err_K'] == pytest.approx(step)


def test_the_suite_starts_outside_the_training_distribution(physics, orbit):
    ds = orbit.dataset()
    train, held = ds.split('train'), ds.split('test')
    cases, skipped = ood.build_cases(physics, orbit.loads, periodic=orbit.state,
                                     horizons=(50.0,), orbit_horizon=50.0)
    assert not skipped and len(cases) == len(ood.STEP_CASES) + len(ood.ORBIT_CASES)
    # a control: a held-out orbit's own state and loads, nothing changed (beta 45 deg is
    # held-out orbit 9; angle 90 deg is one of its samples)
    control = ood.CaseSpec('control', 'periodic state and its own loads',
                           ood.Start('periodic', 0.0, 45.0, 90.0), (45.0, 90.0))
    controls, _ = ood.build_cases(physics, orbit.loads, periodic=orbit.state,
                                  horizons=(50.0,), step_cases=(control,), orbit_cases=())
    check = ood.distribution_check(physics.sc, train, held, cases + controls, orbit.loads)
    assert check['heldout_max_distance'] > 0
    for case in cases:
        c = check['cases'][case.name]
        assert c['outside_training'], (case.name, c, check['heldout_max_distance'])
    assert not check['cases']['control_50s']['outside_training']
    # the physics floor's threshold (the training split's own leave-one-out distances)
    assert check['floor_threshold'] > 0 and check['heldout_above_floor_threshold'] == 0.0
    assert not check['cases']['control_50s']['above_floor_threshold']
    assert check['cases']['hot_start_50s']['above_floor_threshold']
    # the instrument case differs from the control only by 20 W on the bench: still outside
    inst = check['cases']['instrument_on_50s']['training_distance']
    assert inst > check['heldout_max_distance'] > check['cases']['control_50s'][
        'training_distance'] - 1e-12


def test_without_the_floor_the_networks_answer_and_the_json_says_so(physics, orbit, tmp_path):
    ds = orbit.dataset()
    path = tmp_path / 'ds.npz'
    save_dataset(path, ds)
    suite = dict(SUITE, step_cases=STEP[:1], orbit_cases=(), periodic=orbit.state)
    runs = {floor: evaluate(physics, ds, str(path), sources=['python'], in_distribution=False,
                            orbit_loads=orbit.loads, ood_suite=suite, floor=floor,
                            report_dir=tmp_path / str(floor))
            for floor in (True, False)}
    assert runs[True]['physics_floor'] is True and runs[False]['physics_floor'] is False
    assert runs[False]['sources']['python']['physics_floor'] is False
    said = 'evaluated without their physics floor'
    assert said in (tmp_path / 'False' / 'report.md').read_text()
    assert said not in (tmp_path / 'True' / 'report.md').read_text()
    on, off = (runs[f]['ood']['cases']['hot_start_50s']['models'] for f in (True, False))
    assert abs(on['piml-a']['mae_K'] - off['piml-a']['mae_K']) > 1e-4
    for name in ('hf', 'lf', 'persistence'):            # models without a floor: unchanged
        assert on[name] == off[name]


def test_bad_ood_options_are_refused(physics, orbit, capsys):
    with pytest.raises(ValueError, match='multiples of the 50 s segment'):
        ood.build_cases(physics, orbit.loads, periodic=orbit.state, horizons=(75.0,))
    with pytest.raises(SystemExit):
        cli_main(['evaluate', '--ood-only', '--no-ood'])
    assert 'not allowed with argument' in capsys.readouterr().err
    assert cli_main(['evaluate', '--fit-novelty', '--no-floor']) != 0
    assert '--no-floor does not go with --fit-novelty' in capsys.readouterr().err


def test_reference_truth_agrees_with_hf_and_carries_the_dissipation(physics, orbit):
    """The td truth (BDF, here on the dense mesh) from the same start, loads and schedule."""
    cases, _ = ood.build_cases(physics, orbit.loads, periodic=orbit.state, horizons=(50.0,),
                               step_cases=STEP, orbit_cases=())
    ref = ood.ReferenceTruth(physics.sc, physics.view_factors, refine=1)
    hf = ood.HfTruth(physics)
    for case in cases:
        a, b = ref.states(case, orbit.loads), hf.states(case, orbit.loads)
        assert a.shape == b.shape == (1, physics.sc.n_dense)
        change = np.mean(np.abs(b - case.T0))
        assert np.mean(np.abs(a - b)) < 0.002 * change, case.name
    inst = next(c for c in cases if c.scenario == 'instrument_on')
    bare = ood.Case(**dict(vars(inst), schedule=()))
    bench = physics.sc.dense_slices()[physics.sc.surface_index('optical_bench')]
    gain = ref.states(inst, orbit.loads)[0, bench] - ref.states(bare, orbit.loads)[0, bench]
    assert np.all(gain > 0)
