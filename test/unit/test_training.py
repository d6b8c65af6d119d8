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

"""Training on a tiny preset: steps, checkpoint, interrupt + resume, evaluate JSON, refusals."""
import json
import pathlib

from helpers import modified_default, no_radiation_physics
import numpy as np
import pytest
from thermal_piml_ros.cli.main import main as cli_main
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.models.checkpoints import (CheckpointError, load_checkpoint, read_checkpoint,
                                                 save_checkpoint)
from thermal_piml_ros.models.registry import create_model, load_learned_model
from thermal_piml_ros.training.dataset_format import save_dataset
from thermal_piml_ros.training.evaluation.evaluate import evaluate
from thermal_piml_ros.training.synthetic_samples import analytic_dataset
from thermal_piml_ros.training.train import train_model
from thermal_piml_ros.training.train_settings import settings_for
import torch

HORIZON_KEYS = ('mae_K', 'rmse_K', 'mae_by_surface_K', 'median_nodes', 'ms_per_sample')


@pytest.fixture(scope='module')
def physics():
    return no_radiation_physics()


@pytest.fixture(scope='module')
def dataset(physics):
    return analytic_dataset(physics, n_orbits=4, samples_per_orbit=8, sources=('python', 'td'))


@pytest.fixture(scope='module')
def trained(physics, dataset, tmp_path_factory):
    d = tmp_path_factory.mktemp('models')
    out = {}
    for model, source in (('piml-a', 'python'), ('piml-as', 'td'), ('ann', 'python')):
        s = settings_for(model, 'tiny', source=source)
        res = train_model(dataset, physics, s, d / f'{model}.pt', progress=False)
        assert res.path.exists() and np.isfinite(res.best_val_loss)
        out[model] = res.path
    return out


def test_checkpoint_holds_the_training_state_and_loads_into_a_model(physics, dataset, trained):
    for model, path in trained.items():
        ckpt = read_checkpoint(path)
        for key in ('model_state', 'config', 'optimizer_state', 'step', 'best_val_loss',
                    'spacecraft_sha256', 'source', 'scheduler_state', 'epoch'):
            assert key in ckpt, (model, key)
        assert ckpt['model'] == model
        assert ckpt['spacecraft_sha256'] == physics.sc.sha256
        assert path.stat().st_size < 5e6
        m = load_learned_model(model, physics, path)
        pred = m.predict(np.full(830, 290.0), np.zeros(830))
        assert pred.temperatures_K.shape == (830,) and np.all(np.isfinite(pred.temperatures_K))
        if model != 'ann':
            lim = physics.sc.node_limits
            assert all(lim.min <= n <= lim.max for n in pred.nodalization)
            # the physics floor's score, fitted on the source's training split (even orbits)
            tr = dataset.by_source(ckpt['source']).split('train')
            assert m.novelty is not None and m.novelty.n_fit == len(tr)
            assert np.max(m.novelty.score(tr.T0, tr.Q)) < 1e-6 * m.novelty.threshold
            # and its refinement, fitted there too: the training loads refine nothing
            assert m.refinement is not None and m.refinement.n_fit == len(tr)
            assert not m.refinement.refine(tr.Q)[1].any()
        else:
            assert 'novelty' not in ckpt and 'floor_refinement' not in ckpt


def test_interrupted_training_resumes_from_its_last_checkpoint(physics, dataset, tmp_path):
    out = tmp_path / 'piml_a.pt'
    s = settings_for('piml-a', 'tiny', epochs=3)
    steps_per_epoch = None

    def stop(step):
        if step == steps_per_epoch + 1:        # inside the second epoch
            raise KeyboardInterrupt

    from thermal_piml_ros.training.train import train_val_split
    train, _ = train_val_split(dataset.by_source('python'), s)
    steps_per_epoch = len(train) // s.batch_size
    with pytest.raises(KeyboardInterrupt):
        train_model(dataset, physics, s, out, progress=False, on_step=stop)
    first = read_checkpoint(out)                # written after epoch 0, intact
    assert first['epoch'] == 0 and first['step'] == steps_per_epoch
    res = train_model(dataset, physics, s, out, resume=True, progress=False)
    assert res.epochs_run == 2                  # epochs 1 and 2 only
    assert res.steps == 3 * steps_per_epoch
    final = read_checkpoint(out)
    assert final['best_val_loss'] <= first['best_val_loss']
    # an uninterrupted run with the same seed ends with the same weights where it saved
    out2 = tmp_path / 'piml_a_straight.pt'
    train_model(dataset, physics, s, out2, progress=False)
    straight = read_checkpoint(out2)
    if straight['step'] == final['step']:
        for k, v in straight['model_state'].items():
            assert torch.allclose(v, final['model_state'][k], atol=1e-6), k


