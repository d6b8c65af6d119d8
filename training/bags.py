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
rosbag2 recordings of orbit simulations (written and read with ``rosbags``).

One bag per orbit. Every record time carries one message on each of three topics,
all with the same ``header.stamp`` (and the same bag timestamp):

* ``/thermal/loads``: ``thermal_piml_interfaces/msg/ThermalLoads``, dense absorbed
  power per node, W;
* ``/thermal/temperatures``: ``thermal_piml_interfaces/msg/ThermalState``, dense
  temperatures, K, with model ``hf``, surface names, nodalization and per-surface
  min / max / mean;
* ``/thermal/orbit``: ``thermal_piml_interfaces/msg/OrbitState``, orbit number, beta,
  orbit angle, eclipse flag.

The message types are the interface package's own ``.msg`` files
(``interfaces/thermal_piml_interfaces/msg``, or the installed share directory),
registered into the rosbags Jazzy typestore, so bags decode both with rosbags and
with ``rclpy.serialization.deserialize_message`` into
``thermal_piml_interfaces.msg`` types. Storage: mcap (default) or sqlite3.

Every bag this package writes (``generate``, ``record``) is what Jazzy's rosbag2
writes (:func:`open_bag_writer`): ``metadata.yaml`` version 9 with ``ros_distro:
jazzy``, per topic ``type_description_hash`` (RIHS01) and ``offered_qos_profiles`` as a
list of mappings; mcap channels carry ``offered_qos_profiles`` and ``topic_type_hash``
in their metadata, sqlite3 topics their ``type_description_hash``. Reading accepts
versions 1 to 9 (bags written before this change are version 8; Humble writes 5). Stamps of
``generate`` bags are ``EPOCH_S`` + seconds since the start of the recorded orbit (orbit
noon). The bag's ``metadata.yaml`` carries
``custom_data`` with the spacecraft hash, beta, orbit number, cadence and the
periodicity residual of the recording.

Recordings of the live system (``record``, ``ros2 bag record``) are read topic by
topic with :func:`read_topics` (any topic names, rates, length and start).

Bags are written atomically: into a hidden temporary directory next to the
target, renamed onto the target name only when complete. Reading checks that
the bag is complete and consistent and raises :class:`BagError` (a ValueError)
with a one-line message otherwise: a missing or corrupt metadata.yaml, storage files that
do not match the SHA-256 recorded in its ``custom_data`` at writing (a flipped byte),
mcap chunk CRCs where a recorder wrote them (checked by the rosbags reader).
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import functools
import hashlib
import pathlib
import shutil
import tempfile

import numpy as np
from thermal_piml_ros.common.constants import BODY_FRAME_ID
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.common.io_utils import check_output_file
from thermal_piml_ros.common.safe_read import load_yaml, read_text
import yaml

TOPIC_LOADS = '/thermal/loads'
TOPIC_TEMPERATURES = '/thermal/temperatures'
TOPIC_ORBIT = '/thermal/orbit'
PKG = 'thermal_piml_interfaces'
TYPE_LOADS = f'{PKG}/msg/ThermalLoads'
TYPE_STATE = f'{PKG}/msg/ThermalState'
TYPE_ORBIT = f'{PKG}/msg/OrbitState'
TYPE_TEMPERATURE = 'sensor_msgs/msg/Temperature'     # a sensor's reading, degrees Celsius
TOPICS = {TOPIC_LOADS: TYPE_LOADS, TOPIC_TEMPERATURES: TYPE_STATE, TOPIC_ORBIT: TYPE_ORBIT}
STORAGES = ('mcap', 'sqlite3')
EPOCH_S = 1_700_000_000          # stamp of the first record of every bag (2023-11-14 22:13 UTC)
EPOCH_NS = EPOCH_S * 1_000_000_000
FRAME_ID = BODY_FRAME_ID          # the node's frame_id default (REP-105)
CUSTOM_PREFIX = 'thermal_piml.'
CHECKSUM_KEY = CUSTOM_PREFIX + 'storage_sha256'   # "file:sha256 ..." of the storage files
MAX_METADATA_BYTES = 1024 * 1024
BAG_VERSION = 9                  # rosbag2 metadata version Jazzy writes
READ_VERSIONS = tuple(range(1, 10))   # every version up to Jazzy's (Humble writes 5)
ROS_DISTRO = 'jazzy'

