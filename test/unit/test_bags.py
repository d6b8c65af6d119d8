"""Bags written by `generate`: rosbags AnyReader opens them and rclpy decodes every message
into the interface package's Python types; reading refuses broken bags in one line."""
import numpy as np
import pytest
from helpers import TD_SPACECRAFT as FIX_SC
from helpers import run_cli

from thermal_piml_ros.training import bags


@pytest.fixture(scope='module')
def generated(tmp_path_factory):
    out = {}
    base = tmp_path_factory.mktemp('gen')
    for storage in ('mcap', 'sqlite3'):
        d = base / storage
        r = run_cli('generate', '--spacecraft', FIX_SC, '--orbits', 2, '--cadence', 600,
                    '--out', d, '--workers', 1, '--storage', storage)
        assert r.returncode == 0, r.stderr
        out[storage] = d
    return out


def small_recording(n=6, m=4, orbit=3, beta=12.5):
    rng = np.random.default_rng(orbit)
    return bags.OrbitRecording(
        time_s=np.arange(m) * 60.0, temperatures_k=250 + 50 * rng.random((m, n)),
        loads_w=rng.random((m, n)), orbit_angle_deg=np.arange(m) * 90.0,
        eclipse=np.array([False, False, True, False])[:m], orbit_number=orbit, beta_deg=beta,
        surface_names=['a', 'b'], nodalization=[2, 2], custom={'spacecraft_sha256': 'abc'})


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_generated_bags_decode_with_rosbags_and_rclpy(generated, storage):
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from thermal_piml_interfaces.msg import OrbitState, ThermalLoads, ThermalState

    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    sc = load_spacecraft(FIX_SC)
    classes = {bags.TOPIC_LOADS: ThermalLoads, bags.TOPIC_TEMPERATURES: ThermalState,
               bags.TOPIC_ORBIT: OrbitState}
    paths = bags.list_bags(generated[storage])
    assert [p.name for p in paths] == ['orbit_000_beta_00.00', 'orbit_001_beta_90.00']
    for k, path in enumerate(paths):
        suffix = '.mcap' if storage == 'mcap' else '.db3'
        assert any(f.suffix == suffix for f in path.iterdir())
        rec = bags.read_orbit_bag(path, n_dense=sc.n_dense)
        counts = {t: 0 for t in classes}
        with AnyReader([path]) as reader:           # no typestore given: definitions in bag
            assert {c.topic: c.msgtype for c in reader.connections} == bags.TOPICS
            for conn, stamp, raw in reader.messages():
                ours = reader.deserialize(raw, conn.msgtype)
                msg = deserialize_message(raw, classes[conn.topic])
                assert isinstance(msg, classes[conn.topic])
                i = counts[conn.topic]
                counts[conn.topic] += 1
                assert msg.header.stamp.sec == ours.header.stamp.sec
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
                if conn.topic == bags.TOPIC_TEMPERATURES:
                    np.testing.assert_array_equal(msg.temperatures_k, rec.temperatures_k[i])
                    assert list(msg.surface_names) == sc.surface_names
                    assert list(msg.nodalization) == list(sc.dense_nodalization)
                    assert msg.model == 'hf'
                    for j, sl in enumerate(sc.dense_slices()):
                        seg = rec.temperatures_k[i, sl]
                        assert msg.surface_max_k[j] == pytest.approx(seg.max())
                        assert msg.surface_min_k[j] == pytest.approx(seg.min())
                        assert msg.surface_mean_k[j] == pytest.approx(seg.mean())
                elif conn.topic == bags.TOPIC_LOADS:
                    np.testing.assert_array_equal(msg.loads_w, rec.loads_w[i])
                else:
                    assert msg.orbit_number == k
                    assert msg.beta_deg == pytest.approx(90.0 * k)
                    assert msg.orbit_angle_deg == pytest.approx(rec.orbit_angle_deg[i])
                    assert msg.in_eclipse == rec.eclipse[i]
        assert set(counts.values()) == {len(rec)}
        assert rec.custom['spacecraft_sha256'] == sc.sha256
        assert rec.custom['periodic'] == 'True'
        assert float(rec.custom['periodicity_residual_k']) < 0.05
        assert rec.eclipse.any() == (k == 0)          # beta 0 has an eclipse, beta 90 none
        np.testing.assert_allclose(np.diff(rec.time_s), float(rec.custom['cadence_s']))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_write_read_round_trip_atomic(tmp_path, storage):
    rec = small_recording()
    path = tmp_path / 'orbit'
    bags.write_orbit_bag(path, rec, storage=storage, offsets=[0, 4, 6])
    assert [p.name for p in tmp_path.iterdir()] == ['orbit']       # no temporary left
    back = bags.read_orbit_bag(path, n_dense=6)
    np.testing.assert_array_equal(back.temperatures_k, rec.temperatures_k)
    np.testing.assert_array_equal(back.loads_w, rec.loads_w)
    np.testing.assert_array_equal(back.time_s, rec.time_s)
    np.testing.assert_array_equal(back.eclipse, rec.eclipse)
    assert (back.orbit_number, back.beta_deg) == (3, 12.5)
    assert back.custom == {'spacecraft_sha256': 'abc'}
    bags.write_orbit_bag(path, small_recording(orbit=4), storage=storage)    # overwrite
    assert bags.read_orbit_bag(path).orbit_number == 4


