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
generate + reference + dataset end to end on a small spacecraft.

The Dask and process-pool paths give the same samples as the local path; bad inputs get
one line and no output file.
"""
import json
import pathlib
import shutil

from helpers import run_cli
from helpers import TD_SPACECRAFT as FIX_SC
import numpy as np
import pytest
from thermal_piml_ros.training import bags
from thermal_piml_ros.training.dataset_format import load_dataset
from thermal_piml_ros.training.td_csv import read_td_csv, to_kelvin
import yaml

CADENCE = 600


def ok(result):
    assert result.returncode == 0, result.stderr[-2000:]
    return result


@pytest.fixture(scope='module')
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp('data')
    common = ('--spacecraft', FIX_SC, '--orbits', 3, '--cadence', CADENCE)
    ok(run_cli('generate', *common, '--out', d / 'bags', '--workers', 1))
    ok(run_cli('reference', *common, '--out', d / 'td', '--workers', 1))
    r = ok(run_cli('dataset', '--spacecraft', FIX_SC, '--bags', d / 'bags', '--td', d / 'td',
                   '--out', d / 'ds.npz', '--cadence', CADENCE))
    assert 'synthetic TD-format dataset' in r.stdout
    return d


def test_dataset_holds_both_sources_split_by_orbit_with_metadata(data, td_sc):
    ds = load_dataset(data / 'ds.npz')
    m = ds.meta
    assert m['spacecraft_sha256'] == td_sc.sha256 and m['horizon_s'] == 50.0
    assert m['sources'] == ['python', 'td'] and m['synthetic_td'] is True
    assert m['created_by'].startswith('thermal-piml dataset --spacecraft')
    assert 'synthetic TD-format dataset' in m['td_note']
    assert m['surface_names'] == td_sc.surface_names and m['n_dense'] == td_sc.n_dense
    assert ds.T0.shape == ds.Q.shape == ds.T_target.shape == (len(ds), td_sc.n_dense)
    assert set(ds.orbit.tolist()) == {0, 1, 2}
    np.testing.assert_allclose(np.unique(ds.beta_deg), [0.0, 45.0, 90.0])
    train, test = ds.split('train'), ds.split('test')
    assert set(train.orbit.tolist()) == {0, 2} and set(test.orbit.tolist()) == {1}
    for src in ('python', 'td'):
        part = ds.by_source(src)
        assert len(part) > 10 and np.all(np.isfinite(part.T_target))
        assert np.all(part.T_target > 0) and np.all(part.Q >= 0)
        assert np.all((part.orbit_angle_deg >= 0) & (part.orbit_angle_deg < 360))
    # nothing but the file itself in the output directory (atomic write)
    assert sorted(p.name for p in data.iterdir()) == ['bags', 'ds.npz', 'td']


def test_bag_targets_are_hf_runs(data, td_sc):
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    ds = load_dataset(data / 'ds.npz').by_source('python')
    hf = PhysicsSolver(td_sc)
    idx = [0, len(ds) // 2, len(ds) - 1]
    want = hf.solve(ds.T0[idx], ds.Q[idx], td_sc.dense_nodalization, horizon_s=50.0,
                    layout='fixed')
    # float32 radiation matrix: batch size changes the summation order (~1e-8 K)
    np.testing.assert_allclose(ds.T_target[idx], want, rtol=0, atol=1e-6)
    rec = bags.read_orbit_bag(data / 'bags' / 'orbit_001_beta_45.00')
    first = np.flatnonzero(ds.orbit == 1)[0]
    np.testing.assert_array_equal(ds.T0[first], rec.temperatures_k[0])
    np.testing.assert_array_equal(ds.Q[first], rec.loads_w[0])


def test_td_targets_are_the_exports_rows(data, td_sc):
    ds = load_dataset(data / 'ds.npz').by_source('td')
    manifest = yaml.safe_load((data / 'td' / 'cases.yaml').read_text())
    assert manifest['synthetic'] is True and 'synthetic TD-format dataset' in manifest['note']
    case = manifest['cases'][1]
    export = read_td_csv(data / 'td' / case['file'])
    t = export.times_s
    sel = np.flatnonzero(ds.orbit == case['orbit'])
    assert np.allclose(np.diff(ds.time_s[sel]), CADENCE)
    k = sel[2]
    s = ds.time_s[k]
    row0, row1 = int(np.flatnonzero(t == s)[0]), int(np.flatnonzero(t == s + 50.0)[0])
    col = f'{td_sc.surface_names[0].upper()}.T11'
    assert ds.T0[k, 0] == pytest.approx(float(to_kelvin(export.values[col][row0], 'C')),
                                        abs=1e-9)
    assert ds.T_target[k, 0] == pytest.approx(float(to_kelvin(export.values[col][row1], 'C')),
                                              abs=1e-9)
    assert ds.Q[k, 0] == pytest.approx(export.values[col.replace('.T', '.Q')][row0])
    assert export.values['SPACE.T1'][0] == pytest.approx(2.7 - 273.15)
    assert 'synthetic TD-format dataset' in export.values['case'][0]
    assert 'synthetic TD-format dataset' in (data / 'td' / 'node_map.yaml').read_text()
    assert 'synthetic TD-format dataset' in (data / 'td' / 'README.txt').read_text()


def test_td_without_q_columns_uses_orbit_loads(data, td_sc, tmp_path):
    td = tmp_path / 'td'
    shutil.copytree(data / 'td', td)
    from thermal_piml_ros.training.td_csv import TDExport, write_td_csv
    for f in td.glob('*.csv'):
        e = read_td_csv(f)
        cols = [c for c in e.columns if '.Q' not in c]
        write_td_csv(f, TDExport(columns=cols, values={c: e.values[c] for c in cols}))
    ok(run_cli('dataset', '--spacecraft', FIX_SC, '--td', td, '--out', tmp_path / 'noq.npz',
               '--cadence', CADENCE))
    a = load_dataset(data / 'ds.npz').by_source('td')
    b = load_dataset(tmp_path / 'noq.npz')
    np.testing.assert_array_equal(a.T_target, b.T_target)
    np.testing.assert_allclose(a.Q, b.Q, rtol=1e-6, atol=1e-9)     # same loads, via the orbit


def same_bags(dir_a, dir_b, atol=0.0):
    names = [p.name for p in bags.list_bags(dir_a)]
    assert names == [p.name for p in bags.list_bags(dir_b)] and names
    for name in names:
        a, b = bags.read_orbit_bag(dir_a / name), bags.read_orbit_bag(dir_b / name)
        for field in ('time_s', 'temperatures_k', 'loads_w', 'orbit_angle_deg', 'eclipse'):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0,
                                       atol=atol, err_msg=f'{name}: {field}')


def same_samples(file_a, file_b, atol=0.0):
    a, b = load_dataset(file_a), load_dataset(file_b)
    assert len(a) == len(b) > 0
    for field in ('T0', 'Q', 'T_target', 'beta_deg', 'orbit_angle_deg', 'time_s'):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=atol,
                                   err_msg=field)
    np.testing.assert_array_equal(a.orbit, b.orbit)
    np.testing.assert_array_equal(a.source, b.source)


def test_dask_path_gives_the_same_samples(data, tmp_path):
    from distributed import LocalCluster
    with LocalCluster(processes=False, n_workers=1, threads_per_worker=1, protocol='tcp',
                      host='127.0.0.1', dashboard_address=None) as cluster:
        r = ok(run_cli('generate', '--spacecraft', FIX_SC, '--orbits', 3, '--cadence', CADENCE,
                       '--out', tmp_path / 'bags', '--dask-scheduler', cluster.scheduler_address))
    assert 'generate: 3 orbit bag(s)' in r.stdout
    manifest = json.loads((tmp_path / 'bags' / 'generate.json').read_text())
    assert manifest['workers'].startswith('dask tcp://127.0.0.1')
    same_bags(data / 'bags', tmp_path / 'bags')
    ok(run_cli('dataset', '--spacecraft', FIX_SC, '--bags', tmp_path / 'bags', '--out',
               tmp_path / 'dask.npz', '--cadence', CADENCE))
    ok(run_cli('dataset', '--spacecraft', FIX_SC, '--bags', data / 'bags', '--out',
               tmp_path / 'local.npz', '--cadence', CADENCE))
    same_samples(tmp_path / 'local.npz', tmp_path / 'dask.npz')


def test_process_pool_path_gives_the_same_bags(data, tmp_path):
    ok(run_cli('generate', '--spacecraft', FIX_SC, '--orbits', 3, '--cadence', CADENCE,
               '--out', tmp_path / 'bags', '--workers', 2, '--storage', 'sqlite3'))
    same_bags(data / 'bags', tmp_path / 'bags')


def test_unreachable_dask_scheduler_fails_in_one_line(tmp_path):
    r = run_cli('generate', '--spacecraft', FIX_SC, '--orbits', 1, '--out', tmp_path / 'b',
                '--dask-scheduler', 'tcp://127.0.0.1:9')
    assert r.returncode != 0
    assert len(r.stderr.strip().splitlines()) == 1 and 'cannot connect' in r.stderr


def test_unstable_spacecraft_refused_before_work(tmp_path):
    data = yaml.safe_load(FIX_SC.read_text())
    data['solver'].update(dt=250.0, horizon=500.0)
    bad = tmp_path / 'unstable.yaml'
    bad.write_text(yaml.safe_dump(data))
    r = run_cli('generate', '--spacecraft', bad, '--orbits', 2, '--out', tmp_path / 'b')
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and 'solver.dt' in lines[0], r.stderr
    assert not list((tmp_path / 'b').glob('orbit_*')) if (tmp_path / 'b').exists() else True


def rewrite_without(src: pathlib.Path, dst: pathlib.Path, topic: str) -> None:
    """Copy a bag leaving one topic out (rosbags Reader -> Writer)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    with Reader(src) as reader, Writer(dst, version=8,
                                       storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for c in reader.connections:
            if c.topic != topic:
                conns[c.id] = writer.add_connection(c.topic, c.msgtype,
                                                    typestore=bags.typestore())
        for c, ts, raw in reader.messages():
            if c.id in conns:
                writer.write(conns[c.id], ts, raw)


def broken_bags(data, tmp, kind):
    d = tmp / kind
    shutil.copytree(data / 'bags', d)
    bag = d / 'orbit_001_beta_45.00'
    if kind == 'missing_topic':
        shutil.rmtree(bag)
        rewrite_without(data / 'bags' / bag.name, bag, bags.TOPIC_LOADS)
    else:
        f = next(bag.glob('*.mcap'))
        size = f.stat().st_size
        f.write_bytes(f.read_bytes()[: size // 2] if kind == 'truncated'
                      else b'\x89MCAP0\r\n' + bytes(range(256)) * (size // 256))
    return ['--bags', d]


def broken_td(data, tmp, kind):
    d = tmp / kind
    shutil.copytree(data / 'td', d)
    if kind == 'node_map_short':
        lines = (d / 'node_map.yaml').read_text().splitlines()
        (d / 'node_map.yaml').write_text('\n'.join(lines[:-2]) + '\n')
    else:
        (d / 'orbit_001_beta_45.00.csv').write_text('')
    return ['--td', d]


@pytest.mark.parametrize('kind,make,words', [
    ('missing_topic', broken_bags, 'topic /thermal/loads missing'),
    ('truncated', broken_bags, 'corrupt or truncated'),
    ('corrupt', broken_bags, 'corrupt or truncated'),
    ('node_map_short', broken_td, 'does not cover 2 of 12 dense nodes'),
    ('empty_csv', broken_td, 'empty CSV'),
])
def test_bad_input_one_line_and_no_output(data, tmp_path, kind, make, words):
    out = tmp_path / 'out' / 'ds.npz'
    r = run_cli('dataset', '--spacecraft', FIX_SC, *make(data, tmp_path, kind), '--out', out)
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith('thermal-piml dataset: error:') and words in lines[0], lines[0]
    assert not out.exists()
    assert not out.parent.exists() or not list(out.parent.iterdir())


def test_compare_sources_writes_plot_and_per_surface_errors(data, tmp_path):
    png, js = tmp_path / 'cmp.png', tmp_path / 'cmp.json'
    r = ok(run_cli('compare-sources', '--spacecraft', FIX_SC, '--dataset', data / 'ds.npz',
                   '--plot', png, '--json', js))
    assert 'synthetic TD-format dataset' in r.stdout and '| panel |' in r.stdout
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    res = json.loads(js.read_text())
    assert set(res['surfaces']) == {'panel', 'boom'}
    for row in res['surfaces'].values():
        assert row['mae_K'] >= abs(row['mean_offset_K'])
        assert row['mae_K'] < row['persistence_mae_K'] + 1.0


@pytest.mark.parametrize('command', ['generate', 'reference', 'dataset'])
def test_default_preset_sets_every_option_of_the_data_commands(command):
    import importlib

    from thermal_piml_ros.training.presets import load_preset, preset_options
    options = importlib.import_module(f'thermal_piml_ros.cli.{command}_cmd').OPTIONS
    default = load_preset('default')[command]
    assert set(default) == set(options)
    assert all(default[k] is not None for k in options)
    quick = load_preset('quick').get(command, {})
    assert set(quick) <= set(options)
    assert str(quick.get('out', 'data/quick/')).startswith('data/quick/')
    assert preset_options(command, quick=True) == {**default, **quick}


@pytest.mark.parametrize('command,option,key', [('generate', '--orbits', 'orbits'),
                                                ('reference', '--refine', 'refine'),
                                                ('dataset', '--td', 'td')])
def test_help_shows_the_default_preset_value(command, option, key, monkeypatch, capsys):
    from thermal_piml_ros.cli.main import build_parser
    from thermal_piml_ros.training import presets
    real = presets.load_preset

    def changed(name):
        data = real(name)
        if name == 'default':
            data[command][key] = 'PRESET-VALUE-7'
        return data
    monkeypatch.setattr(presets, 'load_preset', changed)
    with pytest.raises(SystemExit):
        build_parser(only=command).parse_args([command, '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    assert f'{option}' in text and '(default: PRESET-VALUE-7' in text


def test_a_broken_preset_file_is_refused_in_one_line(tmp_path, monkeypatch):
    from thermal_piml_ros.training import presets
    (tmp_path / 'default.yaml').write_text('generate: [unclosed')
    monkeypatch.setattr(presets, 'PRESET_DIR', tmp_path)
    with pytest.raises(ValueError, match='not valid YAML'):
        presets.load_preset('default')
    with pytest.raises(ValueError, match='preset .*missing.yaml'):
        presets.load_preset('missing')