_SOURCE_MSG_DIR = pathlib.Path(__file__).resolve().parent.parent / 'interfaces' / PKG / 'msg'


class BagError(ValueError):
    """A bag is missing, incomplete, corrupt or inconsistent (one-line message)."""


def _ament_msg_dir() -> pathlib.Path | None:
    """Return the msg/ directory of the interface package in the ament index, or None."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:          # rosbags-only setups: no ROS Python packages
        return None
    try:
        return pathlib.Path(get_package_share_directory(PKG)) / 'msg'
    except (LookupError, OSError, ValueError):   # not indexed, AMENT_PREFIX_PATH unset
        return None


def msg_dir_candidates() -> list:
    """
    Return where the interface package's .msg files are looked for, in order.

    The ament index first (``AMENT_PREFIX_PATH``: a colcon install space, a ROS install,
    the venv of ``scripts/setup.sh``), then the source tree, then ``sys.prefix/share``.
    """
    import sys
    found = _ament_msg_dir()
    dirs = [found] if found is not None else []
    for d in (_SOURCE_MSG_DIR, pathlib.Path(sys.prefix) / 'share' / PKG / 'msg'):
        if d not in dirs:
            dirs.append(d)
    return dirs


def msg_dir() -> pathlib.Path:
    """Return the interface package's msg/ directory (the first of msg_dir_candidates)."""
    dirs = msg_dir_candidates()
    for d in dirs:
        if (d / 'ThermalState.msg').is_file():
            return d
    raise BagError(f'cannot find the {PKG} .msg files: {PKG} is not in the ament index '
                   f'(AMENT_PREFIX_PATH) and not in {", ".join(map(str, dirs))}; source the '
                   'install space (install/setup.bash) or run scripts/setup.sh')


@functools.lru_cache(maxsize=1)
def typestore():
    """Return the rosbags Jazzy typestore with the package's own message types registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    d = msg_dir()
    for name in ('ThermalLoads', 'ThermalState', 'OrbitState'):
        types.update(get_types_from_msg((d / f'{name}.msg').read_text(), f'{PKG}/msg/{name}'))
    store.register(types)
    return store


@dataclass
class OrbitRecording:
    """One recorded orbit (M records, N dense nodes)."""

    time_s: np.ndarray            # (M,) s since the start of the recording
    temperatures_k: np.ndarray    # (M, N)
    loads_w: np.ndarray           # (M, N)
    orbit_angle_deg: np.ndarray   # (M,)
    eclipse: np.ndarray           # (M,) bool
    orbit_number: int
    beta_deg: float
    surface_names: list = field(default_factory=list)
    nodalization: list = field(default_factory=list)
    model: str = 'hf'
    custom: dict = field(default_factory=dict)   # metadata.yaml custom_data (prefix removed)

    def __len__(self) -> int:
        return len(self.time_s)


def header(stamp_ns: int, frame_id: str = FRAME_ID):
    """Return a std_msgs/Header of the bag typestore stamped ``stamp_ns`` (ns, epoch)."""
    store = typestore()
    ns = int(stamp_ns)
    return store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000,
                                                         nanosec=ns % 1_000_000_000),
        frame_id=str(frame_id))


def _stamp(store, t_s: float):
    ns = EPOCH_NS + int(round(float(t_s) * 1e9))
    Time = store.types['builtin_interfaces/msg/Time']
    Header = store.types['std_msgs/msg/Header']
    return ns, Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                      frame_id=FRAME_ID)


def _surface_stats(T: np.ndarray, offsets) -> tuple:
    mins, maxs, means = [], [], []
    for a, b in zip(offsets[:-1], offsets[1:]):
        seg = T[a:b]
        mins.append(seg.min())
        maxs.append(seg.max())
        means.append(seg.mean())
    return np.array(mins), np.array(maxs), np.array(means)


@contextlib.contextmanager
def _atomic_dir(path: pathlib.Path):
    """
    Yield a fresh (non-existent) path in a temporary directory next to ``path``.

    It is moved onto ``path`` on success, everything is removed on failure. An existing
    ``path`` must be a directory or a regular file (never a device or FIFO).
    """
    if path.exists() and not path.is_dir():
        check_output_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = pathlib.Path(tempfile.mkdtemp(prefix=f'.{path.name}.', dir=path.parent))
    try:
        inner = tmpdir / path.name
        yield inner
        if path.exists():
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        inner.rename(path)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def default_qos():
    """
    Return the QoS a default rclpy publisher offers (reliable, volatile, keep last 10).

    It is the ``offered_qos_profiles`` of the topics ``generate`` writes.
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


