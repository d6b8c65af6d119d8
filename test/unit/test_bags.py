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
Bags written by `generate`: read back by rosbags and rclpy; broken bags refused.

rosbags AnyReader opens them and rclpy decodes every message into the interface package's
Python types; reading refuses broken bags in one line.
"""
from helpers import run_cli
from helpers import TD_SPACECRAFT as FIX_SC
import numpy as np
import pytest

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
        counts = dict.fromkeys(classes, 0)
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
                assert msg.header.frame_id == ours.header.frame_id == 'base_link'   # as live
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
    """Write a bag with every topic but ``topic`` (as another recorder might write)."""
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


# ----------------------------------------------------------------------------- Jazzy format
# What Jazzy's rosbag2 writes (rosbag2 jazzy branch: rosbag2_storage/yaml.hpp and qos.cpp
# encode, rosbag2_storage_mcap/mcap_storage.cpp channels): every key below, and nothing else.
JAZZY_KEYS = {'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
              'topics_with_message_count', 'compression_format', 'compression_mode',
              'relative_file_paths', 'files', 'custom_data', 'ros_distro'}
JAZZY_TOPIC_KEYS = {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                    'type_description_hash'}
JAZZY_QOS_KEYS = {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                  'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions'}
RMW_NAMES = {'history': {'system_default', 'keep_last', 'keep_all', 'unknown'},
             'reliability': {'system_default', 'reliable', 'best_effort', 'unknown',
                             'best_available'},
             'durability': {'system_default', 'transient_local', 'volatile', 'unknown',
                            'best_available'},
             'liveliness': {'system_default', 'automatic', 'manual_by_topic', 'unknown',
                            'best_available'}}


def mcap_channel_metadata(path) -> dict:
    """{topic: channel metadata} of every Channel record (opcode 0x04) of an mcap file."""
    import struct
    data = path.read_bytes()
    out, pos = {}, 8
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from('<Q', data, pos + 1)[0]
        body = data[pos + 9: pos + 9 + length]
        if op == 0x06:          # a chunk (uncompressed): start, end, size, crc, compression
            clen = struct.unpack_from('<I', body, 28)[0]
            assert body[32: 32 + clen] == b''
            rec_len = struct.unpack_from('<Q', body, 32 + clen)[0]
            out.update(_channels_in(body[40 + clen: 40 + clen + rec_len]))
        elif op == 0x04:
            out.update(_channels_in(data[pos: pos + 9 + length]))
        pos += 9 + length
    return out


def _channels_in(buf) -> dict:
    import struct
    out, pos = {}, 0

    def string(p):
        n = struct.unpack_from('<I', buf, p)[0]
        return buf[p + 4: p + 4 + n].decode(), p + 4 + n
    while pos + 9 <= len(buf):
        op, length = buf[pos], struct.unpack_from('<Q', buf, pos + 1)[0]
        if op == 0x04:
            p = pos + 9 + 4                           # id u16, schema_id u16
            topic, p = string(p)
            _, p = string(p)                          # message encoding
            end = p + 4 + struct.unpack_from('<I', buf, p)[0]
            p += 4
            meta = {}
            while p < end:
                k, p = string(p)
                v, p = string(p)
                meta[k] = v
            out[topic] = meta
        pos += 9 + length
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bags_are_written_as_jazzy_rosbag2_writes_them(tmp_path, storage):
    import sqlite3

    import yaml
    path = tmp_path / 'bag'
    bags.write_orbit_bag(path, small_recording(), storage=storage)
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert set(meta) == {'rosbag2_bagfile_information'} and set(info) == JAZZY_KEYS
    assert info['version'] == 9 and info['ros_distro'] == 'jazzy'
    assert info['storage_identifier'] == storage
    assert info['compression_format'] == info['compression_mode'] == ''
    assert info['message_count'] == 12 and info['files'][0]['message_count'] == 12
    assert info['duration'] == {'nanoseconds': 180 * 10**9}
    assert info['starting_time'] == {'nanoseconds_since_epoch': bags.EPOCH_NS}
    assert info['relative_file_paths'] == [info['files'][0]['path']]
    store = bags.typestore()
    for t in info['topics_with_message_count']:
        tm = t['topic_metadata']
        assert set(t) == {'topic_metadata', 'message_count'} and t['message_count'] == 4
        assert set(tm) == JAZZY_TOPIC_KEYS and tm['serialization_format'] == 'cdr'
        assert bags.TOPICS[tm['name']] == tm['type']
        assert tm['type_description_hash'] == store.hash_rihs01(tm['type'])
        assert tm['type_description_hash'].startswith('RIHS01_')
        (qos,) = tm['offered_qos_profiles']                  # v9: a list of mappings
        assert set(qos) == JAZZY_QOS_KEYS
        for key, names in RMW_NAMES.items():
            assert qos[key] in names
        assert (qos['reliability'], qos['durability'], qos['depth']) == ('reliable',
                                                                         'volatile', 10)
        assert qos['deadline'] == {'sec': 0, 'nsec': 0}
    storage_file = path / info['relative_file_paths'][0]
    if storage == 'mcap':
        channels = mcap_channel_metadata(storage_file)
        assert set(channels) == set(bags.TOPICS)
        for topic, m in channels.items():
            assert set(m) == {'offered_qos_profiles', 'topic_type_hash'}
            assert m['topic_type_hash'] == store.hash_rihs01(bags.TOPICS[topic])
            assert yaml.safe_load(m['offered_qos_profiles'])[0]['reliability'] == 'reliable'
        embedded = storage_file.read_bytes()
        assert b'ros_distro: jazzy' in embedded and b'ros_distro: rosbags' not in embedded
    else:
        with sqlite3.connect(storage_file) as db:
            rows = db.execute('SELECT name, type_description_hash FROM topics').fetchall()
            assert db.execute('SELECT * FROM schema').fetchall() == [(4, 'jazzy')]
            ((version, text),) = db.execute(
                'SELECT metadata_version, metadata FROM metadata').fetchall()
            assert version == 9 and yaml.safe_load(text)['ros_distro'] == 'jazzy'
        assert dict(rows) == {t: store.hash_rihs01(m) for t, m in bags.TOPICS.items()}
    # custom_data: the writer's keys and the SHA-256 of the storage file
    assert info['custom_data'][bags.CHECKSUM_KEY] == \
        f'{storage_file.name}:{bags._sha256(storage_file)}'


def _version8_bag(path, rec):
    """Write a bag as the rosbags writer wrote it before (version 8, ros_distro rosbags)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = bags.typestore()
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, m, typestore=store) for t, m in bags.TOPICS.items()}
        for k in range(len(rec)):
            ns, header = bags._stamp(store, rec.time_s[k])
            T = rec.temperatures_k[k]
            msgs = {bags.TOPIC_ORBIT: store.types[bags.TYPE_ORBIT](
                        header=header, orbit_number=rec.orbit_number, beta_deg=rec.beta_deg,
                        orbit_angle_deg=float(rec.orbit_angle_deg[k]),
                        in_eclipse=bool(rec.eclipse[k])),
                    bags.TOPIC_LOADS: store.types[bags.TYPE_LOADS](header=header,
                                                                   loads_w=rec.loads_w[k]),
                    bags.TOPIC_TEMPERATURES: store.types[bags.TYPE_STATE](
                        header=header, model='hf', surface_names=[], nodalization=np.zeros(
                            0, np.int32), temperatures_k=T, surface_min_k=np.zeros(0),
                        surface_max_k=np.zeros(0), surface_mean_k=np.zeros(0))}
            for t, m in msgs.items():
                w.write(conns[t], ns, store.serialize_cdr(m, bags.TOPICS[t]))


