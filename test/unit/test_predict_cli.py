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

"""`thermal-piml predict`: good cases, and a one-line refusal for every kind of bad input."""
import json
import math

from helpers import default_data, run_cli
import numpy as np
import pytest
import yaml

N = 830


def write_case(path, T0=None, Q=None, **extra):
    rng = np.random.default_rng(0)
    case = {'initial_temperatures_K': list(T0 if T0 is not None else 280 + 20 * rng.random(N)),
            'loads_W': list(Q if Q is not None else rng.random(N)), 'horizon_s': 50.0}
    case.update(extra)
    path.write_text(json.dumps(case))
    return path


@pytest.fixture(scope='module')
def case(tmp_path_factory):
    return write_case(tmp_path_factory.mktemp('case') / 'case.json')


def assert_refused(result, out_path, *words):
    assert result.returncode != 0, result.stdout[-500:]
    lines = [ln for ln in result.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    for w in words:
        assert w in lines[0], lines[0]
    assert not out_path.exists()


@pytest.mark.parametrize('model', ['hf', 'lf', 'persistence'])
def test_predict_writes_the_answer_of_each_physical_model(case, tmp_path, model):
    out = tmp_path / 'out.json'
    r = run_cli('predict', case, '--model', model, '--out', out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert set(res) >= {'temperatures_K', 'nodalization', 'surface_names', 'compute_time_s',
                        'model'}
    assert len(res['temperatures_K']) == N and res['model'] == model
    T = np.array(res['temperatures_K'])
    T0 = np.array(json.loads(case.read_text())['initial_temperatures_K'])
    if model == 'persistence':
        np.testing.assert_array_equal(T, T0)
    else:
        assert 0 < np.abs(T - T0).max() < 50
    assert res['nodalization'] == ([3] * 11 if model == 'lf' else [10] * 11)


def test_predict_uses_the_nodes_given_per_surface(case, tmp_path):
    out = tmp_path / 'out.json'
    r = run_cli('predict', case, '--model', 'hf', '--nodes', 'optical_bench=4,gimbal_1=2',
                '--out', out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res['nodalization'][5] == 4 and res['nodalization'][9] == 2


@pytest.mark.parametrize('kind', ['length', 'nan', 'negative'])
def test_bad_case_arrays_are_refused_in_one_line(tmp_path, kind):
    T0 = list(280 + np.zeros(N))
    Q = list(np.ones(N))
    if kind == 'length':
        T0 = T0[:-1]
        words = ('initial temperatures', '830')
    elif kind == 'nan':
        Q[17] = math.nan
        words = ('loads', 'non-finite', '17')
    else:
        T0[5] = -3.0
        words = ('negative', '5')
    case = write_case(tmp_path / 'bad.json', T0, Q)
    out = tmp_path / 'out.json'
    assert_refused(run_cli('predict', case, '--model', 'hf', '--out', out), out, *words)


@pytest.mark.parametrize('nodes,words', [('nosuch=3', ('nosuch',)),
                                         ('main_1=11', ('main_1', '11')),
                                         ('main_1=1', ('main_1',)),
                                         ('3,3,3', ('11',))])
def test_bad_nodes_option_is_refused_in_one_line(case, tmp_path, nodes, words):
    out = tmp_path / 'out.json'
    assert_refused(run_cli('predict', case, '--model', 'lf', '--nodes', nodes, '--out', out),
                   out, *words)


def test_unstable_time_step_is_refused_in_one_line(tmp_path):
    data = default_data()
    data['solver'] = {'dt': 50.0, 'horizon': 500.0, 'sink_temperature': 2.7}
    sc_file = tmp_path / 'sc.yaml'
    sc_file.write_text(yaml.safe_dump(data))
    case = write_case(tmp_path / 'case.json', spacecraft=str(sc_file))
    out = tmp_path / 'out.json'
    assert_refused(run_cli('predict', case, '--model', 'hf', '--out', out), out,
                   'solver.dt', 'unstable')


@pytest.mark.parametrize('mutate,words', [
    (lambda d: d['materials']['main'].pop('density'), ('materials.main.density',)),
    (lambda d: d['materials']['main'].update(emissivity=1.5), ('emissivity',)),
    (lambda d: d['surfaces'][2].update(radius=1.0), ('surfaces[2]', 'radius')),
    (lambda d: d['surfaces'][8].update(radius=0.0), ('surfaces[8]', 'protrusion', 'radius')),
    (lambda d: d['surfaces'][0].update(v=[0.0, 1.6, 0.0]), ('main_1', 'parallel')),
    (lambda d: d['surfaces'][1].update(material='unobtainium'), ('unobtainium',)),
    (lambda d: d.update(node_limits={'dense': 10, 'min': 5, 'max': 3}), ('node_limits',)),
])
def test_malformed_spacecraft_file_is_refused_in_one_line(tmp_path, mutate, words):
    data = default_data()
    mutate(data)
    sc_file = tmp_path / 'sc.yaml'
    sc_file.write_text(yaml.safe_dump(data))
    case = write_case(tmp_path / 'case.json', spacecraft=str(sc_file))
    out = tmp_path / 'out.json'
    assert_refused(run_cli('predict', case, '--model', 'hf', '--out', out), out, *words)


def test_invalid_yaml_and_missing_case_file_are_refused(tmp_path):
    sc_file = tmp_path / 'sc.yaml'
    sc_file.write_text('name: [unclosed\n')
    out = tmp_path / 'out.json'
    case = write_case(tmp_path / 'case.json', spacecraft=str(sc_file))
    assert_refused(run_cli('predict', case, '--out', out), out, 'YAML')
    assert_refused(run_cli('predict', tmp_path / 'nope.json', '--out', out), out, 'nope.json')
