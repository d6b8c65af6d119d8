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

"""Error bounds: the conformal quantile, coverage, the lookup, the bounds file, the CLI fields."""
import json
import math

from helpers import modified_default, REPO_ROOT, run_cli
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.models.checkpoints import default_checkpoint
from thermal_piml_ros.models.error_bounds import (bound_fields, BOUNDS_FORMAT, BOUNDS_VERSION,
                                                  BoundTable, conformal_quantile, ErrorBounds,
                                                  file_sha256, load_served_bounds, QUANTITIES,
                                                  ServedBounds)
from thermal_piml_ros.models.names import LEARNED_MODELS, MODEL_NAMES
from thermal_piml_ros.training.evaluation.bounds import (coverage_report, fit_table,
                                                         rollout_bins)

N, S = 830, 11


@pytest.fixture(scope='module')
def sc():
    return load_spacecraft(shipped('config', 'spacecraft.yaml'))


# ---------------------------------------------------------------------------- the quantile
def test_conformal_quantile_uses_the_finite_sample_rank():
    r = -np.arange(1.0, 11.0)            # |r| = 1..10, n = 10
    assert conformal_quantile(r, 0.9) == 10.0      # k = ceil(11 * 0.9) = 10
    assert conformal_quantile(r, 0.8) == 9.0       # k = ceil(11 * 0.8) = 9
    assert conformal_quantile(r, 0.5) == 6.0       # k = ceil(5.5) = 6, not the median 5.5
    assert conformal_quantile(np.arange(1.0, 10.0), 0.9) == 9.0   # k = ceil(9.0) = 9 exactly
    assert math.isinf(conformal_quantile(np.arange(1.0, 6.0), 0.9))  # k = 6 > n = 5
    np.testing.assert_array_equal(conformal_quantile(np.array([[1.0, -5.0], [3.0, 2.0],
                                                               [2.0, 4.0]]), 0.5), [2.0, 4.0])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=9, max_size=300),
       st.sampled_from([0.5, 0.8, 0.9, 0.95]))
def test_the_bound_covers_at_least_the_stated_fraction_of_the_calibration_set(res, coverage):
    r = np.asarray(res)
    q = conformal_quantile(r, coverage)
    if math.isinf(q):
        assert math.ceil((len(r) + 1) * coverage - 1e-9) > len(r)
        return
    assert np.mean(np.abs(r) <= q) >= coverage
    assert q in np.abs(r)


def test_coverage_on_new_exchangeable_residuals_is_the_stated_one():
    # Mean coverage over many calibration draws is k / (n + 1) in [0.9, 0.9 + 1/(n+1)];
    # 400 draws of n = 200 and 2000 new residuals each: within 0.01 of that.
    rng = np.random.default_rng(3)
    n, trials = 200, 400
    got = []
    for _ in range(trials):
        q = conformal_quantile(rng.standard_t(3, n), 0.9)
        got.append(np.mean(np.abs(rng.standard_t(3, 2000)) <= q))
    assert 0.9 - 0.01 <= np.mean(got) <= 0.9 + 1 / (n + 1) + 0.01
    assert np.min(got) > 0.8             # a single draw: within a few standard deviations


# ---------------------------------------------------------------------------- the table
def table(bound_k=None, horizon=(50.0, 300.0, 900.0)):
    b = np.asarray(bound_k if bound_k is not None else
                   np.array([1.0, 2.0, 4.0])[:, None, None] * np.ones((3, len(QUANTITIES), S)))
    return BoundTable('lf', 'python', 'learned', 0.9, np.asarray(horizon), b)


