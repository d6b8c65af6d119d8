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
Sensor readings as ground truth: a recording of 20 thermistors -> dataset -> calibrate.

The recording is an HF rollout of two plates whose emissivity is 0.70 (the file says
0.80), read by 20 of the 50 dense nodes' sensors, each at its own rate, with the node's
topics under /sat1; the sensor table maps the sensor frames (by index and by position).
"""
from __future__ import annotations

import json

from helpers import jointed_plates_data, run_cli
import numpy as np
import pytest
from thermal_piml_ros.cli.main import main
from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.spacecraft_parser import parse_spacecraft
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.training import bags
from thermal_piml_ros.training.dataset_format import load_dataset
import yaml

NS = '/sat1'
SENSORS = f'{NS}/thermal_estimator/measured_temperatures'
LOADS = f'{NS}/thermal_estimator/thermal_loads'
ORBIT = f'{NS}/thermal_estimator/orbit_state'
START_NS = 1_765_000_000_000_000_000
DURATION_S = 300
TRUE_EPS = 0.70


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    """(directory, the truth (seconds (T,), K (T, N)), the sensors' dense nodes)."""
    d = tmp_path_factory.mktemp('sensor_truth')
    (d / 'start.yaml').write_text(yaml.safe_dump(jointed_plates_data(0.80, dense=5)))
    truth = parse_spacecraft(jointed_plates_data(TRUE_EPS, dense=5))
    n = truth.n_dense
    Q = np.where(np.arange(n) < 25, 2.0, 0.5)              # W per node, per plate
    solver = PhysicsSolver(truth)
    T = [np.full(n, 330.0)]
    for _ in range(DURATION_S):                            # one state a second
        T.append(solver.solve(T[-1][None, :], Q[None, :], truth.dense_nodalization,
                              horizon_s=1.0, layout='fixed')[0])
    T = np.array(T)
    rng = np.random.default_rng(4)
    nodes = np.sort(rng.choice(n, 20, replace=False))
    mesh = dense_mesh(truth)
    names = [f'tc_{k:02d}' for k in range(len(nodes))]
    doc = {'names': names}
    for i, (name, node) in enumerate(zip(names, nodes)):
        surface = 'a' if node < 25 else 'b'
        doc[name] = ({'surface': surface, 'index': int(node % 25)} if i % 2 else
                     {'surface': surface, 'position_m': [float(x) for x in
                                                         mesh.positions[node]]})
    (d / 'sensors.yaml').write_text(yaml.safe_dump(
        {'/**': {'ros__parameters': {'sensors': doc}}}))
    store = bags.typestore()
    Temp, Loads, Orbit = (store.types[t] for t in (bags.TYPE_TEMPERATURE, bags.TYPE_LOADS,
                                                   bags.TYPE_ORBIT))
    types = {SENSORS: bags.TYPE_TEMPERATURE, LOADS: bags.TYPE_LOADS, ORBIT: bags.TYPE_ORBIT}
    with bags.open_bag_writer(d / 'bags' / 'run1') as w:
        conns = {t: w.add_connection(t, m, typestore=store) for t, m in types.items()}

        def put(topic, t_s, msg):
            ns = START_NS + int(t_s * 1e9)
            w.write(conns[topic], ns + 3_000_000, store.serialize_cdr(msg, types[topic]))
        for t in range(DURATION_S + 1):
            stamp = START_NS + t * 10 ** 9
            for i, (name, node) in enumerate(zip(names, nodes)):
                period = 1 + i % 3                            # 1, 2 or 3 s, own phase
                if t % period == (i // 3) % period:
                    put(SENSORS, t, Temp(header=bags.header(stamp, name),
                                         temperature=T[t, node] - 273.15, variance=0.01))
            if t % 10 == 0:
                put(SENSORS, t, Temp(header=bags.header(stamp, 'tc_spare'), temperature=20.0,
                                     variance=0.0))
                put(ORBIT, t, Orbit(header=bags.header(stamp), orbit_number=4, beta_deg=10.0,
                                    orbit_angle_deg=float(t) / 10.0, in_eclipse=False))
            put(LOADS, t, Loads(header=bags.header(stamp), loads_w=Q))
    return d, (np.arange(DURATION_S + 1.0), T), nodes


def test_dataset_takes_truth_from_the_sensor_readings_nan_elsewhere(recording, tmp_path):
    d, (times, T), nodes = recording
    out = tmp_path / 'ds.npz'
    r = run_cli('dataset', '--spacecraft', d / 'start.yaml', '--bags', d / 'bags', '--topics',
                'node', '--namespace', NS, '--truth-sensors', SENSORS, '--sensor-table',
                d / 'sensors.yaml', '--cadence', 20, '--out', out)
    assert r.returncode == 0, r.stderr
    assert f'truth: sensor readings of {SENSORS} (20 sensors on a, b)' in r.stdout
    assert "readings of frames not in the sensor table ('tc_spare' (31))" in r.stdout
    with pytest.raises(ValueError, match='unobserved'):
        load_dataset(out)                                  # not for train / evaluate
    ds = load_dataset(out, unobserved=True)
    assert len(ds) == 13 and set(ds.source) == {'sensors'}
    both = np.isfinite(ds.T0) & np.isfinite(ds.T_target)
    assert np.array_equal(np.flatnonzero(both.any(axis=0)), nodes)
    assert both[1:].all(axis=0).sum() == 20              # (the first: before some readings)
    unseen = np.setdiff1d(np.arange(50), nodes)
    assert np.isnan(ds.T0[:, unseen]).all() and np.isnan(ds.T_target[:, unseen]).all()
    start = ds.time_s[0]
    for k, t in enumerate(ds.time_s - start):      # the first sample is at t = 0 s
        step = int(round(t))
        # readings 1-3 s apart, interpolated: the truth within the curvature over 3 s
        for got, want in ((ds.T0[k], T[step]), (ds.T_target[k], T[step + 50])):
            seen = np.isfinite(got)
            np.testing.assert_allclose(got[seen], want[seen], atol=2e-3)
    np.testing.assert_allclose(ds.Q, np.where(np.arange(50) < 25, 2.0, 0.5)[None, :].repeat(
        len(ds), 0))


def test_calibrate_from_thermistor_readings_recovers_the_emissivity(recording, tmp_path,
                                                                    capsys):
    d, _, nodes = recording
    js = tmp_path / 'report.json'
    rc = main(['calibrate', '--spacecraft', str(d / 'start.yaml'), '--bags', str(d / 'bags'),
               '--truth-sensors', SENSORS, '--sensor-table', str(d / 'sensors.yaml'),
               '--namespace', NS, '--cadence', '20', '--free', 'materials.m.emissivity',
               '--json', str(js)])
    assert rc == 0
    err = capsys.readouterr().err
    assert f'truth: sensor readings of {SENSORS} (20 sensors on a, b)' in err
    assert '20 of 50 nodes observed' in err
    report = json.loads(js.read_text())
    fitted = report['parameters']['materials.m.emissivity']['fitted']
    # unobserved initial nodes take their nearest observed neighbour's value (the plates
    # are near uniform per plate): the fit recovers the truth to well within 1 %
    assert fitted == pytest.approx(TRUE_EPS, rel=1e-2)
    assert report['fit']['after']['mae_K'] < 0.2 * report['fit']['before']['mae_K']


def test_sensor_truth_options_are_checked_in_one_line(recording, tmp_path, capsys):
    d, _, _ = recording
    for extra, text in ((['--sensor-table', str(d / 'sensors.yaml')], 'needs --truth-sensors'),
                        (['--truth-sensors', 'relative/topic'], 'absolute topic name'),
                        (['--truth-sensors', SENSORS, '--truth-topic', '/x'], 'excludes')):
        out = tmp_path / 'x.npz'
        r = run_cli('dataset', '--spacecraft', d / 'start.yaml', '--bags', d / 'bags',
                    '--topics', 'node', '--namespace', NS, '--out', out, *extra)
        assert r.returncode != 0 and text in r.stderr, (extra, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    rc = main(['calibrate', '--spacecraft', str(d / 'start.yaml'), '--dataset', 'x.npz',
               '--truth-sensors', SENSORS, '--free', 'materials.m.emissivity'])
    assert rc != 0 and 'need --bags' in capsys.readouterr().err
