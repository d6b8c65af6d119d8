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
`dataset --bags` from recordings of the live system.

Any topic names (options and the node's topic set), topics at different rates, any length
and start; every topic resampled onto the sample times (linear for temperatures and loads,
hold for the orbit state) with the largest gap enforced; one line per bag saying what was
not used; explicit ground truth.
"""

from helpers import run_cli
from helpers import TD_SPACECRAFT as FIX_SC
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from thermal_piml_ros.training import bags
from thermal_piml_ros.training import dataset_builder as db
from thermal_piml_ros.training.dataset_format import load_dataset

NS = '/sat1'
TRUTH = f'{NS}/sim/thermal_state'
LOADS = f'{NS}/thermal_estimator/thermal_loads'
ORBIT = f'{NS}/thermal_estimator/orbit_state'
ESTIMATE = f'{NS}/thermal_estimator/thermal_state'
RATES = {TRUTH: 30.0, LOADS: 20.0, ORBIT: 60.0, ESTIMATE: 10.0}
START_NS = 1_765_000_000_123_400_000        # any start (not an orbit start)
BETA = 20.0


# ----------------------------------------------------------------------------- resample

# message times at least 1 ms apart (messages closer than EXACT_S are one time)
times = st.lists(st.integers(-10**7, 10**7), min_size=1, max_size=30,
                 unique=True).map(lambda v: [x * 1e-3 for x in sorted(v)])


@settings(max_examples=60, deadline=None)
@given(times, st.lists(st.floats(-2e4, 2e4, allow_nan=False), min_size=1, max_size=20),
       st.floats(1.0, 5e3))
def test_linear_resampling_is_exact_on_messages_bounded_between_and_gap_limited(ts, t, gap):
    ts = np.array(ts)
    vals = np.column_stack([np.sin(ts / 100.0), 3.0 * ts])
    out, ok = db.resample(ts, vals, np.array(t), gap, 'linear')
    on, _ = db.resample(ts, vals, ts, gap, 'linear')
    np.testing.assert_array_equal(on, vals)                       # on a message: that message
    for k, tk in enumerate(t):
        after = np.flatnonzero(ts > tk + db.EXACT_S)
        before = np.flatnonzero(ts <= tk + db.EXACT_S)
        exact = before.size and abs(ts[before[-1]] - tk) <= db.EXACT_S
        inside = before.size and after.size and ts[after[0]] - ts[before[-1]] <= gap + db.EXACT_S
        assert ok[k] == bool(exact or inside)
        if ok[k] and not exact:
            a, b = before[-1], after[0]
            lo, hi = np.minimum(vals[a], vals[b]), np.maximum(vals[a], vals[b])
            assert np.all(out[k] >= lo - 1e-9) and np.all(out[k] <= hi + 1e-9)
            assert out[k, 1] == pytest.approx(3.0 * tk, rel=1e-9, abs=1e-6)   # linear: exact


@settings(max_examples=60, deadline=None)
@given(times, st.lists(st.floats(-2e4, 2e4, allow_nan=False), min_size=1, max_size=20),
       st.floats(1.0, 5e3))
def test_hold_takes_the_last_message_not_older_than_the_gap(ts, t, gap):
    ts = np.array(ts)
    vals = np.arange(len(ts), dtype=float)[:, None]
    out, ok = db.resample(ts, vals, np.array(t), gap, 'hold')
    for k, tk in enumerate(t):
        before = np.flatnonzero(ts <= tk + db.EXACT_S)
        assert ok[k] == bool(before.size and tk - ts[before[-1]] <= gap + db.EXACT_S)
        if ok[k]:
            assert out[k, 0] == before[-1]


@pytest.mark.parametrize('step,cadence,stride', [
    (59.8, 600.0, 10), (60.3, 60.0, 1), (20.0, 45.0, 2), (30.0, 100.0, 3)])
def test_truth_sample_times_take_every_round_cadence_over_spacing_record(step, cadence, stride):
    t = 17.0 + step * np.arange(200)
    picked = db.sample_times(t, t[3], t[150], cadence, 'truth')
    np.testing.assert_array_equal(picked, t[3:151:stride])
    grid = db.sample_times(t, t[3], t[150], cadence, 'grid')
    np.testing.assert_allclose(np.diff(grid), cadence)
    assert grid[0] == t[3] and grid[-1] <= t[150] < grid[-1] + cadence
    assert not len(db.sample_times(t, 5.0, 4.0, cadence, 'grid'))


# ----------------------------------------------------------------------------- a recording

def truth_k(sc, t):
    """Dense truth, linear in time (so linear interpolation is exact)."""
    return 280.0 + 0.002 * t + np.linspace(-3.0, 3.0, sc.n_dense)


def loads_w(sc, t):
    from thermal_piml_ros.physics.physical_bounds import physical_bounds
    return physical_bounds(sc).max_loads_w * (0.05 + 1e-6 * t)


def write_recording(path, sc, duration_s, drop=None, bad_value=False, storage='mcap'):
    """
    Write a recording of the live system; ``drop`` = (t0, t1) leaves a truth gap.

    Node topics under /sat1 at different rates, a simulator's truth, an unrelated topic.
    """
    from thermal_piml_ros.geometry.orbit import orbit_period_s
    store = bags.typestore()
    period = orbit_period_s(sc.environment)
    types = {TRUTH: bags.TYPE_STATE, ESTIMATE: bags.TYPE_STATE, LOADS: bags.TYPE_LOADS,
             ORBIT: bags.TYPE_ORBIT, '/rosout_like': 'std_msgs/msg/String'}
    events = sorted((k * RATES[topic], topic) for topic in RATES
                    for k in range(int(duration_s // RATES[topic]) + 1))
    with bags.open_bag_writer(path, storage) as w:
        conns = {t: w.add_connection(t, m, typestore=store) for t, m in types.items()}
        for t, topic in events:
            if topic == TRUTH and drop and drop[0] < t < drop[1]:
                continue
            ns = START_NS + int(round(t * 1e9))
            header = store.types['std_msgs/msg/Header'](
                stamp=store.types['builtin_interfaces/msg/Time'](sec=ns // 10**9,
                                                                 nanosec=ns % 10**9),
                frame_id='base_link')
            if topic in (TRUTH, ESTIMATE):
                T = truth_k(sc, t) + (0.5 if topic == ESTIMATE else 0.0)
                if bad_value and t > duration_s / 2:
                    T = T * 10
                msg = store.types[bags.TYPE_STATE](
                    header=header, model='sim', surface_names=sc.surface_names,
                    nodalization=np.asarray(sc.dense_nodalization, np.int32), temperatures_k=T,
                    surface_min_k=np.zeros(0), surface_max_k=np.zeros(0),
                    surface_mean_k=np.zeros(0))
            elif topic == LOADS:
                msg = store.types[bags.TYPE_LOADS](header=header, loads_w=loads_w(sc, t))
            else:
                msg = store.types[bags.TYPE_ORBIT](
                    header=header, orbit_number=int((t + 100.0) // period), beta_deg=BETA,
                    orbit_angle_deg=(360.0 * (t + 100.0) / period) % 360.0, in_eclipse=False)
            w.write(conns[topic], ns + 5_000_000, store.serialize_cdr(msg, types[topic]))
        w.write(conns['/rosout_like'], START_NS, store.serialize_cdr(
            store.types['std_msgs/msg/String'](data='x'), 'std_msgs/msg/String'))
    return period


@pytest.fixture(scope='module')
def recording(tmp_path_factory, td_sc):
    from thermal_piml_ros.geometry.orbit import orbit_period_s
    d = tmp_path_factory.mktemp('rec')
    duration = 2.2 * orbit_period_s(td_sc.environment)
    write_recording(d / 'bags' / 'run1', td_sc, duration)
    return d / 'bags', duration


def test_a_recording_is_resampled_onto_the_sample_times(recording, td_sc):
    bag_dir, duration = recording
    topics = db.bag_topics('node', NS, truth=TRUTH, max_gap_s=90.0)
    assert (topics.loads, topics.orbit) == (LOADS, ORBIT) and not topics.truth_is_estimate
    (part,) = db.read_bags(bag_dir, td_sc, topics, cadence_s=45.0)
    s = part.samples
    end = min(30.0 * (duration // 30.0), 20.0 * (duration // 20.0), 60.0 * (duration // 60.0)
              + 90.0)                          # the last time every topic can be evaluated
    assert len(s) == int(end // 45.0) + 1
    np.testing.assert_allclose(np.diff(s.time_s), 45.0)
    from thermal_piml_ros.geometry.orbit import orbit_period_s
    period = orbit_period_s(td_sc.environment)
    for k in range(len(s)):
        t = s.time_s[k]                             # the first sample is at the first message
        np.testing.assert_allclose(s.T0[k], truth_k(td_sc, t), rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.Q[k], loads_w(td_sc, t), rtol=1e-12)
        # the orbit state is held from the last message (every 60 s), its angle advanced
        # along the orbit and the orbit number counted on past 360 deg
        assert s.orbit[k] == int((t + 100.0) // period)
        assert s.orbit_angle_deg[k] == pytest.approx((360.0 * (t + 100.0) / period) % 360.0,
                                                     abs=1e-6)
    assert set(s.orbit.tolist()) == {0, 1, 2} and set(s.beta_deg.tolist()) == {BETA}
    assert part.note.startswith(f'bag {bag_dir / "run1"}: {len(s)} samples every 45 s')
    # on the truth's own messages instead: 30 s messages, ~50 s apart -> every 2nd
    on_truth = db.bag_topics('node', NS, truth=TRUTH, max_gap_s=90.0, sample_times='truth')
    (p2,) = db.read_bags(bag_dir, td_sc, on_truth, cadence_s=50.0)
    np.testing.assert_allclose(np.diff(p2.samples.time_s), 60.0)
    assert f'samples on {TRUTH} messages about 50 s apart' in p2.note
    assert f'topics /rosout_like, {ESTIMATE}' in part.note


def test_gaps_are_enforced_and_said_in_one_line(tmp_path, td_sc):
    write_recording(tmp_path / 'b', td_sc, 3000.0, drop=(1000.0, 1200.0))
    topics = db.bag_topics('node', NS, truth=TRUTH, max_gap_s=100.0)
    (part,) = db.read_bags(tmp_path / 'b', td_sc, topics, cadence_s=50.0)
    t = part.samples.time_s
    # truth at 990 and 1200 s: 210 s apart > 100 s, so samples strictly between are dropped
    assert not np.any((t > 990.0) & (t < 1200.0)) and np.any(t > 1200.0)
    lost = int(np.sum((np.arange(0, 3000.0 + 1, 50.0) > 990) &
                      (np.arange(0, 3000.0 + 1, 50.0) < 1200)))
    assert f'{lost} sample times with a gap > 100 s on {TRUTH}' in part.note
    assert '\n' not in part.note
    wide = db.bag_topics('node', NS, truth=TRUTH, max_gap_s=300.0)
    (part,) = db.read_bags(tmp_path / 'b', td_sc, wide, cadence_s=50.0)
    assert np.any((part.samples.time_s > 990.0) & (part.samples.time_s < 1200.0))


def test_topic_sets_and_explicit_ground_truth():
    g = db.bag_topics()
    assert (g.truth, g.loads, g.orbit) == (bags.TOPIC_TEMPERATURES, bags.TOPIC_LOADS,
                                           bags.TOPIC_ORBIT)
    e = db.bag_topics('node', 'sat1/', truth_from_estimate=True)
    assert e.truth == ESTIMATE and e.truth_is_estimate
    assert db.bag_topics('node', '', truth='/x/truth').orbit == \
        '/thermal_estimator/orbit_state'
    for kwargs, words in (({'preset': 'node'}, 'no ground-truth topic'),
                          ({'preset': 'nope'}, 'unknown topic set'),
                          ({'truth': 'rel/topic'}, 'must be an absolute topic name'),
                          ({'preset': 'node', 'truth': '/a', 'truth_from_estimate': True},
                           'exclude each other'),
                          ({'truth_from_estimate': True}, 'names no estimate topic'),
                          ({'max_gap_s': 0.0}, '--max-gap must be > 0')):
        with pytest.raises(db.DatasetError, match=words):
            db.bag_topics(**kwargs)


def test_dataset_command_on_a_recording(recording, tmp_path):
    bag_dir, _ = recording
    out = tmp_path / 'ds.npz'
    common = ('dataset', '--spacecraft', FIX_SC, '--bags', bag_dir, '--topics', 'node',
              '--namespace', NS, '--cadence', 300)
    r = run_cli(*common, '--truth-topic', TRUTH, '--out', out)
    assert r.returncode == 0, r.stderr
    notes = [ln for ln in r.stdout.splitlines() if ln.startswith('dataset: bag ')]
    assert len(notes) == 1 and 'not used:' in notes[0]
    assert 'warning' not in r.stderr
    ds = load_dataset(out)
    assert set(ds.orbit.tolist()) == {0, 1, 2} and np.all(np.isfinite(ds.T_target))
    assert ds.meta['bag_topics']['truth'] == TRUTH
    # the estimate as truth: only when asked, with a warning line
    r = run_cli(*common, '--truth-from-estimate', '--out', tmp_path / 'est.npz')
    assert r.returncode == 0, r.stderr
    assert "warning: ground truth is the node's own estimate" in r.stderr
    est = load_dataset(tmp_path / 'est.npz')
    n = min(len(est), len(ds))
    assert n > 10 and est.meta['bag_topics']['truth_is_estimate'] is True
    np.testing.assert_allclose(est.T0[:n], ds.T0[:n] + 0.5, rtol=0, atol=1e-9)


@pytest.mark.parametrize('case,words', [
    ('no_truth', 'no ground-truth topic'),
    ('missing_topic', 'topic /sat1/other missing'),
    ('bad_value', 'non-physical temperature'),
    ('gap', '--max-gap must be > 0 s'),
])
def test_bad_recordings_get_one_line_and_write_nothing(recording, tmp_path, td_sc, capsys,
                                                       case, words):
    from thermal_piml_ros.cli.main import main
    bag_dir, _ = recording
    args = ['--truth-topic', TRUTH]
    if case == 'no_truth':
        args = []
    elif case == 'missing_topic':
        args += ['--loads-topic', '/sat1/other']
    elif case == 'bad_value':
        write_recording(tmp_path / 'bad' / 'r', td_sc, 1200.0, bad_value=True)
        bag_dir = tmp_path / 'bad'
    elif case == 'gap':
        args += ['--max-gap', 0]
    out = tmp_path / 'out' / 'ds.npz'
    assert main(['dataset', '--spacecraft', str(FIX_SC), '--bags', str(bag_dir), '--topics',
                 'node', '--namespace', NS, *map(str, args), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('thermal-piml dataset: error:'), err
    assert words in lines[0], lines[0]
    assert not out.exists() and not (out.parent.exists() and list(out.parent.iterdir()))