def test_lookup_interpolates_monotonically_in_the_horizon():
    t = table()
    np.testing.assert_allclose(t.at(0.0), 0.0)
    np.testing.assert_allclose(t.at(50.0), 1.0)
    np.testing.assert_allclose(t.at(175.0), 1.5)
    np.testing.assert_allclose(t.at(900.0), 4.0)
    np.testing.assert_allclose(t.at(1500.0), 6.0)          # last slope 2 K per 600 s, continued
    grid = np.linspace(0.0, 5000.0, 401)
    b = t.at(grid)
    assert b.shape == (401, len(QUANTITIES), S)
    assert np.all(np.diff(b, axis=0) >= 0)
    assert t.surface_bound(300.0).shape == (S,)
    with pytest.raises(ValueError):
        t.at(-1.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(1.0, 1e4), min_size=2, max_size=8, unique=True),
       st.lists(st.floats(0.0, 2e4), min_size=1, max_size=20), st.integers(0, 2 ** 31))
def test_lookup_is_np_interp_per_column_and_continues_the_last_slope(horizons, times, seed):
    """The vectorized lookup equals np.interp of every (quantity, surface) column."""
    h = np.sort(np.asarray(horizons))
    rng = np.random.default_rng(seed)
    b = np.cumsum(rng.uniform(0.0, 1.0, (len(h), len(QUANTITIES), S)), axis=0)
    t = BoundTable('lf', 'python', 'learned', 0.9, h, b)
    tt = np.concatenate([np.asarray(times), h, [0.0]])
    x = np.concatenate([[0.0], h])
    flat = np.concatenate([np.zeros((1, len(QUANTITIES) * S)), b.reshape(len(h), -1)])
    want = np.stack([np.interp(tt, x, flat[:, j]) for j in range(flat.shape[1])], axis=-1)
    slope = np.maximum((flat[-1] - flat[-2]) / (x[-1] - x[-2]), 0.0)
    past = tt > x[-1]
    want[past] = flat[-1] + (tt[past, None] - x[-1]) * slope
    got = t.at(tt).reshape(len(tt), -1)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(t.at(h).reshape(len(h), -1), flat[1:])   # exact at the bins


def test_fit_makes_the_bounds_non_decreasing_and_skips_thin_bins():
    rng = np.random.default_rng(0)
    res = {50.0: rng.random((500, 3, S)) * 2.0,      # larger errors at 50 s than at 300 s
           300.0: rng.random((500, 3, S)),
           900.0: rng.random((5, 3, S))}             # too few for coverage 0.9: left out
    fit = fit_table(res, 0.9)
    assert fit['horizon_s'] == [50.0, 300.0] and fit['n'] == [500, 500]
    b = np.asarray(fit['bound_K'])
    assert np.all(b[1] == b[0]) and np.all(b[0] > 1.5)
    rep = coverage_report(BoundTable('x', 'python', 'learned', 0.9, np.array([50.0, 300.0]),
                                     b).at, {50.0: res[50.0]})
    assert rep['bound_coverage'] >= 0.9 and set(rep['by_quantity']) == set(QUANTITIES)


def test_rollout_bins_are_whole_sample_intervals_or_whole_segments():
    times, interval = rollout_bins('lf', 60.3, 50.0, 0.1, (300, 900, 1800, 5400))
    np.testing.assert_allclose(times, [301.5, 904.5, 1809.0, 5427.0])
    assert interval == pytest.approx(301.5)
    times, interval = rollout_bins('ann', 60.3, 50.0, 0.1, (300, 900, 1800, 5400))
    np.testing.assert_allclose(times, [300.0, 900.0, 1800.0, 5400.0])
    assert interval == pytest.approx(300.0)


