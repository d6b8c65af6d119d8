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
Files, parsers and the CLI never lie (issue 15, items 2, 6, 7, 8, 9, 11).

Output writers refuse devices and FIFOs, inputs are read with size, type and depth limits,
spacecraft values outside their physical ranges are refused naming the key, the predict
CLI and the service check inputs and outputs with the one validator, bags and datasets
refuse corrupt or non-physical data naming the file, row and column.
"""
import copy
import json
import os
import shutil
import stat

from helpers import default_data, plate_spacecraft, run_cli, TD_FIXTURES
import numpy as np
import pytest
from thermal_piml_ros.cli.main import main
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.io_utils import atomic_path, write_text_atomic
from thermal_piml_ros.common.validation import check_dense
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft, parse_spacecraft
from thermal_piml_ros.physics.physical_bounds import physical_bounds
import yaml

# ----------------------------------------------------------------------------- outputs


def test_writers_refuse_fifos_devices_and_directories(tmp_path):
    from thermal_piml_ros.common.io_utils import check_output_file
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)
    for target in (fifo, tmp_path, '/dev/null'):
        with pytest.raises(ValueError, match='not a regular file|is a directory'):
            check_output_file(target)
    with pytest.raises(ValueError, match='not a regular file'):
        write_text_atomic(fifo, 'x')
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)              # the FIFO is still a FIFO
    assert not [p for p in tmp_path.iterdir() if p.name != 'fifo']   # no temporary left
    good = tmp_path / 'sub' / 'new.txt'
    write_text_atomic(good, 'a')                              # new paths and regular files
    write_text_atomic(good, 'b')
    link = tmp_path / 'link.txt'
    link.symlink_to(good)
    with atomic_path(link) as tmp:                            # a link's target is replaced
        tmp.write_text('c')
    assert link.is_symlink() and good.read_text() == 'c'


def test_predict_out_onto_a_fifo_is_refused_and_the_fifo_kept(tmp_path, capsys):
    fifo = tmp_path / 'out.json'
    os.mkfifo(fifo)
    case = _case(tmp_path, TD_FIXTURES / 'spacecraft.yaml', [280.0] * 12, [0.0] * 12)
    assert main(['predict', str(case), '--out', str(fifo)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'not a regular file' in err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


# ----------------------------------------------------------------------------- bounded reads

def _sc_file(tmp_path, text, name='sc.yaml'):
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return p


def refused(call, *words):
    with pytest.raises(ValueError) as info:
        call()
    msg = one_line(info.value)
    assert str(info.value).strip() == msg, str(info.value)   # one line
    for w in words:
        assert w in msg, msg
    return msg


def test_a_fifo_or_a_device_as_an_input_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / 'case.json'
    os.mkfifo(fifo)                                           # nobody writes: open would block
    r = run_cli('predict', fifo, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert 'case file' in r.stderr and 'not a regular file' in r.stderr
    refused(lambda: load_spacecraft('/dev/zero'), '/dev/zero', 'not a regular file')
    refused(lambda: load_spacecraft(tmp_path), 'is a directory')


def test_large_deep_and_alias_bombed_yaml_is_refused_before_loading(tmp_path):
    big = _sc_file(tmp_path, '# pad\n' * (4 * 1024 * 1024 // 6 + 10))
    refused(lambda: load_spacecraft(big), 'larger than the maximum 4 MiB')
    deep = _sc_file(tmp_path, 'a: ' + '[' * 3000 + ']' * 3000 + '\n')
    refused(lambda: load_spacecraft(deep), 'nested deeper than 32 levels')
    lines = ['a0: &a0 [x, x, x, x, x, x, x, x, x, x]']
    lines += [f'a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']' for i in range(1, 9)]
    bomb = _sc_file(tmp_path, '\n'.join(lines) + '\n')        # 10**9 values once expanded
    refused(lambda: load_spacecraft(bomb), 'more than 1000000 values')
    utf = _sc_file(tmp_path, b'name: caf\xe9\n')
    refused(lambda: load_spacecraft(utf), str(utf), 'not UTF-8')
    huge = _sc_file(tmp_path, 'name: x\nnode_limits: {dense: ' + '9' * 5000 + '}\n')
    refused(lambda: load_spacecraft(huge), str(huge))


def test_deep_or_huge_json_case_files_give_one_line(tmp_path, capsys):
    for i, text in enumerate(['[' * 100000 + ']' * 100000,
                              '{"initial_temperatures_K": [' + '9' * 400 + '], "loads_W": [0]}',
                              '{"a": ' + '1' * 5000 + '}']):
        case = tmp_path / f'case{i}.json'
        case.write_text(text)
        assert main(['predict', str(case)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(case) in err or 'float range' in err, err


# ----------------------------------------------------------------------------- spacecraft

def _with(mutate):
    data = copy.deepcopy(default_data())
    mutate(data)
    return lambda: parse_spacecraft(data)


def _surface(surface, **kw):
    def mutate(d):
        next(s for s in d['surfaces'] if s['name'] == surface).update(kw)
    return mutate


@pytest.mark.parametrize('mutate,words', [
    (lambda d: d['node_limits'].update(dense=2 ** 31), ('node_limits.dense', '16')),
    (lambda d: d['node_limits'].update(dense=1000), ('node_limits.dense',)),
    (lambda d: d['node_limits'].update(dense=30), ('node_limits.dense',)),
    (lambda d: d['node_limits'].update(dense=10 ** 400), ('node_limits.dense', 'characters')),
    (lambda d: d['surfaces'].extend(
        {'name': f'p{i}', 'type': 'rectangle', 'material': 'main', 'origin': [5.0 + i, 5, 5],
         'u': [0.5, 0, 0], 'v': [0, 0.5, 0]} for i in range(2000)), ('surfaces', '100')),
    (lambda d: d['solver'].update(dt=1e-9, horizon=1.0), ('solver.dt', 'minimum')),
    (lambda d: d['solver'].update(sink_temperature=1e6), ('solver.sink_temperature', 'range')),
    (lambda d: d['environment'].update(altitude_km=1e300), ('environment.altitude_km',)),
    (lambda d: d['environment'].update(solar_constant=10 ** 400), ('solar_constant', 'finite')),
    (_surface('gimbal_1', radius=1e-12), ('gimbal_1', 'radius', 'physical range')),
    (_surface('gimbal_1', material=[1.0]), ('gimbal_1', 'material')),
    (_surface('gimbal_1', material={'a': 1}), ('gimbal_1', 'material')),
    (_surface('main_1', name='x' * 10000), ('surfaces[0].name', '64')),
    (lambda d: d['materials']['main'].update(density=1e300), ('materials.main.density',)),
])
def test_spacecraft_values_outside_the_documented_limits_are_refused(mutate, words):
    msg = refused(_with(mutate), *words)
    assert len(msg) < 300, msg                               # a bad value is never echoed whole


def test_identical_or_cutting_parallel_cylinders_are_refused():
    def gimbal_copy(**kw):
        def mutate(d):
            g = dict(next(s for s in d['surfaces'] if s['name'] == 'gimbal_1'), name='twin')
            g.update(kw)
            d['surfaces'].append(g)
        return mutate
    refused(_with(gimbal_copy()), 'gimbal_1', 'twin', 'pass through each other')
    refused(_with(gimbal_copy(base=[0.03, 0.4, 0.0])), 'gimbal_1', 'twin')
    _with(gimbal_copy(radius=0.02))()                          # nested inside: allowed
    _with(gimbal_copy(base=[0.1, 0.4, 0.0]))()                 # side by side, touching: allowed


# ----------------------------------------------------------------------------- predictions

def _case(tmp_path, sc_path, T0, Q):
    case = tmp_path / 'case.json'
    case.write_text(json.dumps({'spacecraft': str(sc_path), 'initial_temperatures_K': list(T0),
                                'loads_W': list(Q), 'horizon_s': 1.0}))
    return case


@pytest.mark.parametrize('load', [1e6, 1e100, 1e308])
def test_predict_refuses_non_physical_loads_instead_of_printing_nan(tmp_path, capsys, load):
    sc_path = TD_FIXTURES / 'spacecraft.yaml'
    sc = load_spacecraft(sc_path)
    out = tmp_path / 'out.json'
    case = _case(tmp_path, sc_path, [280.0] * sc.n_dense, [load] * sc.n_dense)
    assert main(['predict', str(case), '--out', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'loads' in err and 'physical bound' in err, err
    assert not out.exists()


def test_model_outputs_are_checked_before_they_are_reported():
    from thermal_piml_ros.physics.physical_bounds import check_prediction_output
    sc = plate_spacecraft()
    b = physical_bounds(sc)
    T = np.full(sc.n_dense, 280.0)
    assert np.array_equal(check_prediction_output('hf', T, sc), T)
    for bad, word in ((np.nan, 'non-finite'), (-0.27, 'negative kelvin'),
                      (b.max_k + 1, 'non-physical')):
        T[3] = bad
        refused(lambda: check_prediction_output('lf', T, sc), 'model lf output', word,
                'dense node 3', 'refused')


def test_bounds_of_a_zero_emissivity_surface_are_finite():
    from thermal_piml_ros.physics.physical_bounds import check_loads
    sc = plate_spacecraft(emissivity=0.0)                    # used to divide by zero
    b = physical_bounds(sc)
    assert np.isfinite(b.max_k) and np.all(np.isfinite(b.max_loads_w) & (b.max_loads_w > 0))
    check_loads('loads', np.full(sc.n_dense, 0.1), sc)


class _FakeModel:
    def __init__(self, value):
        self.value = value

    def predict(self, T0, Q, h):
        from thermal_piml_ros.models.base import Prediction
        return Prediction('hf', np.full(len(T0), self.value), (4,), 0.0)


class _FakeModels:
    def __init__(self, sc, value):
        self.physics = type('P', (), {'sc': sc, 'check_dense': staticmethod(
            lambda name, x, kelvin: check_dense(name, x, sc.n_dense, kelvin=kelvin))})()
        self.value = value

    def get(self, name):
        if name != 'hf':
            raise ValueError(f'unknown model {name!r}')
        return _FakeModel(self.value), ''

    def in_use(self, name):
        return name


def _serve(models, **kw):
    from thermal_piml_ros.estimation.prediction_service import run_prediction
    n = models.physics.sc.n_dense
    base = {'model': 'hf', 'horizon_s': 10.0, 'initial_temperatures_k': [280.0] * n,
            'loads_w': [0.1] * n, 'beta_deg': 0.0, 'orbit_angle_deg': 0.0, 'default_model': 'hf',
            'default_horizon_s': 50.0, 'current_estimate': lambda: np.full(n, 280.0),
            'orbit_loads': lambda b, a: (np.zeros(n), False)}
    base.update(kw)
    return run_prediction(models, **base)


def test_the_service_uses_the_same_input_and_output_checks():
    sc = plate_spacecraft()
    n = sc.n_dense
    assert _serve(_FakeModels(sc, 281.0)).temperatures_k[0] == 281.0
    refused(lambda: _serve(_FakeModels(sc, np.nan)), 'model hf output', 'non-finite')
    refused(lambda: _serve(_FakeModels(sc, -1.0)), 'model hf output', 'negative kelvin')
    refused(lambda: _serve(_FakeModels(sc, 281.0), loads_w=[1e12] * n), 'loads_w',
            'physical bound')
    refused(lambda: _serve(_FakeModels(sc, 281.0), initial_temperatures_k=[1e6] * n),
            'initial_temperatures_k', 'non-physical')
    refused(lambda: _serve(_FakeModels(sc, 281.0), current_estimate=lambda: np.full(n, -5.0),
                           initial_temperatures_k=[]), 'current estimate')
    msg = refused(lambda: _serve(_FakeModels(sc, 281.0), model='m' * 10000), 'model')
    assert len(msg) < 200
    refused(lambda: _serve(_FakeModels(sc, 281.0), horizon_s=10 ** 400), 'horizon_s')


def test_lf_from_absolute_zero_does_not_undershoot():
    """
    The cause: the cubic spline up-sampler undershoots a peaked coarse field's smallest value.

    The field has one hot corner; from 0 K the undershoot was below absolute zero.
    """
    from thermal_piml_ros.physics.embedded_model import dense_output
    from thermal_piml_ros.physics.resampling import upsampler
    sc = plate_spacecraft(dense=8)
    nod = (3,)
    Tc = np.zeros(9)
    Tc[0] = 5.0                                              # one heated corner, rest at 0 K
    assert (Tc @ upsampler(sc, nod).T).min() < -0.05         # the spline's undershoot
    out = dense_output(sc, nod, np.zeros(sc.n_dense), np.zeros(9), Tc)
    assert out.min() >= 0.0
    np.testing.assert_allclose(out.max(), (Tc @ upsampler(sc, nod).T).max())


# ----------------------------------------------------------------------------- bags, datasets

def _small_bag(path):
    from thermal_piml_ros.training import bags
    rng = np.random.default_rng(0)
    rec = bags.OrbitRecording(
        time_s=np.arange(4) * 60.0, temperatures_k=250 + 50 * rng.random((4, 6)),
        loads_w=rng.random((4, 6)), orbit_angle_deg=np.arange(4) * 90.0,
        eclipse=np.zeros(4, bool), orbit_number=1, beta_deg=10.0, surface_names=['a', 'b'],
        nodalization=[2, 2])
    bags.write_orbit_bag(path, rec, storage='mcap')
    return rec


def test_a_bag_directory_without_metadata_is_an_error(tmp_path):
    from thermal_piml_ros.training import bags
    _small_bag(tmp_path / 'bags' / 'orbit_000')
    shutil.copytree(tmp_path / 'bags' / 'orbit_000', tmp_path / 'bags' / 'orbit_001')
    assert len(bags.list_bags(tmp_path / 'bags')) == 2
    (tmp_path / 'bags' / 'orbit_001' / 'metadata.yaml').unlink()
    refused(lambda: bags.list_bags(tmp_path / 'bags'), 'orbit_001', 'no metadata.yaml')
    meta = tmp_path / 'bags' / 'orbit_000' / 'metadata.yaml'
    meta.write_text(yaml.safe_dump({'rosbag2_bagfile_information': {'version': 8}}))
    refused(lambda: bags.read_orbit_bag(meta.parent), 'metadata.yaml is corrupt')


def test_a_flipped_payload_byte_is_detected(tmp_path):
    from thermal_piml_ros.training import bags
    rec = _small_bag(tmp_path / 'bag')
    f = next((tmp_path / 'bag').glob('*.mcap'))
    raw = bytearray(f.read_bytes())
    at = raw.find(np.float64(rec.temperatures_k[1, 2]).tobytes())
    assert at > 0
    raw[at] ^= 0x01                                          # the lowest mantissa bit
    f.write_bytes(bytes(raw))
    refused(lambda: bags.read_orbit_bag(tmp_path / 'bag'), 'corrupt', 'SHA-256')


def _td_dir(tmp_path, name='orbit_001_beta_45.00.csv', edit=None):
    d = tmp_path / 'td'
    d.mkdir(parents=True)
    shutil.copy(TD_FIXTURES / 'node_map.yaml', d / 'node_map.yaml')
    text = (TD_FIXTURES / 'basic.csv').read_text()
    if edit:
        text = edit(text)
    (d / name).write_text(text)
    return d


def test_dataset_values_out_of_physical_range_name_file_row_and_column(tmp_path, td_sc):
    from thermal_piml_ros.training.dataset_builder import td_samples, td_source

    def hot(text):
        lines = text.splitlines()
        cells = lines[2].split(',')
        cells[3] = '1e6'                                     # PANEL.T3, second data row
        lines[2] = ','.join(cells)
        return '\n'.join(lines) + '\n'
    d = _td_dir(tmp_path, edit=hot)
    src = td_source(d)
    refused(lambda: td_samples(src, td_sc, 60.0, 60.0), 'orbit_001_beta_45.00.csv', 'row 2',
            "'PANEL.T3'", '1e+06 C', 'physical bounds')
    d2 = _td_dir(tmp_path / 'b', name='orbit_001_beta_1000.csv')
    refused(lambda: td_source(d2), 'beta', '[-90, 90]')
    assert len(td_samples(td_source(_td_dir(tmp_path / 'c')), td_sc, 60.0, 60.0)) > 0


def test_td_csv_is_refused_by_size_before_reading(tmp_path, monkeypatch):
    from thermal_piml_ros.training import td_csv
    monkeypatch.setattr(td_csv, 'MAX_CSV_BYTES', 1000)
    f = tmp_path / 'big.csv'
    f.write_text('Times,A.T1\n' + '0,1\n' * 600)
    refused(lambda: td_csv.read_td_csv(f), str(f), 'larger than the maximum')


def test_compare_sources_titles_a_real_export_as_such():
    from thermal_piml_ros.cli.compare_cmd import TITLE, title
    assert title({'synthetic_td': True}) == TITLE and 'synthetic' in TITLE
    assert 'synthetic' not in title({'synthetic_td': False}) and 'Thermal Desktop' in title({})


def test_overflow_messages_are_readable():
    assert one_line(OverflowError(34, 'Numerical result out of range')) == \
        'numerical overflow: Numerical result out of range'


def test_cli_gives_one_line_for_a_dev_zero_spacecraft(tmp_path):
    case = tmp_path / 'case.json'
    case.write_text(json.dumps({'spacecraft': '/dev/zero', 'initial_temperatures_K': [1.0],
                                'loads_W': [0.0]}))
    r = run_cli('predict', case, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert '/dev/zero' in r.stderr and 'not a regular file' in r.stderr


def test_a_huge_argument_is_not_echoed_back(capsys):
    """A 10 kB --model value gets one short line (argparse would echo it in full)."""
    with pytest.raises(SystemExit) as exc:
        main(['predict', 'case.json', '--model', 'x' * 10000])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err[-1]) < 400 and 'invalid choice' in err[-1]
