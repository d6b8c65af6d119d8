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
Forecasts along the orbit (estimation/forecast.py, `thermal-piml forecast`).

Eclipse, schedule, limit crossings against a brute-force HF rollout, bad input,
CLI = function.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from thermal_piml_ros.cli.main import main as cli_main
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.estimation import forecast as F
from thermal_piml_ros.estimation.limits import ERROR, limit_level, limits_from_params_file
from thermal_piml_ros.estimation.model_set import default_orbit_loads
from thermal_piml_ros.geometry.orbit import eclipse_half_angle_deg, orbit_period_s
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import PhysicsSolver, surface_stats

BENCH = 'optical_bench'


@pytest.fixture(scope='module')
def setup(sc):
    physics = PhysicsSolver(sc)
    loads = default_orbit_loads(sc)
    limits = limits_from_params_file(shipped('config', 'thermal_estimator.yaml'),
                                     sc.surface_names)
    T0 = F.periodic_state(physics, 0.0, 0.0, loads)
    models = {name: create_model(name, physics) for name in ('lf', 'hf', 'persistence')}
    return physics, loads, limits, T0, models


def run(setup, model='lf', **kw):
    physics, loads, limits, T0, models = setup
    args = {'initial_temperatures_k': T0, 'beta_deg': 0.0, 'orbit_angle_deg': 0.0,
            'horizon_s': 3000.0, 'output_interval_s': 60.0, 'orbit_loads': loads,
            'limits': limits}
    args.update(kw)
    return F.forecast(models[model], **args)


def test_beta0_forecast_passes_an_eclipse_and_cools_there(setup, sc):
    period = orbit_period_s(sc.environment)
    half = eclipse_half_angle_deg(sc.environment, 0.0)
    t_in, t_out = (180.0 - half) / 360.0 * period, (180.0 + half) / 360.0 * period
    res = run(setup, horizon_s=5400.0, want_dense=True)
    t = res.times_s
    i_in, i_out = np.searchsorted(t, t_in), np.searchsorted(t, t_out) - 1
    assert 0 < i_in < i_out < len(t) - 1
    caps = heat_capacities(setup[0])
    energy = res.temperatures_k @ caps
    # the spacecraft loses heat all through the eclipse, and gains it back in the sun
    assert np.all(np.diff(energy[i_in:i_out + 1]) < 0)
    assert energy[-1] > energy[i_out] + 1e5
    for s in ('solar_array_1', 'solar_array_2'):
        j = res.surface_names.index(s)
        assert res.surface_mean_k[i_out, j] < res.surface_mean_k[i_in, j] - 10.0


def heat_capacities(physics):
    net = physics.fixed_network(physics.sc.dense_nodalization)
    inv_c = net.to_external(np.asarray(net.op.inv_c, float))
    return 1.0 / inv_c


def test_schedule_raises_its_surface_and_others_only_as_far_as_energy_allows(setup, sc):
    entry = {'surface': BENCH, 'start_s': 300.0, 'end_s': 1500.0, 'power_W': 60.0}
    base = run(setup, 'hf', horizon_s=1800.0, want_dense=True)
    hot = run(setup, 'hf', horizon_s=1800.0, want_dense=True, schedule=[entry])
    dT = hot.temperatures_k - base.temperatures_k            # (T, N)
    j = sc.surface_names.index(BENCH)
    sl = sc.dense_slices()
    end = np.searchsorted(hot.times_s, 1500.0)
    assert np.all(np.abs(dT[hot.times_s <= 300.0]) < 1e-9)   # nothing before the start
    rise = dT[end, sl[j]].mean()
    assert rise > 5.0
    # heating never cools a node (the operator is monotone), and no other surface rises
    # as much as the heated one
    assert dT.min() > -1e-6
    others = max(dT[end, s].max() for i, s in enumerate(sl) if i != j)
    assert others < 0.5 * rise
    # the heat gained is at most the energy injected (the rest is radiated)
    gained = dT[end] @ heat_capacities(setup[0])
    assert 0.3 * 60.0 * 1200.0 < gained <= 60.0 * 1200.0