# ---------------------------------------------------------------------------- the file
def bounds_file(path, sc, models=('lf', 'piml-a'), **over):
    entries = []
    for i, m in enumerate(models):
        ckpt = default_checkpoint(m) if m in LEARNED_MODELS else None
        b = (0.1 * (i + 1) * np.array([1.0, 3.0, 5.0])[:, None, None] *
             np.ones((3, 3, S)) * np.arange(1, S + 1))
        entries.append({'model': m, 'source': 'python', 'regime': 'learned',
                        'checkpoint': '' if ckpt is None else ckpt.name,
                        'checkpoint_sha256': '' if ckpt is None else file_sha256(ckpt),
                        'horizon_s': [50.0, 300.0, 900.0], 'bound_K': b.tolist(),
                        'n': [100, 100, 100]})
    data = {'format': BOUNDS_FORMAT, 'version': BOUNDS_VERSION, 'coverage': 0.9,
            'spacecraft_sha256': sc.sha256, 'surface_names': list(sc.surface_names),
            'entries': entries}
    data.update(over)
    path.write_text(json.dumps(data))
    return path


def test_a_table_applies_only_to_its_checkpoint_and_fallback_uses_lf(sc, tmp_path):
    f = bounds_file(tmp_path / 'error_bounds.json', sc)
    b = ErrorBounds.load(f, sc)
    sha = file_sha256(default_checkpoint('piml-a'))
    assert b.find('piml-a', sha).model == 'piml-a'
    assert b.find('piml-a', '0' * 64) is None                    # another checkpoint
    assert b.find('piml-a', sha, regime='fallback').model == 'lf'
    served = load_served_bounds(f, sc, {'piml-a': default_checkpoint('piml-a')})
    bounds, cov, note = served.lookup('piml-a', 50.0)
    assert bounds.shape == (3, S) and cov == 0.9 and note == ''
    bounds, cov, note = served.lookup('piml-as', 50.0)
    assert bounds is None and math.isnan(cov) and note.startswith('no error bounds')
    none = load_served_bounds(tmp_path / 'missing.json', sc)
    assert none.lookup('lf', 50.0)[0] is None and 'no bounds file' in none.lookup('lf', 50)[2]


@pytest.mark.parametrize('change, words', [
    ({'spacecraft_sha256': 'ab' * 32}, 'another spacecraft'),
    ({'format': 'x'}, 'not an error bounds file'),
    ({'coverage': 1.5}, 'coverage'),
])
def test_an_unusable_bounds_file_is_refused_in_one_line(sc, tmp_path, change, words):
    f = bounds_file(tmp_path / 'error_bounds.json', sc, **change)
    with pytest.raises(ValueError) as exc:
        ErrorBounds.load(f, sc)
    assert words in str(exc.value) and '\n' not in str(exc.value)


def test_a_decreasing_table_is_refused(sc, tmp_path):
    f = bounds_file(tmp_path / 'error_bounds.json', sc)
    data = json.loads(f.read_text())
    data['entries'][0]['bound_K'][2] = data['entries'][0]['bound_K'][0]
    f.write_text(json.dumps(data))
    with pytest.raises(ValueError, match='non-decreasing'):
        ErrorBounds.load(f, sc)


def test_bound_fields_give_the_largest_of_the_three_and_say_none_otherwise():
    b = np.stack([np.full(S, 1.0), np.full(S, 3.0), np.full(S, 2.0)])
    out = bound_fields(b, 0.9, '')
    assert out['surface_error_bound_K'] == [3.0] * S and out['coverage'] == 0.9
    assert out['surface_min_error_bound_K'] == [1.0] * S and out['error_bounds'] == 'ok'
    none = bound_fields(None, math.nan, 'no error bounds (no bounds file)')
    assert none['surface_error_bound_K'] == [] and none['coverage'] is None
    assert 'no error bounds' in none['error_bounds']
    assert ServedBounds(None).lookup('lf', [0.0, 50.0])[0] is None