def test_version_8_and_older_bags_are_still_read_and_unknown_versions_refused(tmp_path):
    import yaml
    rec = small_recording()
    _version8_bag(tmp_path / 'v8', rec)
    info = yaml.safe_load((tmp_path / 'v8' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['version'] == 8
    back = bags.read_orbit_bag(tmp_path / 'v8', n_dense=6)
    np.testing.assert_array_equal(back.temperatures_k, rec.temperatures_k)
    series, others, _ = bags.read_topics(tmp_path / 'v8', {bags.TOPIC_LOADS: (bags.TYPE_LOADS,)})
    assert len(series[bags.TOPIC_LOADS]) == 4
    assert set(others) == {bags.TOPIC_ORBIT, bags.TOPIC_TEMPERATURES}
    import shutil
    humble = tmp_path / 'v5'                # as Humble's rosbag2 labels its bags
    shutil.copytree(tmp_path / 'v8', humble)
    meta = yaml.safe_load((humble / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['version'] = 5
    (humble / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    assert bags.read_orbit_bag(humble).orbit_number == rec.orbit_number
    for version in (0, 10, 'x'):
        d = tmp_path / f'v{version}'
        shutil.copytree(tmp_path / 'v8', d)
        meta = yaml.safe_load((d / 'metadata.yaml').read_text())
        meta['rosbag2_bagfile_information']['version'] = version
        (d / 'metadata.yaml').write_text(yaml.safe_dump(meta))
        with pytest.raises(bags.BagError) as info:
            bags.read_orbit_bag(d)
        assert f'version {version!r} is not read' in str(info.value)
        assert '\n' not in str(info.value)


def test_read_topics_refuses_a_wrong_type_in_one_line(tmp_path):
    bags.write_orbit_bag(tmp_path / 'b', small_recording())
    with pytest.raises(bags.BagError, match=r'topic /thermal/loads has type '
                                            r'thermal_piml_interfaces/msg/ThermalLoads, '
                                            r'expected .*OrbitState'):
        bags.read_topics(tmp_path / 'b', {bags.TOPIC_LOADS: (bags.TYPE_ORBIT,)})


def _fake_prefix(root, with_msgs=True):
    """Make an install prefix with the interface package in its ament index."""
    index = root / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / bags.PKG).write_text('')
    msg = root / 'share' / bags.PKG / 'msg'
    msg.mkdir(parents=True)
    if with_msgs:
        (msg / 'ThermalState.msg').write_text('float64[] temperatures_k\n')
    return msg


def test_msg_files_come_from_the_ament_index_first(tmp_path, monkeypatch):
    msg = _fake_prefix(tmp_path / 'overlay')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'overlay'))
    assert bags.msg_dir() == msg
    assert bags.msg_dir_candidates()[0] == msg
    # An indexed package without the .msg files: the next place that has them.
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'empty'))
    _fake_prefix(tmp_path / 'empty', with_msgs=False)
    assert bags.msg_dir() != tmp_path / 'empty' / 'share' / bags.PKG / 'msg'
    assert (bags.msg_dir() / 'ThermalState.msg').is_file()


def test_msg_files_missing_everywhere_is_one_line(tmp_path, monkeypatch):
    import sys
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.setattr(bags, '_SOURCE_MSG_DIR', tmp_path / 'src' / 'msg')
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'venv'))
    with pytest.raises(bags.BagError) as info:
        bags.msg_dir()
    text = str(info.value)
    assert '\n' not in text
    assert 'not in the ament index (AMENT_PREFIX_PATH)' in text
    assert str(tmp_path / 'src' / 'msg') in text and str(tmp_path / 'venv') in text