def test_first_error_crossing_equals_a_brute_force_hf_rollout(setup, sc):
    physics, loads, limits, T0, _ = setup
    entry = F.ScheduleEntry(BENCH, 200.0, 2000.0, 250.0)
    interval, horizon = 60.0, 2400.0
    res = run(setup, 'hf', horizon_s=horizon, output_interval_s=interval, schedule=[entry])
    assert res.first_error_s[BENCH] is not None
    # brute force: 1 s steps of the loads, each at its midpoint orbit position
    period = orbit_period_s(sc.environment)
    mid = np.arange(int(horizon)) + 0.5
    W = F.surface_weights(sc)[sc.surface_index(BENCH)]
    Q = np.stack([loads(0.0, (360.0 * m / period) % 360.0)[0] for m in mid])
    Q += np.where((mid > entry.start_s) & (mid < entry.end_s), entry.power_w, 0.0)[:, None] * W
    states = physics.solve_orbit(T0, Q, segment_s=1.0)
    j = sc.surface_index(BENCH)

    def level(T):
        mins, maxs, _ = surface_stats(sc, T)
        return limit_level(mins[j], maxs[j], limits[BENCH])[0]
    first = next(k + 1.0 for k, T in enumerate(states) if level(T) == ERROR)
    assert abs(res.first_error_s[BENCH] - first) <= interval
    assert res.first_warn_s[BENCH] <= res.first_error_s[BENCH]
    ext = res.extremes[BENCH]
    assert ext['max_K'] > limits[BENCH].max_k and 200.0 < ext['max_at_s'] <= 2100.0


def test_overlapping_entries_add(setup, sc):
    bounds = np.array([0.0, 50.0, 100.0, 150.0])
    kw = {'beta_deg': 10.0, 'angle0_deg': 30.0, 'orbit_loads': setup[1]}
    two = [F.ScheduleEntry(BENCH, 20.0, 120.0, 10.0), F.ScheduleEntry(BENCH, 20.0, 120.0, 30.0)]
    one = [F.ScheduleEntry(BENCH, 20.0, 120.0, 40.0)]
    none = F.piece_loads(sc, bounds, schedule=[], **kw)
    q2 = F.piece_loads(sc, bounds, schedule=two, **kw)
    np.testing.assert_allclose(q2, F.piece_loads(sc, bounds, schedule=one, **kw), atol=1e-12)
    # the energy of each piece: 40 W times the covered part
    np.testing.assert_allclose((q2 - none).sum(1), [40 * 30 / 50, 40.0, 40 * 20 / 50])


def test_hf_pieces_step_at_eclipse_and_schedule_edges(setup, sc):
    res = run(setup, 'hf', horizon_s=5400.0, schedule=[
        {'surface': 'main_1', 'start_s': 123.4, 'end_s': 456.7, 'power_W': 5.0}])
    ends = np.round(res.segment_end_s, 6)
    assert 123.4 in ends and 456.7 in ends
    period = orbit_period_s(sc.environment)
    half = eclipse_half_angle_deg(sc.environment, 0.0)
    t_in = round((180.0 - half) / 360.0 * period / sc.solver.dt) * sc.solver.dt
    assert np.min(np.abs(ends - t_in)) < 1e-6
    assert np.max(np.diff(np.concatenate([[0.0], ends]))) <= sc.solver.horizon + 1e-9


@pytest.mark.parametrize('change, field', [
    ({'schedule': [{'surface': 'nope', 'start_s': 0, 'end_s': 10, 'power_W': 1}]},
     'schedule[0].surface'),
    ({'schedule': [{'surface': BENCH, 'start_s': 0, 'end_s': 10, 'power_W': -1}]},
     'schedule[0].power_W'),
    ({'schedule': [{'surface': BENCH, 'start_s': 0, 'end_s': 10, 'power_W': float('nan')}]},
     'schedule[0].power_W'),
    ({'schedule': [{'surface': BENCH, 'start_s': 0, 'end_s': 10, 'power_W': 1},
                   {'surface': BENCH, 'start_s': 50, 'end_s': 20, 'power_W': 1}]},
     'schedule[1].end_s'),
    ({'schedule': [{'surface': BENCH, 'start_s': 0, 'end_s': 4000, 'power_W': 1}]},
     'schedule[0].end_s'),
    ({'horizon_s': 0.0}, 'horizon_s'), ({'horizon_s': 1e6}, 'horizon_s'),
    ({'horizon_s': float('inf')}, 'horizon_s'),
    ({'output_interval_s': 0.0}, 'output_interval_s'),
    ({'output_interval_s': 4000.0}, 'output_interval_s'),
    ({'output_interval_s': 0.1, 'horizon_s': 3000.0}, 'output_interval_s'),   # too many
    ({'beta_deg': 95.0}, 'beta_deg'),
])
def test_bad_input_is_refused_with_one_line_naming_the_field(setup, change, field):
    with pytest.raises(ValueError) as err:
        run(setup, **change)
    text = str(err.value)
    assert field in text and '\n' not in text