def test_the_shipped_bounds_file_fits_the_shipped_spacecraft_and_checkpoints(sc):
    models = REPO_ROOT / 'models'            # the committed file and checkpoints
    path = models / 'error_bounds.json'
    b = ErrorBounds.load(path, sc)
    assert b.coverage == 0.9
    sources = {'python', 'td'}
    for name in MODEL_NAMES:
        for source in sources:
            found = [t for t in b.tables if t.model == name and t.source == source]
            assert len(found) == 1, (name, source)
            t = found[0]
            if name in LEARNED_MODELS:         # fitted for the shipped checkpoint
                ck = default_checkpoint(name, source, models)
                assert t.checkpoint == ck.name and t.checkpoint_sha256 == file_sha256(ck)
            if not t.by_construction:      # (main_5 of the python data: 0 at 50 s, exactly)
                assert np.all(t.bound_k >= 0) and np.all(t.bound_k[1:] > 0), (name, source)
                assert t.horizon_s[0] == 50.0 and len(t.horizon_s) == 5
    entries = json.loads(path.read_text())['entries']
    for e in entries:                          # the target: within 3 points at 50 s
        if not e.get('by_construction'):
            assert abs(e['coverage_test']['bound_coverage'] - 0.9) <= 0.03, e['model']


# ---------------------------------------------------------------------------- the CLI
def write_case(path):
    rng = np.random.default_rng(0)
    path.write_text(json.dumps({'initial_temperatures_K': list(280 + 20 * rng.random(N)),
                                'loads_W': list(rng.random(N)), 'horizon_s': 175.0}))
    return path