@functools.lru_cache(maxsize=1)
def _jazzy_writer_class():
    """
    Return a rosbags Writer class that writes what Jazzy's rosbag2 writes.

    Version 9, mcap channels with ``topic_type_hash``, ``ros_distro: jazzy`` in the
    storage's embedded metadata too (the mcap ``rosbag2`` record; the sqlite3 ``schema`` and
    ``metadata`` tables).
    """
    from io import BytesIO

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2 import storage_mcap, storage_sqlite3

    class JazzyMcapWriter(storage_mcap.McapWriter):
        def add_connection(self, connection, offered_qos_profiles: str) -> None:
            """As rosbags' McapWriter, plus the channel's ``topic_type_hash`` (RIHS01)."""
            meta = BytesIO()
            for key, value in (('offered_qos_profiles', offered_qos_profiles),
                               ('topic_type_hash', connection.digest)):
                storage_mcap.write_string(meta, key)
                storage_mcap.write_string(meta, value)
            self.channels.append(storage_mcap.Channel(
                connection.id, connection.msgtype, connection.topic,
                connection.ext.serialization_format, meta.getvalue()))
            self.channel_stats[connection.id] = 0
            storage_mcap.write_channel(self.chunk.bio, self.channels[-1], self.schemas)

        def close(self, version: int, metadata: str) -> None:
            super().close(version, metadata.replace('ros_distro: rosbags',
                                                    f'ros_distro: {ROS_DISTRO}'))

    class JazzySqlite3Writer(storage_sqlite3.Sqlite3Writer):
        def close(self, version: int, metadata: str) -> None:
            self.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
            super().close(version, metadata.replace('ros_distro: rosbags',
                                                    f'ros_distro: {ROS_DISTRO}'))

    class JazzyWriter(Writer):
        STORAGE_PLUGINS = {StoragePlugin.MCAP: JazzyMcapWriter,
                           StoragePlugin.SQLITE3: JazzySqlite3Writer}

    return JazzyWriter


@contextlib.contextmanager
def open_bag_writer(path, storage: str = 'mcap'):
    """
    Open a rosbags Writer (version 9, as Jazzy's rosbag2 writes) for the bag ``path``.

    ``with open_bag_writer(path, storage) as writer:`` writes into a temporary directory
    next to ``path``; on success ``metadata.yaml`` gets ``ros_distro: jazzy`` and the
    SHA-256 of the storage files, and the bag is renamed onto ``path``; on failure nothing
    is left.
    """
    from rosbags.rosbag2 import StoragePlugin
    if storage not in STORAGES:
        raise ValueError(f'storage must be one of {", ".join(STORAGES)}, got {storage!r}')
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with _atomic_dir(pathlib.Path(path)) as tmp:
        with _jazzy_writer_class()(tmp, version=BAG_VERSION, storage_plugin=plugin) as writer:
            yield writer
        _finish_metadata(tmp)


def write_orbit_bag(path, rec: OrbitRecording, storage: str = 'mcap', offsets=None) -> None:
    """
    Write one recording as a rosbag2 bag directory at ``path`` (atomically).

    ``offsets`` (S + 1,) are the dense start index of every surface (for the
    per-surface statistics of ThermalState); default: one surface.
    """
    store = typestore()
    T = np.asarray(rec.temperatures_k, float)
    Q = np.asarray(rec.loads_w, float)
    if offsets is None:
        offsets = [0, T.shape[1]]
    Loads, State, Orbit = (store.types[t] for t in (TYPE_LOADS, TYPE_STATE, TYPE_ORBIT))
    names = list(rec.surface_names)
    nod = np.asarray(rec.nodalization, dtype=np.int32)
    qos = [default_qos()]
    with open_bag_writer(path, storage) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store,
                                              offered_qos_profiles=qos)
                 for topic, msgtype in TOPICS.items()}
        for k in range(len(rec.time_s)):
            ns, header = _stamp(store, rec.time_s[k])
            mins, maxs, means = _surface_stats(T[k], offsets)
            msgs = {
                TOPIC_ORBIT: Orbit(header=header, orbit_number=int(rec.orbit_number),
                                   beta_deg=float(rec.beta_deg),
                                   orbit_angle_deg=float(rec.orbit_angle_deg[k]),
                                   in_eclipse=bool(rec.eclipse[k])),
                TOPIC_LOADS: Loads(header=header, loads_w=np.ascontiguousarray(Q[k])),
                TOPIC_TEMPERATURES: State(
                    header=header, model=rec.model, surface_names=names, nodalization=nod,
                    temperatures_k=np.ascontiguousarray(T[k]), surface_min_k=mins,
                    surface_max_k=maxs, surface_mean_k=means),
            }
            for topic, msg in msgs.items():
                writer.write(conns[topic], ns, store.serialize_cdr(msg, TOPICS[topic]))
        for key, value in rec.custom.items():
            writer.set_custom_data(CUSTOM_PREFIX + str(key), str(value))