def test_ann_needs_whole_segments(setup):
    class AnnStandIn:                    # the check comes before any prediction
        name = 'ann'
        physics = setup[0]
    with pytest.raises(ValueError, match='output_interval_s and horizon_s must be multiples'):
        F.forecast(AnnStandIn(), initial_temperatures_k=setup[3], beta_deg=0.0,
                   orbit_angle_deg=0.0, horizon_s=600.0, output_interval_s=60.0,
                   orbit_loads=setup[1], limits={})


def test_cli_equals_the_function_and_refuses_bad_cases_writing_nothing(setup, tmp_path, capsys):
    physics, loads, limits, T0, models = setup
    case = {'beta_deg': 0.0, 'orbit_angle_deg': 0.0, 'horizon_s': 1200.0,
            'output_interval_s': 60.0, 'initial_temperatures_K': T0.tolist(),
            'schedule': [{'surface': BENCH, 'start_s': 100.0, 'end_s': 700.0, 'power_W': 80.0}]}
    path = tmp_path / 'case.json'
    path.write_text(json.dumps(case))
    out, png = tmp_path / 'out.json', tmp_path / 'out.png'
    assert cli_main(['forecast', str(path), '--model', 'lf', '--out', str(out),
                     '--plot', str(png), '--dense']) == 0
    got = json.loads(out.read_text())
    assert png.stat().st_size > 1000
    ref = run(setup, 'lf', horizon_s=1200.0, schedule=case['schedule'], want_dense=True)
    assert set(got) == {'model', 'times_s', 'surface_names', 'surface_min_K', 'surface_max_K',
                        'surface_mean_K', 'extremes', 'first_warn_s', 'first_error_s',
                        'nodalizations', 'compute_time_s', 'temperatures_K',
                        'surface_error_bound_K', 'surface_min_error_bound_K',
                        'surface_max_error_bound_K', 'surface_mean_error_bound_K', 'coverage',
                        'error_bounds', 'physics_floor', 'message'}
    assert got['physics_floor'] is False and got['message'] == 'ok'       # lf has no floor
    for key, arr in (('surface_min_K', ref.surface_min_k), ('surface_max_K', ref.surface_max_k),
                     ('surface_mean_K', ref.surface_mean_k),
                     ('temperatures_K', ref.temperatures_k)):
        assert np.max(np.abs(np.asarray(got[key]) - arr)) <= 1e-9
    assert got['first_error_s'] == ref.first_error_s and got['extremes'] == ref.extremes
    # bad cases: exit 2, one line naming the field, nothing written
    for bad, field in ((dict(case, horizon_s=-5.0), 'horizon_s'),
                       (dict(case, schedule=[dict(case['schedule'][0], surface='x')]),
                        'schedule[0].surface')):
        path.write_text(json.dumps(bad))
        out2, png2 = tmp_path / 'bad.json', tmp_path / 'bad.png'
        capsys.readouterr()
        assert cli_main(['forecast', str(path), '--model', 'lf', '--out', str(out2),
                         '--plot', str(png2)]) == 2
        err = capsys.readouterr().err.strip()
        assert field in err and '\n' not in err and err.startswith('thermal-piml forecast: error')
        assert not out2.exists() and not png2.exists()


def test_limits_from_the_params_file(sc, tmp_path):
    lim = limits_from_params_file(shipped('config', 'thermal_estimator.yaml'), sc.surface_names)
    assert lim[BENCH].max_k == pytest.approx(318.15) and lim[BENCH].warn_margin_k == 5.0
    bad = tmp_path / 'p.yaml'
    bad.write_text('thermal_estimator:\n  ros__parameters:\n    limits:\n      nope: {}\n')
    with pytest.raises(ValueError, match='limits.nope'):
        limits_from_params_file(bad, sc.surface_names)