@pytest.mark.parametrize('model', ['lf', 'piml-a'])
def test_predict_json_has_finite_positive_bounds_when_the_file_is_there(sc, tmp_path, model):
    f = bounds_file(tmp_path / 'error_bounds.json', sc)
    out = tmp_path / 'out.json'
    r = run_cli('predict', write_case(tmp_path / 'case.json'), '--model', model,
                '--bounds', f, '--out', out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    bound = np.asarray(res['surface_error_bound_K'])
    assert bound.shape == (S,) and np.all(np.isfinite(bound)) and np.all(bound > 0)
    # the case's random start lies outside piml-a's training data: its physics floor answers
    # (LF's solve), with LF's bounds (entry 0), and says so
    assert res['physics_floor'] == (model == 'piml-a')
    assert res['message'].startswith('piml-a: input outside training data') or model == 'lf'
    i = 0                                        # 175 s: half way from 1x to 3x (table())
    np.testing.assert_allclose(bound, 0.1 * (i + 1) * 2.0 * np.arange(1, S + 1))
    assert res['coverage'] == 0.9 and res['error_bounds'] == 'ok'
    for q in QUANTITIES:
        assert len(res[f'surface_{q}_error_bound_K']) == S


def test_predict_json_says_there_are_no_bounds_without_the_file(tmp_path):
    from thermal_piml_ros.cli.main import main as cli_main
    out = tmp_path / 'out.json'
    assert cli_main(['predict', str(write_case(tmp_path / 'case.json')), '--model', 'lf',
                     '--bounds', str(tmp_path / 'none.json'), '--out', str(out)]) == 0
    res = json.loads(out.read_text())
    assert res['surface_error_bound_K'] == [] and res['coverage'] is None
    assert res['error_bounds'].startswith('no error bounds')


def test_predict_refuses_a_bounds_file_of_another_spacecraft_in_one_line(sc, tmp_path, capsys):
    from thermal_piml_ros.cli.main import main as cli_main
    f = bounds_file(tmp_path / 'error_bounds.json', sc, spacecraft_sha256='ab' * 32)
    out = tmp_path / 'out.json'
    capsys.readouterr()
    assert cli_main(['predict', str(write_case(tmp_path / 'case.json')), '--model', 'lf',
                     '--bounds', str(f), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and 'another spacecraft' in lines[0], err
    assert not out.exists()


def test_forecast_json_has_the_bounds_per_output_time():
    from thermal_piml_ros.estimation.forecast import ForecastResult
    T = 4
    z = np.zeros((T, S))
    res = ForecastResult('lf', [f's{i}' for i in range(S)], np.array([0.0, 50.0, 175.0, 900.0]),
                         z, z, z, {}, {}, {}, np.array([50.0]), [[3] * S], 0.1)
    assert res.as_dict()['surface_error_bound_K'] == [] and res.as_dict()['coverage'] is None
    t = table()
    res.set_bounds(t.at(res.times_s), t.coverage)
    out = res.as_dict()
    b = np.asarray(out['surface_error_bound_K'])
    assert b.shape == (T, S) and np.all(b[0] == 0) and np.all(np.diff(b, axis=0) > 0)
    np.testing.assert_allclose(b[2], 1.5)
    assert np.asarray(out['surface_mean_error_bound_K']).shape == (T, S)
    assert out['coverage'] == 0.9 and out['error_bounds'] == 'ok'
    res.set_bounds(None, math.nan, 'no error bounds (no bounds file)')
    assert res.as_dict()['error_bounds'] == 'no error bounds (no bounds file)'


def test_heldout_coverage_counts_errors_within_the_bound_on_the_test_half_only(sc, tmp_path):
    from types import SimpleNamespace

    from thermal_piml_ros.training.dataset_format import Dataset
    from thermal_piml_ros.training.evaluation.bounds import heldout_coverage, ood_coverage
    bounds = ErrorBounds.load(bounds_file(tmp_path / 'error_bounds.json', sc), sc)
    m = 8
    orbit = np.array([1] * m + [3] * m)               # 1 mod 4: calibration; 3 mod 4: test
    pred = np.full((2 * m, N), 280.0)
    off = np.where(np.arange(2 * m) % 4 == 0, 100.0, 0.0)    # a quarter far outside the bound
    off[orbit == 1] = 100.0                           # the calibration half is not counted
    z = np.zeros(2 * m)
    test = Dataset(pred, pred, pred + off[:, None], orbit, z, z, z, np.array(['python'] * 2 * m))
    rep = heldout_coverage(bounds, {'lf': SimpleNamespace(sc=sc)}, {'lf': pred}, test,
                           'python', None, rollouts=False)
    assert set(rep) == {'lf'}                          # piml-a: no prediction given
    assert rep['lf']['bound_coverage'] == pytest.approx(0.75)
    assert rep['lf']['by_quantity'] == {q: pytest.approx(0.75) for q in QUANTITIES}
    hook = ood_coverage(bounds, 'python')
    got = hook('lf', sc, pred[:4], pred[:4] + off[8:12, None], np.array([50.0] * 4))
    assert got['bound_coverage'] == pytest.approx(0.75)
    assert hook('ann', sc, pred[:1], pred[:1], np.array([50.0])) is None   # no table


def test_the_default_bounds_file_of_another_spacecraft_means_no_bounds_a_given_one_is_refused(
        sc, tmp_path):
    from thermal_piml_ros.cli.common import served_bounds
    other = modified_default(solver={'horizon': 60.0})
    assert other.sha256 != sc.sha256
    f = bounds_file(tmp_path / 'error_bounds.json', sc)
    with pytest.raises(ValueError, match='another spacecraft'):
        served_bounds(other, 'lf', None, f)                 # given: refused
    ckpt = tmp_path / 'piml_a.pt'                           # the default: next to the checkpoint
    ckpt.write_bytes(default_checkpoint('piml-a').read_bytes())
    served = served_bounds(other, 'piml-a', ckpt, None)
    bounds, cov, note = served.lookup('piml-a', 50.0)
    assert bounds is None and 'another spacecraft' in note
    assert served_bounds(sc, 'piml-a', ckpt, None).lookup('piml-a', 50.0)[0].shape == (3, S)


def test_a_forecast_warns_where_the_error_bound_reaches_past_a_limit(sc):
    from thermal_piml_ros.estimation import forecast as F
    from thermal_piml_ros.estimation.limits import limits_from_params_file
    from thermal_piml_ros.models.registry import create_model
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    limits = limits_from_params_file(shipped('config', 'thermal_estimator.yaml'),
                                     sc.surface_names)
    entry = {'model': 'lf', 'source': 'python', 'horizon_s': [50.0, 300.0],
             'bound_K': np.full((2, 3, S), 500.0).tolist()}
    served = ServedBounds(ErrorBounds.from_dict(
        {'format': BOUNDS_FORMAT, 'version': BOUNDS_VERSION, 'coverage': 0.9,
         'spacecraft_sha256': sc.sha256, 'surface_names': list(sc.surface_names),
         'entries': [entry]}, sc))
    args = {'initial_temperatures_k': np.full(N, 290.0), 'beta_deg': 0.0,
            'orbit_angle_deg': 0.0, 'horizon_s': 300.0, 'output_interval_s': 60.0,
            'limits': limits, 'orbit_loads': lambda beta, angle: (np.zeros(N), False)}
    lf = create_model('lf', PhysicsSolver(sc))
    plain = F.forecast(lf, **args)
    got = F.forecast(lf, error_bounds=served, **args)
    assert plain.error_bounds_k is None and plain.bounds_note.startswith('no error bounds')
    assert got.error_bounds_k.shape == (len(got.times_s), 3, S) and got.coverage == 0.9
    assert np.all(got.error_bounds_k[0] == 0) and np.all(got.error_bounds_k[1:] > 0)
    with_limits = [s for s in sc.surface_names if s in limits]
    assert with_limits and any(plain.first_warn_s[s] is None for s in with_limits)
    for s in with_limits:        # 500 K of bound crosses every limit at the first piece end
        assert got.first_warn_s[s] == pytest.approx(got.segment_end_s[0]), s
    assert got.first_error_s == plain.first_error_s          # a bound is never an ERROR
    np.testing.assert_array_equal(got.surface_max_k, plain.surface_max_k)


def test_a_forecast_takes_the_larger_bound_from_its_first_floored_segment_on(sc, tmp_path):
    """Before the floor the model's own table; from it on the larger of it and lf's."""
    from thermal_piml_ros.estimation.forecast import forecast_bounds
    f = bounds_file(tmp_path / 'error_bounds.json', sc, models=('piml-a', 'lf'))
    served = load_served_bounds(f, sc, {'piml-a': default_checkpoint('piml-a')})
    t = np.array([0.0, 50.0, 300.0, 900.0])
    own = served.lookup('piml-a', t)[0]               # entry 0: 1x
    floor = served.lookup('piml-a', t, regime='fallback')[0]      # lf, entry 1: 2x
    assert np.all(floor[1:] > own[1:])
    err, cov, note = forecast_bounds(served, 'piml-a', t, None)
    np.testing.assert_array_equal(err, own)
    err, cov, note = forecast_bounds(served, 'piml-a', t, 300.0)
    np.testing.assert_array_equal(err[:2], own[:2])
    np.testing.assert_array_equal(err[2:], floor[2:])
    assert cov == 0.9 and note == ''


def test_a_fallback_answer_takes_lf_s_table_of_the_model_s_own_source(sc, tmp_path):
    """A td-trained model's floor is bounded against the td truth, not the python one."""
    f = bounds_file(tmp_path / 'error_bounds.json', sc, models=('piml-a', 'lf'))
    data = json.loads(f.read_text())
    td_lf = dict(data['entries'][1], source='td')
    td_lf['bound_K'] = (10.0 * np.asarray(td_lf['bound_K'])).tolist()
    data['entries'][0]['source'] = 'td'
    data['entries'].append(td_lf)
    f.write_text(json.dumps(data))
    b = ErrorBounds.load(f, sc)
    sha = file_sha256(default_checkpoint('piml-a'))
    assert b.find('piml-a', sha).source == 'td'
    fb = b.find('piml-a', sha, regime='fallback')
    assert fb.model == 'lf' and fb.source == 'td'
    assert b.find('lf').source == 'python'             # a physics model prefers python