def _bag_without(path, topic, storage='mcap'):
    """A bag with every topic but ``topic`` (as another recorder might write)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = bags.typestore()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        for t, msgtype in bags.TOPICS.items():
            if t == topic:
                continue
            conn = w.add_connection(t, msgtype, typestore=store)
            cls = store.types[msgtype]
            hdr = store.types['std_msgs/msg/Header'](
                stamp=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0),
                frame_id='x')
            kw = {'header': hdr}
            if t == bags.TOPIC_LOADS:
                kw['loads_w'] = np.zeros(3)
            elif t == bags.TOPIC_TEMPERATURES:
                kw.update(model='hf', surface_names=['a'], nodalization=np.array([3], np.int32),
                          temperatures_k=np.full(3, 280.0), surface_min_k=np.zeros(1),
                          surface_max_k=np.zeros(1), surface_mean_k=np.zeros(1))
            else:
                kw.update(orbit_number=0, beta_deg=0.0, orbit_angle_deg=0.0, in_eclipse=False)
            w.write(conn, 10**9, store.serialize_cdr(cls(**kw), msgtype))


def test_reading_a_broken_bag_is_refused_in_one_line(tmp_path):
    good = tmp_path / 'good'
    bags.write_orbit_bag(good, small_recording(), storage='mcap')

    def refused(path, words, **kw):
        with pytest.raises(bags.BagError) as info:
            bags.read_orbit_bag(path, **kw)
        msg = str(info.value)
        assert words in msg and '\n' not in msg, msg

    refused(tmp_path / 'nothing', 'not a rosbag2 bag directory')
    refused(good, 'has 6 values per message, the spacecraft has 830', n_dense=830)
    _bag_without(tmp_path / 'no_orbit', bags.TOPIC_ORBIT)
    refused(tmp_path / 'no_orbit', 'topic /thermal/orbit missing')
    import shutil
    trunc = tmp_path / 'trunc'
    shutil.copytree(good, trunc)
    f = next(trunc.glob('*.mcap'))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    refused(trunc, 'corrupt or truncated')
    garbage = tmp_path / 'garbage'
    shutil.copytree(good, garbage)
    f = next(garbage.glob('*.mcap'))
    f.write_bytes(b'\x00garbage' * 100)
    refused(garbage, 'corrupt or truncated')
    meta = tmp_path / 'meta'
    shutil.copytree(good, meta)
    (meta / 'metadata.yaml').write_text('rosbag2_bagfile_information: [')
    refused(meta, 'corrupt or truncated')
    sq = tmp_path / 'sq'
    bags.write_orbit_bag(sq, small_recording(), storage='sqlite3')
    f = next(sq.glob('*.db3'))
    f.write_bytes(f.read_bytes()[:2048])
    refused(sq, 'corrupt or truncated')


def test_typestore_registers_interface_types():
    store = bags.typestore()
    for msgtype in bags.TOPICS.values():
        assert msgtype in store.types
    fields = store.types[bags.TYPE_ORBIT].__dataclass_fields__
    assert {'header', 'orbit_number', 'beta_deg', 'orbit_angle_deg', 'in_eclipse'} <= set(fields)
