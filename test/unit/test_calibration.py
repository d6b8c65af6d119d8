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
Tests of thermal-piml calibrate.

Parameter selection, recovery through the solver, sparse data, the calibrated file, and
bad input (one line, nothing written).
"""
import json

from helpers import jointed_plates_data, synthetic_view_factors, TD_FIXTURES, TD_SPACECRAFT
import numpy as np
import pytest
from thermal_piml_ros.cli.main import main
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft, parse_spacecraft
from thermal_piml_ros.learning import calibration as cal
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import default_view_factors, PhysicsSolver
from thermal_piml_ros.training.dataset_format import Dataset, save_dataset
from thermal_piml_ros.training.td_csv import read_td_csv, TDFormatError
from thermal_piml_ros.training.td_node_map import export_dense, load_node_map
import yaml


def plates(eps=0.8, thickness=0.002, h=30.0):
    """Two plates at a right angle joined along their shared edge (4 x 4 nodes each)."""
    return parse_spacecraft(jointed_plates_data(eps, thickness, h))


def hf_data(truth, vf, n=12, seed=0):
    rng = np.random.default_rng(seed)
    T0 = 250.0 + 60.0 * rng.random((n, truth.n_dense))
    Q = 3.0 * rng.random((n, truth.n_dense))
    T = PhysicsSolver(truth, view_factors=vf).solve(T0, Q, truth.dense_nodalization,
                                                    layout='fixed')
    return T0, Q, T


# ----------------------------------------------------------------------------- parameters

def test_globs_expand_to_the_numeric_parameters_with_schema_bounds(sc):
    ps = cal.select_parameters(sc, 'materials.*.emissivity,materials.main.thickness')
    names = [p.name for p in ps]
    assert names == [f'materials.{m}.emissivity' for m in sc.materials] + \
        ['materials.main.thickness']
    assert (ps[0].lo, ps[0].hi) == (0.0, 1.0)
    assert ps[-1].lo == pytest.approx(1e-3 * 0.01) and ps[-1].hi == np.inf
    given = cal.select_parameters(sc, 'materials.main.thickness=0.005:0.02')[0]
    assert (given.lo, given.hi, given.start) == (0.005, 0.02, 0.01)


@pytest.mark.parametrize('spec, text', [
    ('materials.*.emisivity', 'matches no numeric parameter'),
    ('name', 'matches no numeric parameter'),
    ('surfaces.main_1.material', 'matches no numeric parameter'),
    ('materials.main.absorptivity', 'absorptivity scales the loads'),
    ('materials.main.thickness=0.02:0.05', 'exclude the start value'),
    ('materials.main.thickness=a:0.05', "bound 'a' is not a number"),
    ('materials.main.emissivity=0.5:1.5', 'leave the schema range'),
    ('', 'name at least one parameter'),
])
def test_bad_free_list_is_refused_in_one_line(sc, spec, text):
    with pytest.raises(cal.CalibrationError) as err:
        cal.select_parameters(sc, spec)
    assert text in str(err.value) and '\n' not in str(err.value)


# ----------------------------------------------------------------------------- recovery

def test_small_recovery_of_emissivity_thickness_and_contact_conductance():
    start, truth = plates(), plates(eps=0.8 * 1.15, thickness=0.002 * 0.8, h=45.0)
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(truth, vf)
    data = cal.FitData(T0, Q, T, np.ones_like(T0, bool))
    params = cal.select_parameters(start, 'materials.m.emissivity,materials.m.thickness,'
                                          'conductors.*')
    done = []
    res = cal.calibrate(start, params, vf, data, progress=done.append)
    fitted = res.values()
    assert fitted['materials.m.emissivity'] == pytest.approx(0.92, rel=1e-6)
    assert fitted['materials.m.thickness'] == pytest.approx(0.0016, rel=1e-6)
    assert fitted['conductors.j'] == pytest.approx(45.0, rel=1e-6)
    assert res.fit_after['mae_K'] < 1e-6 < res.fit_before['mae_K']
    assert done == list(range(1, res.iterations + 1))
    assert np.allclose(res.correlation, res.correlation.T)
    assert np.allclose(np.diag(res.correlation), 1.0)
    # the calibrated file is the truth again
    doc = cal.calibrated_document(yaml.safe_dump({
        'name': 'plates', 'materials': {'m': dict(vars(start.materials['m']))},
        'surfaces': [], 'conductors': [{'name': 'j', 'conductance': 30.0}]}), fitted)
    assert doc['materials']['m']['emissivity'] == pytest.approx(0.92, rel=1e-6)
    assert doc['conductors'][0]['conductance'] == pytest.approx(45.0, rel=1e-6)


def test_recovery_from_a_few_sensor_nodes_only():
    start, truth = plates(), plates(eps=0.7, h=20.0)
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(truth, vf, seed=1)
    observed = np.zeros_like(T0, bool)
    observed[:, [1, 6, 17, 30]] = True                  # 4 of 32 nodes
    data = cal.FitData(T0, Q, np.where(observed, T, 0.0), observed)
    params = cal.select_parameters(start, 'materials.m.emissivity,conductors.j')
    res = cal.calibrate(start, params, vf, data)
    assert res.values()['materials.m.emissivity'] == pytest.approx(0.7, rel=1e-5)
    assert res.values()['conductors.j'] == pytest.approx(20.0, rel=1e-4)
    assert res.fit_after['by_surface'].keys() == {'a', 'b'}


def test_a_fit_that_ends_worse_than_it_started_is_refused(monkeypatch):
    start = plates()
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(plates(eps=0.7), vf)

    class Worse:
        def __init__(self, x0):
            self.x, self.message, self.status = x0 * 0.5, 'forced', 1
            self.jac, self.fun = np.ones((3, 1)), np.ones(3)

    monkeypatch.setattr(cal, 'least_squares', lambda f, x0, **kw: Worse(x0))
    with pytest.raises(cal.CalibrationError, match='divergent fit'):
        cal.calibrate(start, cal.select_parameters(start, 'materials.m.emissivity'), vf,
                      cal.FitData(T0, Q, T, np.ones_like(T0, bool)))


def test_unobserved_initial_nodes_take_the_nearest_observed_node_of_their_surface():
    sc = plates()
    T = np.arange(32, dtype=float)[None, :] + 200.0
    obs = np.zeros((1, 32), bool)
    obs[0, [0, 15, 16]] = True
    filled = cal.fill_unobserved(sc, T, obs)
    assert set(filled[0, :16]) <= {200.0, 215.0} and set(filled[0, 16:]) == {216.0}
    assert filled[0, 1] == 200.0 and filled[0, 14] == 215.0


# ----------------------------------------------------------------------------- the command

@pytest.fixture(scope='module')
def td_dataset(tmp_path_factory):
    """HF samples of the TD fixture spacecraft with a panel emissivity of 0.9 (file: 0.8)."""
    sc = load_spacecraft(TD_SPACECRAFT)
    data = yaml.safe_load(TD_SPACECRAFT.read_text())
    data['materials']['panel']['emissivity'] = 0.9
    truth = parse_spacecraft(data)
    vf = default_view_factors(sc)
    T0, Q, T = hf_data(truth, vf, n=16, seed=2)
    n = len(T0)
    ds = Dataset(T0=T0, Q=Q, T_target=T, orbit=np.arange(n) % 2, beta_deg=np.zeros(n),
                 orbit_angle_deg=np.zeros(n), time_s=60.0 * np.arange(n),
                 source=np.full(n, 'td'),
                 meta={'n_dense': sc.n_dense, 'surface_names': sc.surface_names,
                       'horizon_s': 50.0})
    path = tmp_path_factory.mktemp('cal') / 'samples.npz'
    save_dataset(path, ds)
    return path


def test_calibrate_writes_the_fitted_file_and_the_report(td_dataset, tmp_path, capsys):
    out, js = tmp_path / 'calibrated.yaml', tmp_path / 'report.json'
    rc = main(['calibrate', '--spacecraft', str(TD_SPACECRAFT), '--dataset', str(td_dataset),
               '--free', 'materials.panel.emissivity', '--out', str(out), '--json', str(js)])
    assert rc == 0
    report = json.loads(js.read_text())
    assert set(report) == {'parameters', 'fit', 'heldout', 'iterations', 'seconds',
                           'identifiability', 'stopped'}
    p = report['parameters']['materials.panel.emissivity']
    assert set(p) == {'start', 'fitted', 'stderr', 'identifiable', 'robust_stderr', 'ci95',
                      'error_bound', 'rms_increase'} and p['start'] == 0.8
    assert p['identifiable'] is True and p['error_bound'] < 0.03 * p['fitted']
    assert p['ci95'] <= 0.03 * p['fitted']
    assert p['fitted'] == pytest.approx(0.9, rel=1e-5)
    for part in ('fit', 'heldout'):
        for when in ('before', 'after'):
            assert set(report[part][when]) == {'mae_K', 'rmse_K', 'by_surface'}
        assert report[part]['after']['mae_K'] < 1e-4 < report[part]['before']['mae_K']
    text = out.read_text()
    assert text.startswith('# Calibrated by: thermal-piml calibrate')
    assert 'Fitted: materials.panel.emissivity 0.8 -> 0.9' in text
    assert 'Fit error (50 s samples): MAE' in text
    calibrated = load_spacecraft(out)
    assert calibrated.materials['panel'].emissivity == pytest.approx(0.9, rel=1e-5)
    # the physics models run on the calibrated file
    ps = PhysicsSolver(calibrated)
    T0 = np.full(calibrated.n_dense, 290.0)
    for name in ('hf', 'lf', 'persistence'):
        pred = create_model(name, ps).predict(T0, np.zeros(calibrated.n_dense))
        assert np.all(np.isfinite(pred.temperatures_K))


@pytest.mark.parametrize('extra, text', [
    (['--free', 'materials.panel.emisivity'], 'matches no numeric parameter'),
    (['--free', 'materials.panel.emissivity=0.85:0.95'], 'exclude the start value'),
    (['--free', 'materials.main.emissivity', '--spacecraft', 'config/spacecraft.yaml'],
     'data for another spacecraft'),
    (['--free', 'materials.panel.emissivity', '--sensors', '99'], '--sensors 99'),
    (['--free', 'materials.panel.emissivity', '--jacobian-samples', '0'],
     '--jacobian-samples must be >= 1'),
    (['--free', 'materials.panel.emissivity', '--stop-stderrs', '-1'],
     '--stop-stderrs must be >= 0'),
])
def test_bad_input_is_one_line_and_writes_nothing(td_dataset, tmp_path, capsys, extra, text):
    out, js = tmp_path / 'calibrated.yaml', tmp_path / 'report.json'
    args = ['calibrate', '--dataset', str(td_dataset), '--out', str(out), '--json', str(js)]
    if '--spacecraft' not in extra:
        args += ['--spacecraft', str(TD_SPACECRAFT)]
    rc = main(args + extra)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and text in err[0], err
    assert not out.exists() and not js.exists()


# ----------------------------------------------------------------------------- partial maps

def test_a_partial_node_map_is_imported_for_calibration_only(td_sc):
    path = TD_FIXTURES / 'node_map_incomplete.yaml'
    with pytest.raises(TDFormatError, match='does not cover'):
        load_node_map(path, td_sc)
    nm = load_node_map(path, td_sc, partial=True)
    dense = export_dense(read_td_csv(TD_FIXTURES / 'basic.csv'), nm)
    assert dense.temperatures_k.shape[1] == td_sc.n_dense
    seen = np.isfinite(dense.temperatures_k).all(axis=0)
    assert sorted(np.flatnonzero(seen)) == sorted(nm.dense_index)
    assert (~seen).sum() == td_sc.n_dense - len(nm.keys) > 0


# ----------------------------------------------------------------------------- data helpers

def test_recordings_give_samples_whose_target_is_the_recording_one_horizon_later():
    from thermal_piml_ros.cli.calibrate_cmd import recording_samples
    from thermal_piml_ros.training.bags import OrbitRecording
    t = 60.0 * np.arange(20)
    T = 280.0 + 0.01 * t[:, None] + np.arange(3)[None, :]       # linear in time
    rec = OrbitRecording(time_s=t, temperatures_k=T, loads_w=np.ones((20, 3)),
                         orbit_angle_deg=np.zeros(20), eclipse=np.zeros(20, bool),
                         orbit_number=3, beta_deg=0.0)
    s = recording_samples([rec], 60.0, 50.0)
    assert len(s['T0']) == 19 and np.all(s['orbit'] == 3)
    assert np.allclose(s['T_target'] - s['T0'], 0.5)            # 0.01 K/s over 50 s


def test_held_out_part_is_the_odd_orbits_else_the_end_of_every_orbit():
    from thermal_piml_ros.cli.calibrate_cmd import split
    t = np.tile(np.arange(8.0), 2)
    fit, held, how = split({'orbit': np.repeat([0, 1], 8), 'time_s': t}, 100)
    assert set(fit) == set(range(8)) and set(held) == set(range(8, 16)) and 'odd' in how
    fit, held, how = split({'orbit': np.repeat([2, 4], 8), 'time_s': t}, 100)
    assert sorted(t[held]) == [6.0, 6.0, 7.0, 7.0] and 'last' in how
    fit, held, _ = split({'orbit': np.repeat([0, 1], 8), 'time_s': t}, 3)
    assert list(fit) == [0, 4, 7] and len(held) == 3


def test_sensors_are_seeded_and_spread_over_every_surface(sc):
    from thermal_piml_ros.cli.calibrate_cmd import choose_sensors
    observed = np.ones((2, sc.n_dense), bool)
    a = choose_sensors(sc, observed, 22, seed=5)
    assert np.array_equal(a, choose_sensors(sc, observed, 22, seed=5))
    assert not np.array_equal(a, choose_sensors(sc, observed, 22, seed=6))
    owner = np.searchsorted(sc.offsets(sc.dense_nodalization), a, side='right') - 1
    assert np.bincount(owner, minlength=len(sc.surfaces)).tolist() == [2] * len(sc.surfaces)


def test_a_dissipation_missing_from_the_file_is_recovered_from_zero():
    start = plates()
    truth = parse_spacecraft({**yaml.safe_load(yaml.safe_dump(jointed_plates_data())),
                              'dissipation': {'b': 4.0}})
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(truth, vf, n=6)
    res = cal.calibrate(start, cal.select_parameters(start, 'dissipation.b'), vf,
                        cal.FitData(T0, Q, T, np.ones_like(T0, bool)))
    assert res.values()['dissipation.b'] == pytest.approx(4.0, rel=1e-6)


# ----------------------------------------------------------------------------- rollout objective

def hf_chains(truth, vf, n_chains=2, n_segments=4, seed=3):
    """
    Consecutive HF samples: each chain's segment k starts where segment k - 1 ended.

    Returns the samples (T0, Q, T_target), their orbit (= chain) and start times.
    """
    rng = np.random.default_rng(seed)
    ps = PhysicsSolver(truth, view_factors=vf)
    T0s, Qs, Ts, orbit, time_s = [], [], [], [], []
    for c in range(n_chains):
        T = 250.0 + 60.0 * rng.random(truth.n_dense)
        for k in range(n_segments):
            Q = 3.0 * rng.random(truth.n_dense)
            T1 = ps.solve(T[None], Q[None], truth.dense_nodalization, layout='fixed')[0]
            T0s.append(T)
            Qs.append(Q)
            Ts.append(T1)
            orbit.append(c)
            time_s.append(50.0 * k)
            T = T1
    return (np.array(T0s), np.array(Qs), np.array(Ts)), np.array(orbit), np.array(time_s)


def test_chains_follow_consecutive_samples_of_one_orbit_and_split_into_windows():
    T0 = np.arange(7.0)[:, None] * np.ones((7, 3))
    data = cal.FitData(T0, T0 + 100.0, T0 + 0.5, np.ones((7, 3), bool))
    orbit = np.array([0, 0, 0, 0, 1, 1, 1])
    time_s = np.array([100.0, 0.0, 50.0, 200.0, 0.0, 50.0, 100.0])   # 200: a gap
    ch = cal.chain_samples(data, orbit, time_s, 50.0)
    assert ch.T0[:, 0].tolist() == [1.0, 4.0]               # starts: earliest of each run
    assert ch.Q[0, :, 0].tolist() == [101.0, 102.0, 100.0]  # time order 0, 50, 100
    assert ch.observed[:, :, 0].tolist() == [[True] * 3, [True] * 3]
    win = cal.chain_samples(data, orbit, time_s, 50.0, segments=2)
    assert win.T0[:, 0].tolist() == [1.0, 4.0]              # windows of 1 segment are dropped
    assert win.Q.shape[1] == 2
    with pytest.raises(cal.CalibrationError, match='no two samples follow each other'):
        cal.chain_samples(data, orbit, 60.0 * np.arange(7), 50.0)


def test_rollout_objective_recovers_the_truth_and_its_jacobian_matches_differences():
    start, truth = plates(), plates(eps=0.8 * 1.15, h=45.0)
    vf = synthetic_view_factors(start, scale=5e-2)
    (T0, Q, T), orbit, time_s = hf_chains(truth, vf)
    data = cal.FitData(T0, Q, T, np.ones_like(T0, bool))
    chains = cal.chain_samples(data, orbit, time_s, 50.0)
    assert chains.Q.shape[:2] == (2, 4)
    params = cal.select_parameters(start, 'materials.m.emissivity,conductors.j')
    obj = cal.Objective(start, params, vf, data, objective='rollout', chains=chains)
    x = np.array([1.05, 0.9])
    J = obj.jacobian(x)
    assert J.shape == (obj.n_residuals(), 2) and obj.n_residuals() == chains.observed.sum()
    for k in range(2):      # central differences (h = 1e-3: the float32 radiation's noise)
        h = np.eye(2)[k] * 1e-3
        fd = (obj.residuals(x + h) - obj.residuals(x - h)) / 2e-3
        assert np.allclose(J[:, k], fd, rtol=1e-3, atol=1e-4 * np.abs(fd).max())
    # the chain's later segments start from the model's own state, not the data's
    pred = obj.predict_chains(np.ones(2), chains)
    assert np.abs(pred[:, 1:] - chains.T_target[:, 1:]).max() > 1e-3
    for objective in ('rollout', 'both'):
        res = cal.calibrate(start, params, vf, data, objective=objective, chains=chains)
        assert res.values()['materials.m.emissivity'] == pytest.approx(0.92, rel=1e-6)
        assert res.values()['conductors.j'] == pytest.approx(45.0, rel=1e-5)
        rep = res.report()
        assert rep['objective'] == objective
        assert rep['rollout']['fit']['after']['mae_K'] < 1e-6 < \
            rep['rollout']['fit']['before']['mae_K']


def test_fit_samples_fits_on_a_spread_subset_and_reports_on_every_sample():
    start, truth = plates(), plates(eps=0.7)
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(truth, vf, n=12, seed=4)
    data = cal.FitData(T0, Q, T, np.ones_like(T0, bool))
    assert cal.spread_subset(12, 4).tolist() == [0, 4, 7, 11]
    res = cal.calibrate(start, cal.select_parameters(start, 'materials.m.emissivity'), vf, data,
                        fit_samples=4)
    assert res.values()['materials.m.emissivity'] == pytest.approx(0.7, rel=1e-6)
    assert res.report()['fit']['samples_fitted'] == 4
    assert res.fit_after['mae_K'] < 1e-6 < res.fit_before['mae_K']   # all 12 samples


@pytest.fixture(scope='module')
def chained_dataset(tmp_path_factory):
    """Consecutive HF samples (two orbits) of the TD spacecraft, panel emissivity 0.9."""
    sc = load_spacecraft(TD_SPACECRAFT)
    data = yaml.safe_load(TD_SPACECRAFT.read_text())
    data['materials']['panel']['emissivity'] = 0.9
    (T0, Q, T), orbit, time_s = hf_chains(parse_spacecraft(data), default_view_factors(sc),
                                          n_segments=3)
    n = len(T0)
    ds = Dataset(T0=T0, Q=Q, T_target=T, orbit=orbit, beta_deg=np.zeros(n),
                 orbit_angle_deg=np.zeros(n), time_s=time_s, source=np.full(n, 'td'),
                 meta={'n_dense': sc.n_dense, 'surface_names': sc.surface_names,
                       'horizon_s': 50.0})
    path = tmp_path_factory.mktemp('cal_chain') / 'chained.npz'
    save_dataset(path, ds)
    return path


def test_calibrate_with_both_objectives_reports_the_chained_rollout_error(
        chained_dataset, tmp_path):
    js = tmp_path / 'report.json'
    rc = main(['calibrate', '--spacecraft', str(TD_SPACECRAFT), '--dataset',
               str(chained_dataset), '--free', 'materials.panel.emissivity', '--objective',
               'both', '--fit-samples', '2', '--json', str(js)])
    assert rc == 0
    report = json.loads(js.read_text())
    assert report['objective'] == 'both' and report['fit']['samples_fitted'] == 2
    assert report['parameters']['materials.panel.emissivity']['fitted'] == \
        pytest.approx(0.9, rel=1e-5)
    for part in ('fit', 'heldout'):
        r = report['rollout'][part]
        assert r['after']['mae_K'] < 1e-4 < r['before']['mae_K']


def test_rollout_objective_without_consecutive_samples_is_one_line(
        td_dataset, tmp_path, capsys):
    js = tmp_path / 'report.json'
    rc = main(['calibrate', '--spacecraft', str(TD_SPACECRAFT), '--dataset', str(td_dataset),
               '--free', 'materials.panel.emissivity', '--objective', 'rollout',
               '--json', str(js)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and 'no two samples follow each other' in err[0], err
    assert not js.exists()


# ----------------------------------------------------------------------------- identifiability

def test_schur_curvature_is_zero_for_a_parameter_another_one_replaces():
    assert cal.schur_curvature(np.diag([4.0, 9.0])) == pytest.approx([4.0, 9.0])
    assert cal.schur_curvature(np.array([[1.0, 1.0], [1.0, 1.0]])) == pytest.approx([0, 0])
    H = np.array([[2.0, 1.0], [1.0, 2.0]])          # 2 - 1 * 1 / 2 = 1.5 each
    assert cal.schur_curvature(H) == pytest.approx([1.5, 1.5])
    assert cal.schur_curvature(H) == pytest.approx(1.0 / np.diag(np.linalg.inv(H)))


def test_cluster_covariance_is_the_sandwich_by_hand():
    # one parameter: cov = G / (G - 1) sum_u (sum J r)^2 / (sum J^2)^2
    J = np.array([[1.0], [2.0], [0.5], [-1.0]])
    r = np.array([0.1, -0.3, 0.2, 0.05])
    unit = np.array([0, 0, 1, 2])
    cov, G = cal.cluster_covariance(J, r, unit, np.ones(4), np.ones(3))
    g = np.array([1.0 * 0.1 + 2.0 * -0.3, 0.5 * 0.2, -1.0 * 0.05])
    assert G == 3
    assert cov[0, 0] == pytest.approx(1.5 * np.sum(g ** 2) / np.sum(J ** 2) ** 2)


def test_a_bias_shared_inside_units_widens_the_robust_error():
    """Residuals alike within a unit (a model-form offset per orbit) count once per unit."""
    rng = np.random.default_rng(3)
    n_units, per = 6, 50
    unit = np.repeat(np.arange(n_units), per)
    J = rng.normal(1.0, 0.1, (n_units * per, 1))
    r = np.repeat(rng.normal(0.0, 0.1, n_units), per)      # one offset per unit
    by_unit, _ = cal.cluster_covariance(J, r, unit, np.ones(len(r)), np.ones(n_units))
    by_row, _ = cal.cluster_covariance(J, r, np.arange(len(r)), np.ones(len(r)),
                                       np.ones(len(r)))
    assert by_unit[0, 0] > 10 * by_row[0, 0]


def test_cluster_covariance_of_a_subset_stands_for_all_samples():
    """Units of identical samples: a one-sample-per-unit subset, weighted, gives the same."""
    rng = np.random.default_rng(4)
    Ju, ru = rng.normal(size=(5, 8, 2)), rng.normal(size=(5, 8))   # 5 units x 8 rows
    n_per = np.array([3, 1, 4, 2, 5])                               # identical samples
    J_all = np.concatenate([np.tile(Ju[u], (n, 1)) for u, n in enumerate(n_per)])
    r_all = np.concatenate([np.tile(ru[u], n) for u, n in enumerate(n_per)])
    u_all = np.repeat(np.arange(5), 8 * n_per)
    full, G = cal.cluster_covariance(J_all, r_all, u_all, np.ones(len(r_all)), np.ones(5))
    sub, G_sub = cal.cluster_covariance(Ju.reshape(40, 2), ru.ravel(), np.repeat(np.arange(5), 8),
                                        np.repeat(n_per, 8).astype(float), np.ones(5))
    assert G == G_sub == 5 and sub == pytest.approx(full, rel=1e-9)
    # samples as units: a subset of k of K samples stands for K / k copies of itself
    J1, r1 = rng.normal(size=(12, 2)), rng.normal(size=12)
    twice, G2 = cal.cluster_covariance(np.tile(J1, (2, 1)), np.tile(r1, 2), np.arange(24),
                                       np.ones(24), np.ones(24))
    half, G1 = cal.cluster_covariance(J1, r1, np.arange(12), np.ones(12), np.full(12, 2.0))
    assert G1 == G2 == 24 and half == pytest.approx(twice, rel=1e-9)


def no_exchange(sc):
    """View factors without exchange between nodes (each node sees only space)."""
    return np.zeros((sc.n_dense, sc.n_dense)), np.ones(sc.n_dense)


def noisy_plates_fit(equal_plates: bool, seed=5, n=8, noise_K=1e-3):
    """Fit emissivity and the joint to HF data of the plates plus independent noise."""
    start, truth = plates(), plates(eps=0.7, h=45.0)
    vf = no_exchange(start)
    rng = np.random.default_rng(seed)
    if equal_plates:       # uniform, equal plates with equal loads: the joint carries nothing
        T0 = np.repeat(250.0 + 60.0 * rng.random((n, 1)), truth.n_dense, axis=1)
        Q = np.repeat(3.0 * rng.random((n, 1)), truth.n_dense, axis=1)
    else:
        T0 = 250.0 + 60.0 * rng.random((n, truth.n_dense))
        Q = 3.0 * rng.random((n, truth.n_dense))
    T = PhysicsSolver(truth, view_factors=vf).solve(T0, Q, truth.dense_nodalization,
                                                    layout='fixed')
    T = T + noise_K * rng.standard_normal(T.shape)
    params = cal.select_parameters(start, 'materials.m.emissivity,conductors.j')
    res = cal.calibrate(start, params, vf, cal.FitData(T0, Q, T, np.ones_like(T0, bool)))
    return res, res.report()['parameters']


def test_a_joint_between_plates_at_one_temperature_is_flagged_not_identifiable():
    res, rep = noisy_plates_fit(equal_plates=True)
    eps, joint = rep['materials.m.emissivity'], rep['conductors.j']
    assert eps['identifiable'] and abs(eps['fitted'] / 0.7 - 1) < 0.03
    assert eps['rms_increase'] > np.sqrt(2) - 1
    assert not joint['identifiable'] and joint['rms_increase'] < 1e-6
    assert joint['error_bound'] is None or joint['error_bound'] > 0.03 * joint['fitted']
    assert res.report()['identifiability']['residual_rms_K'] == pytest.approx(1e-3, rel=0.3)


def test_a_joint_between_plates_at_different_temperatures_is_identified_within_its_bound():
    _, rep = noisy_plates_fit(equal_plates=False)
    for name, truth in (('materials.m.emissivity', 0.7), ('conductors.j', 45.0)):
        q = rep[name]
        assert q['identifiable'] and q['rms_increase'] > np.sqrt(2) - 1, (name, q)
        assert abs(q['fitted'] - truth) <= q['error_bound'] < 0.03 * truth, (name, q)


# ----------------------------------------------------------------------------- every sample

def test_gradient_is_the_jacobian_transposed_times_the_weights():
    start = plates()
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(plates(eps=0.7), vf, n=5)
    params = cal.select_parameters(start, 'materials.m.emissivity,materials.m.thickness,'
                                          'conductors.j')
    obj = cal.Objective(start, params, vf, cal.FitData(T0, Q, T, np.ones_like(T0, bool)))
    x = np.array([1.1, 0.9, 1.2])
    u = np.random.default_rng(0).standard_normal(obj.n_residuals())
    assert obj.gradient(x, u) == pytest.approx(obj.jacobian(x).T @ u, rel=1e-8)
    assert obj.jacobian(x, [1, 3]).shape == (2 * start.n_dense, 3)


def noisy_plates():
    """(start, view factors, data, params): 12 HF samples of changed plates, 50 mK noise."""
    start, truth = plates(), plates(eps=0.7, thickness=0.0025, h=45.0)
    vf = synthetic_view_factors(start, scale=5e-2)
    T0, Q, T = hf_data(truth, vf, n=12, seed=7)
    T = T + 0.05 * np.random.default_rng(7).standard_normal(T.shape)
    data = cal.FitData(T0, Q, T, np.ones_like(T0, bool))
    params = cal.select_parameters(start, 'materials.m.emissivity,materials.m.thickness,'
                                          'conductors.j')
    return start, vf, data, params


def test_a_jacobian_subset_still_reaches_the_optimum_of_every_sample():
    """With noise the optimum of a subset differs; the refinement reaches the full one."""
    start, vf, data, params = noisy_plates()
    full = cal.calibrate(start, params, vf, data, jacobian_samples=None, stop_stderrs=0)
    part = cal.calibrate(start, params, vf, data, fit_samples=3, stop_stderrs=0)
    rotating = cal.calibrate(start, params, vf, data, jacobian_samples=3, stop_stderrs=0)
    assert rotating.report()['fit']['jacobian_samples'] == 3
    assert cal.jacobian_subset(12, 3).tolist() == [0, 4, 8]
    assert 'refine' in rotating.status
    gap = np.abs(part.fitted / full.fitted - 1)
    assert gap.max() > 1e-4                           # the subset's optimum is elsewhere
    assert np.abs(rotating.fitted / full.fitted - 1).max() < 1e-2 * gap.max()
    assert rotating.fit_after['rmse_K'] <= full.fit_after['rmse_K'] * (1 + 1e-7)
    assert rotating.stderr == pytest.approx(full.stderr, rel=0.5)


def test_step_in_stderrs_is_the_bounded_newton_step_over_the_standard_errors():
    H, g = np.diag([4.0, 1.0]), np.array([-4.0, 2.0])          # Newton step (1, -2)
    lo, hi, x = np.array([-10.0, -1.0]), np.array([10.0, 10.0]), np.zeros(2)
    assert cal.step_in_stderrs(H, g, x, lo, hi, np.array([10.0, 0.5])) == pytest.approx(2.0)
    assert cal.step_in_stderrs(H, g, x, lo, hi, np.array([0.5, 10.0])) == pytest.approx(2.0)
    assert cal.step_in_stderrs(H, g, x, lo, np.array([0.5, 10.0]), np.array([0.1, 10.0])) \
        == pytest.approx(5.0)                                  # clipped to its bound
    # a parameter held on its bound by the step does not count
    assert cal.step_in_stderrs(H, g, np.array([0.0, -1.0]), lo, hi, np.array([10.0, 1e-9])) \
        == pytest.approx(0.1)
    # coupled parameters: the free one's step is solved without the held one, not clipped
    H2, g2 = np.array([[2.0, 1.0], [1.0, 2.0]]), np.array([-1.0, 3.0])
    lo2, hi2 = np.array([-10.0, 0.0]), np.array([10.0, 10.0])
    assert cal.bounded_step(H2, g2, np.zeros(2), lo2, hi2).tolist() == pytest.approx([0.5, 0])
    assert np.clip(np.linalg.solve(H2, -g2), lo2, hi2).tolist() == pytest.approx([5 / 3, 0])
    se = cal.interval_stderr(np.array([0.2, 0.3]), np.diag([0.09, 0.01]))
    assert se.tolist() == pytest.approx([0.3, 0.3])


@pytest.mark.parametrize('jacobian_samples', [None, 3])
def test_the_fit_stops_within_a_tenth_of_a_standard_error_of_the_optimum(jacobian_samples):
    """With noisy data the default stop ends earlier, as near the optimum as it promises."""
    start, vf, data, params = noisy_plates()
    converged = cal.calibrate(start, params, vf, data, jacobian_samples=jacobian_samples,
                              stop_stderrs=0, tolerance=1e-12)
    stopped = cal.calibrate(start, params, vf, data, jacobian_samples=jacobian_samples)
    assert 'below 0.1 standard errors' in stopped.status
    assert stopped.iterations < converged.iterations
    rep = converged.report()['parameters']
    se = np.array([max(rep[p.name]['stderr'], rep[p.name]['robust_stderr']) for p in params])
    # the step's length is predicted from a quadratic model: allow it twice
    assert np.all(np.abs(stopped.fitted - converged.fitted) <= 2 * cal.STOP_STDERRS * se)
    assert stopped.fit_after['rmse_K'] <= converged.fit_after['rmse_K'] * (1 + 1e-4)


def test_the_command_line_default_stop_is_the_library_one():
    import argparse
    from thermal_piml_ros.cli import calibrate_cmd
    parser = argparse.ArgumentParser()
    calibrate_cmd.add_arguments(parser)
    assert parser.parse_args(['--td', 'd', '--free', 'x']).stop_stderrs == cal.STOP_STDERRS


# ----------------------------------------------------------------------------- served models

def test_every_served_model_uses_the_calibrated_file(tmp_path):
    """The calibrated file in a ModelSet: physics models use it, learned ones fall back."""
    from helpers import default_data
    from thermal_piml_ros.estimation.model_set import ModelSet
    from thermal_piml_ros.models.names import LEARNED_MODELS, MODEL_NAMES
    data = default_data()
    data['materials']['main']['emissivity'] = 0.9
    data['conductors'] = [{'name': 'bench_foot', 'type': 'contact',
                           'surfaces': ['optical_bench', 'protrusion'], 'conductance': 25.0}]
    path = tmp_path / 'calibrated.yaml'
    path.write_text('# Calibrated by: thermal-piml calibrate (test)\n' + yaml.safe_dump(data))
    sc = load_spacecraft(path)
    ms = ModelSet(PhysicsSolver(sc), warm_up=False)
    default = PhysicsSolver(load_spacecraft())
    T0 = np.linspace(250.0, 320.0, sc.n_dense)
    Q = np.full(sc.n_dense, 2.0)
    assert set(ms.models) == set(MODEL_NAMES)
    for name, model in ms.models.items():
        assert model.physics.sc.sha256 == sc.sha256, name
        if name in LEARNED_MODELS:          # trained on the default file: refused
            assert name in ms.fallback_reasons and model is ms.models[ms.fallback]
    for name in ('hf', 'lf'):
        ours = ms.models[name].predict(T0, Q, 50.0).temperatures_K
        before = create_model(name, default).predict(T0, Q, 50.0).temperatures_K
        assert np.max(np.abs(ours - before)) > 0.05, name