def test_evaluate_writes_metrics_json_for_every_model(physics, dataset, trained, tmp_path):
    path = tmp_path / 'ds.npz'
    save_dataset(path, dataset)
    js = tmp_path / 'metrics.json'
    ckpts = {'piml-a': trained['piml-a'], 'piml-as': trained['piml-as'], 'ann': trained['ann']}
    out = evaluate(physics, dataset, str(path), sources=['python'], checkpoints=ckpts,
                   json_path=js, rollout=False, ood=False)
    data = json.loads(js.read_text())
    assert {'models', 'samples', 'dataset'} <= set(data)
    assert set(data['models']) == {'piml-a', 'piml-as', 'ann', 'hf', 'lf', 'persistence'}
    for name, m in data['models'].items():
        assert set(HORIZON_KEYS) <= set(m), name
        assert set(m['mae_by_surface_K']) == set(physics.sc.surface_names)
    assert data['samples'] == int((dataset.orbit % 2 == 1).sum() / 2)
    assert data['models']['hf']['mae_K'] < 1e-9
    assert out['models']['lf']['median_nodes'] == 81


def test_train_command_writes_a_checkpoint_and_refuses_a_missing_dataset(dataset, tmp_path,
                                                                         capsys):
    path = tmp_path / 'ds.npz'
    save_dataset(path, dataset)
    out = tmp_path / 'ann.pt'
    rc = cli_main(['train', '--model', 'ann', '--dataset', str(path), '--preset', 'tiny',
                   '--out', str(out), '--no-progress', '--epochs', '1'])
    assert rc == 0 and out.exists()
    assert 'best validation loss' in capsys.readouterr().out
    rc = cli_main(['train', '--model', 'ann', '--dataset', str(tmp_path / 'missing.npz'),
                   '--preset', 'tiny', '--out', str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and 'not found' in err and len(err.splitlines()) == 1


def _one_line_refusal(fn, *words):
    with pytest.raises(CheckpointError) as info:
        fn()
    msg = str(info.value)
    assert len(msg.splitlines()) == 1, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_bad_checkpoints_are_refused_in_one_line(physics, trained, tmp_path):
    src = pathlib.Path(trained['piml-a'])
    raw = src.read_bytes()
    truncated = tmp_path / 'truncated.pt'
    truncated.write_bytes(raw[:len(raw) // 2])
    _one_line_refusal(lambda: load_learned_model('piml-a', physics, truncated), 'truncated')
    garbage = tmp_path / 'garbage.pt'
    garbage.write_bytes(b'not a checkpoint at all')
    _one_line_refusal(lambda: load_learned_model('piml-a', physics, garbage), 'truncated')
    _one_line_refusal(lambda: load_learned_model('piml-a', physics, tmp_path / 'nope.pt'),
                      'not found')

    other = modified_default(name='other_sat', solver={'dt': 0.05})
    _one_line_refusal(lambda: load_checkpoint(src, other, 'piml-a'), 'spacecraft', 'other_sat')

    ckpt = read_checkpoint(src)
    state = dict(ckpt['model_state'])
    key = next(k for k in state if k.endswith('weight'))
    state[key] = torch.zeros(state[key].shape[0] + 1, state[key].shape[1])
    bad = tmp_path / 'shapes.pt'
    save_checkpoint(bad, dict(ckpt, model_state=state))
    _one_line_refusal(lambda: load_learned_model('piml-a', physics, bad), 'wrong shapes')
    _one_line_refusal(lambda: load_learned_model('piml-as', physics, src), 'piml-a model')
    lim = physics.sc.node_limits
    odd = tmp_path / 'nodalizations.pt'
    save_checkpoint(odd, dict(ckpt, nodalizations=[[lim.max + 1] * len(physics.sc.surfaces)]))
    _one_line_refusal(lambda: load_learned_model('piml-a', physics, odd), 'bad nodalizations')


def test_checkpoint_records_chosen_nodalizations_and_warm_up_builds_them(physics, dataset,
                                                                         trained):
    """
    The catalogue holds the nodalizations the saved network picks; warm_up assembles them.

    Exactly the rounded nodalizations it picks on its training split, most frequent first;
    warm_up assembles their networks.
    """
    from collections import Counter

    from thermal_piml_ros.training.train import train_val_split
    ckpt = read_checkpoint(trained['piml-a'])
    nods, counts = ckpt['nodalizations'], ckpt['nodalization_counts']
    m = load_learned_model('piml-a', physics, trained['piml-a'])
    train, _ = train_val_split(dataset.by_source('python'), settings_for('piml-a', 'tiny'))
    chosen, _ = m.choose(train.T0, train.Q)
    expect = Counter(tuple(int(n) for n in row) for row in chosen)
    assert {tuple(n) for n in nods} == set(expect) and sum(counts) == len(train)
    assert [expect[tuple(n)] for n in nods] == counts and counts == sorted(counts, reverse=True)
    assert m.nodalizations == [tuple(n) for n in nods]
    physics.padded_network.cache_clear()
    m.warm_up()
    hits = physics.padded_network.cache_info().hits
    for nod in m.nodalizations:
        physics.padded_network(nod)
    assert physics.padded_network.cache_info().hits == hits + len(m.nodalizations)


def test_predict_cli_refuses_bad_checkpoint_in_one_line(tmp_path, capsys):
    bad = tmp_path / 'bad.pt'
    bad.write_bytes(b'\x00' * 100)
    case = tmp_path / 'case.json'
    case.write_text(json.dumps({'initial_temperatures_K': [290.0] * 830,
                                'loads_W': [0.0] * 830}))
    rc = cli_main(['predict', str(case), '--model', 'piml-a', '--checkpoint', str(bad)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and 'checkpoint' in err


def test_create_model_uses_learned_loader(physics, trained):
    m = create_model('piml-as', physics, checkpoint=trained['piml-as'])
    assert m.name == 'piml-as'
    T, nods = m.predict_batch(np.full((3, 830), 290.0), np.zeros((3, 830)))
    assert T.shape == (3, 830) and len(nods) == 3


def test_featurizer_matches_resampling(physics):
    """The representation-residual features equal x - U_n L_n x built from resampling."""
    from thermal_piml_ros.models.transfer_net import LOG_FLOOR, Featurizer, default_config
    from thermal_piml_ros.physics.resampling import (load_downsampler, temperature_downsampler,
                                                     upsampler)
    sc = physics.sc
    cfg = default_config(sc)
    f = Featurizer(sc, cfg)
    rng = np.random.default_rng(1)
    T0, Q = rng.normal(290, 5, (2, sc.n_dense)), rng.random((2, sc.n_dense))
    feats = f(T0, Q)
    assert feats.shape == (2, cfg.n_features)
    S, K = len(sc.surfaces), len(f.candidates)
    base = sc.n_dense + 4 * S
    for s in (0, 5, 8):
        sl = sc.dense_slices()[s]
        for k, n in enumerate(f.candidates):
            nod = list(sc.dense_nodalization)
            nod[s] = n
            nod = tuple(nod)
            M = upsampler(sc, nod) @ temperature_downsampler(sc, nod)
            W = load_downsampler(sc, nod)
            Mq = upsampler(sc, nod) @ (W / W.sum(axis=1, keepdims=True))
            rt = np.sqrt(np.mean(((T0 - T0 @ M.T)[:, sl]) ** 2, axis=1))
            rq = np.sqrt(np.mean(((Q - Q @ Mq.T)[:, sl]) ** 2, axis=1))
            assert np.allclose(feats[:, base + s * K + k], np.log10(rt + LOG_FLOOR))
            assert np.allclose(feats[:, base + S * K + s * K + k], np.log10(rq + LOG_FLOOR))


def test_ann_refuses_other_horizons_and_piml_a_at_zero_horizon_is_identity(physics,
                                                                           trained):
    m = load_learned_model('ann', physics, trained['ann'])
    m.warm_up()
    with pytest.raises(ValueError, match='50 s ahead only'):
        m.predict(np.full(830, 290.0), np.zeros(830), horizon_s=10.0)
    p = create_model('piml-a', physics, checkpoint=trained['piml-a'])
    p.warm_up()
    out = p.predict(np.full(830, 290.0), np.zeros(830), horizon_s=0.0)
    assert np.allclose(out.temperatures_K, 290.0)
    assert p.last_nodes == physics.sc.node_total(out.nodalization)


def test_piml_as_shift_is_bounded_far_outside_the_training_data():
    from thermal_piml_ros.common.paths import shipped
    path = shipped('models', 'piml_as.pt')
    if not path.exists():
        pytest.skip('no shipped piml_as.pt')
    ckpt, net = load_checkpoint(path, load_spacecraft(), 'piml-as')
    feats = torch.full((2, net.cfg.n_features), 1e6, dtype=torch.float64)
    feats[1] = -1e6
    with torch.no_grad():
        nodes, shift = net(feats)
    assert torch.all(shift.abs() <= net.cfg.shift_max_K)
    assert torch.all((nodes >= net.cfg.n_min) & (nodes <= net.cfg.n_max))