def _sha256(path: pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, 'rb') as fh:
        for block in iter(lambda: fh.read(1 << 20), b''):
            h.update(block)
    return h.hexdigest()


def _finish_metadata(bag: pathlib.Path) -> None:
    """
    Set ``ros_distro`` and the storage files' SHA-256 in the closed bag's metadata.yaml.

    ``ros_distro: jazzy`` (rosbags writes ``rosbags``) and the SHA-256 of every storage
    file in ``custom_data`` (the rosbags mcap writer leaves the chunk CRCs at 0 and sqlite3
    has none, so a flipped payload byte is otherwise not detected).
    """
    meta_path = bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    info = meta['rosbag2_bagfile_information']
    info['ros_distro'] = ROS_DISTRO
    files = info.get('relative_file_paths') or []
    info.setdefault('custom_data', {})
    if info['custom_data'] is None:
        info['custom_data'] = {}
    info['custom_data'][CHECKSUM_KEY] = ' '.join(f'{f}:{_sha256(bag / f)}' for f in files)
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))


def _read_metadata(path: pathlib.Path) -> dict:
    """
    Return ``rosbag2_bagfile_information`` of a bag's metadata.yaml (read bounded).

    Raises :class:`BagError` when it is missing, not YAML, or not a rosbag2 metadata mapping.
    """
    meta_path = path / 'metadata.yaml'
    if not path.is_dir() or not meta_path.is_file():
        raise BagError(f'bag {path}: not a rosbag2 bag directory (no metadata.yaml)')
    meta = load_yaml(read_text(meta_path, 'bag metadata', MAX_METADATA_BYTES, error=BagError),
                     f'bag {path}: metadata.yaml is corrupt or truncated', error=BagError)
    info = meta.get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    if not isinstance(info, dict) or not isinstance(info.get('relative_file_paths'), list):
        raise BagError(f'bag {path}: metadata.yaml is corrupt or truncated (no '
                       f'rosbag2_bagfile_information with relative_file_paths)')
    version = info.get('version')
    if version not in READ_VERSIONS:
        raise BagError(f'bag {path}: rosbag2 metadata version {version!r} is not read '
                       f'(versions {READ_VERSIONS[0]} to {READ_VERSIONS[-1]} are)')
    if not isinstance(info.get('custom_data') or {}, dict):
        raise BagError(f'bag {path}: metadata.yaml is corrupt or truncated (custom_data is '
                       f'not a mapping)')
    return info


def _verify_checksums(path: pathlib.Path, info: dict) -> None:
    """
    Compare the storage files with the SHA-256 recorded at writing (when recorded).

    mcap chunk CRCs, where a recorder wrote them, are checked by the rosbags reader.
    """
    recorded = (info.get('custom_data') or {}).get(CHECKSUM_KEY)
    if recorded is None:
        return
    for item in str(recorded).split():
        name, _, digest = item.rpartition(':')
        f = path / name
        if not name or '/' in name or not f.is_file():
            raise BagError(f'bag {path}: metadata.yaml is corrupt or truncated (checksum '
                           f'entry {item[:60]!r})')
        if _sha256(f) != digest:
            raise BagError(f'bag {path}: {name} is corrupt or truncated (does not match the '
                           f'SHA-256 recorded at writing)')


def _custom_data(info: dict) -> dict:
    custom = info.get('custom_data') or {}
    return {k[len(CUSTOM_PREFIX):]: v for k, v in custom.items()
            if isinstance(k, str) and k.startswith(CUSTOM_PREFIX) and k != CHECKSUM_KEY}


def read_orbit_bag(path, n_dense: int | None = None) -> OrbitRecording:
    """
    Read and check one bag written by :func:`write_orbit_bag` (or an equivalent recorder).

    Raises :class:`BagError` naming the bag and what is wrong: not a bag, corrupt or
    truncated storage, a missing topic, a wrong message type, topics whose stamps do
    not line up, arrays of the wrong length (``n_dense``), or no messages.
    """
    from rosbags.highlevel import AnyReader
    path = pathlib.Path(path)
    info = _read_metadata(path)
    _verify_checksums(path, info)
    data = {topic: [] for topic in TOPICS}
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            present = {c.topic: c.msgtype for c in reader.connections}
            for topic, msgtype in TOPICS.items():
                if topic not in present:
                    have = ', '.join(sorted(present)) or 'none'
                    raise BagError(f'bag {path}: topic {topic} missing (topics: {have})')
                if present[topic] != msgtype:
                    raise BagError(f'bag {path}: topic {topic} has type {present[topic]}, '
                                   f'expected {msgtype}')
            conns = [c for c in reader.connections if c.topic in TOPICS]
            for conn, ts, raw in reader.messages(connections=conns):
                data[conn.topic].append((ts, reader.deserialize(raw, conn.msgtype)))
    except BagError:
        raise
    except Exception as exc:     # rosbags reader errors, sqlite3/mcap/yaml decoding errors
        raise BagError(f'bag {path}: corrupt or truncated ({one_line(exc)})') from None
    counts = {t: len(v) for t, v in data.items()}
    if not any(counts.values()):
        raise BagError(f'bag {path}: no messages')
    if len(set(counts.values())) != 1:
        detail = ', '.join(f'{t}: {n}' for t, n in counts.items())
        raise BagError(f'bag {path}: topics have different message counts ({detail}); '
                       f'truncated recording?')
    stamps = {t: np.array([_ns(m.header.stamp) for _, m in v]) for t, v in data.items()}
    order = np.argsort(stamps[TOPIC_ORBIT], kind='stable')
    ref = stamps[TOPIC_ORBIT][order]
    for t in (TOPIC_LOADS, TOPIC_TEMPERATURES):
        o = np.argsort(stamps[t], kind='stable')
        if not np.array_equal(stamps[t][o], ref):
            raise BagError(f'bag {path}: header stamps of {t} do not match those of {TOPIC_ORBIT}')
        data[t] = [data[t][i] for i in o]
    data[TOPIC_ORBIT] = [data[TOPIC_ORBIT][i] for i in order]
    if len(ref) > 1 and np.any(np.diff(ref) <= 0):
        raise BagError(f'bag {path}: duplicate record stamps on {TOPIC_ORBIT}')
    orbits = [m for _, m in data[TOPIC_ORBIT]]
    states = [m for _, m in data[TOPIC_TEMPERATURES]]
    loads = [m for _, m in data[TOPIC_LOADS]]
    T = _stack(path, TOPIC_TEMPERATURES, [s.temperatures_k for s in states], n_dense)
    Q = _stack(path, TOPIC_LOADS, [m.loads_w for m in loads], n_dense)
    if T.shape[1] != Q.shape[1]:
        raise BagError(f'bag {path}: {TOPIC_LOADS} has {Q.shape[1]} values per message but '
                       f'{TOPIC_TEMPERATURES} has {T.shape[1]}')
    if not np.all(np.isfinite(T)) or np.any(T < 0) or not np.all(np.isfinite(Q)):
        raise BagError(f'bag {path}: non-finite or negative-kelvin values')
    numbers = {int(m.orbit_number) for m in orbits}
    betas = {float(m.beta_deg) for m in orbits}
    if len(numbers) != 1 or len(betas) != 1:
        raise BagError(f'bag {path}: more than one orbit number or beta on {TOPIC_ORBIT} '
                       f'(one bag per orbit expected)')
    return OrbitRecording(
        time_s=(ref - (EPOCH_NS if ref[0] >= EPOCH_NS else ref[0])) / 1e9,
        temperatures_k=T, loads_w=Q,
        orbit_angle_deg=np.array([float(m.orbit_angle_deg) for m in orbits]),
        eclipse=np.array([bool(m.in_eclipse) for m in orbits]),
        orbit_number=numbers.pop(), beta_deg=betas.pop(),
        surface_names=list(states[0].surface_names),
        nodalization=[int(n) for n in states[0].nodalization],
        model=str(states[0].model), custom=_custom_data(info))


@dataclass
class TopicSeries:
    """The messages of one topic of a recording, in time order."""

    topic: str
    msgtype: str
    time_ns: np.ndarray       # (K,) header.stamp where set (> 0), else the bag (receive) time
    receive_ns: np.ndarray    # (K,) bag timestamps (the recorder's receive time)
    messages: list            # K decoded messages

    def __len__(self) -> int:
        return len(self.messages)


def bag_info(path) -> dict:
    """Return the checked ``rosbag2_bagfile_information`` of a bag (storage checksums verified)."""
    path = pathlib.Path(path)
    info = _read_metadata(path)
    _verify_checksums(path, info)
    return info


def read_topics(path, wanted: dict) -> tuple:
    """
    Return the topics ``wanted`` ({topic: (allowed message types, ...)}) of any rosbag2 bag.

    Any bag: version 8 or 9, mcap or sqlite3, any length, start and rates. The result is
    ``({topic: TopicSeries}, {other topic: type}, custom_data)``.

    A topic of ``wanted`` absent from the bag is absent from the result (the caller says
    whether it is needed); a topic with another type, a corrupt or truncated bag are a
    :class:`BagError`. Messages are sorted by their time: ``header.stamp`` (when the message
    has a header and the stamp is set), else the bag timestamp, as ``ros2 bag record``
    writes the receive time there.
    """
    from rosbags.highlevel import AnyReader
    path = pathlib.Path(path)
    info = bag_info(path)
    out = {}
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            present = {}
            for c in reader.connections:
                present.setdefault(c.topic, c.msgtype)
            for topic, types in wanted.items():
                if topic in present and present[topic] not in types:
                    raise BagError(f'bag {path}: topic {topic} has type {present[topic]}, '
                                   f'expected {" or ".join(types)}')
            conns = [c for c in reader.connections if c.topic in wanted]
            rows = {topic: [] for topic in wanted if topic in present}
            for conn, ts, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                header = getattr(msg, 'header', None)
                t = _ns(header.stamp) if header is not None else 0
                rows[conn.topic].append((t if t > 0 else int(ts), int(ts), msg))
    except BagError:
        raise
    except Exception as exc:     # rosbags reader errors, sqlite3/mcap/yaml decoding errors
        raise BagError(f'bag {path}: corrupt or truncated ({one_line(exc)})') from None
    for topic, r in rows.items():
        r.sort(key=lambda x: (x[0], x[1]))
        out[topic] = TopicSeries(topic, present[topic], np.array([x[0] for x in r], np.int64),
                                 np.array([x[1] for x in r], np.int64), [x[2] for x in r])
    others = {t: m for t, m in present.items() if t not in wanted}
    return out, others, _custom_data(info)


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _stack(path, topic, arrays, n_dense) -> np.ndarray:
    lengths = {len(a) for a in arrays}
    if len(lengths) != 1:
        raise BagError(f'bag {path}: {topic} messages have different lengths '
                       f'({", ".join(map(str, sorted(lengths)))})')
    n = lengths.pop()
    if n_dense is not None and n != n_dense:
        raise BagError(f'bag {path}: {topic} has {n} values per message, the spacecraft has '
                       f'{n_dense} dense nodes')
    return np.asarray(np.stack(arrays), float)


def list_bags(directory) -> list:
    """
    Return the bag directories directly under ``directory``, sorted.

    ``directory`` itself is the one bag when it holds a metadata.yaml. Every visible
    subdirectory must be a bag: one without metadata.yaml is an error, not skipped (its
    samples would be lost silently).
    """
    d = pathlib.Path(directory)
    if not d.is_dir():
        raise BagError(f'bag directory {d}: does not exist')
    if (d / 'metadata.yaml').is_file():
        return [d]
    subdirs = sorted(p for p in d.iterdir() if p.is_dir() and not p.name.startswith('.'))
    for p in subdirs:
        if not (p / 'metadata.yaml').is_file():
            raise BagError(f'bag {p}: not a rosbag2 bag directory (no metadata.yaml); '
                           f'remove it or restore its metadata')
    return subdirs
