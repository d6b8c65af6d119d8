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
Record ROS 2 topics into a rosbag2 bag as ``ros2 bag record`` would (rclpy + rosbags).

For setups without ``ros2 bag`` (the PyPI-wheel install): an rclpy node subscribes to the
requested topics as they appear in the graph (polled, like rosbag2's topic discovery) and
stores every message as received, serialized (CDR), never decoded. What is written
matches rosbag2's recorder:

* the bag time of a message is its receive time: the recorder node's clock with
  ``use_sim_time`` (``/clock``), else the middleware's receive timestamp (system time),
  ``header.stamp`` untouched;
* per topic, the type, its RIHS01 ``type_description_hash`` (the publisher's, from the
  graph), and ``offered_qos_profiles``: the QoS of every publisher when the topic was
  first seen;
* the subscription QoS adapts to the publishers as rosbag2's
  ``Rosbag2QoS::adapt_request_to_offers`` does: reliable only when every
  publisher is reliable, transient-local only when every publisher is (else best effort /
  volatile), so no publisher is incompatible;
* the bag format is :func:`thermal_piml_ros.training.bags.open_bag_writer` (version 9,
  Jazzy), mcap by default, written in a temporary directory and renamed when complete.

Only message types the rosbags Jazzy typestore knows (the ROS 2 standard messages and
this package's interfaces) and whose Python package is importable can be recorded (the
definition goes into the bag); a topic of another type is left out and named at the end.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import importlib
import queue
import threading
import time

from thermal_piml_ros.training import bags

DISCOVERY_PERIOD_S = 0.1
SHUTDOWN_TIMEOUT_S = 10.0


@dataclass
class RecordResult:
    """What :func:`record` wrote."""

    path: str
    counts: dict                           # topic -> messages written
    types: dict                            # topic -> message type
    skipped: dict = field(default_factory=dict)   # topic -> why it was not recorded
    missing: list = field(default_factory=list)   # requested, never published
    seconds: float = 0.0


def _qos_to_rosbags(profile):
    """Convert an rclpy QoSProfile (as discovered) to a rosbags Qos (offered_qos_profiles)."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def enum(cls, value):
        name = getattr(value, 'name', str(value)).upper()
        return cls[name] if name in cls.__members__ else cls.UNKNOWN

    def dur(d):
        ns = int(getattr(d, 'nanoseconds', 0))
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(enum(QosHistory, profile.history), int(profile.depth),
               enum(QosReliability, profile.reliability),
               enum(QosDurability, profile.durability), dur(profile.deadline),
               dur(profile.lifespan), enum(QosLiveliness, profile.liveliness),
               dur(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offered: list):
    """Return the QoS rosbag2 subscribes with, given the publishers' offered profiles."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    reliable = bool(offered) and all(p.reliability == ReliabilityPolicy.RELIABLE
                                     for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for p in offered)
    return QoSProfile(depth=100, reliability=(ReliabilityPolicy.RELIABLE if reliable else
                                              ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched else
                                  DurabilityPolicy.VOLATILE))


def _message_class(msgtype: str):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _type_hash(info, msgtype: str, store) -> str:
    raw = getattr(info, 'topic_type_hash', None)
    text = str(raw) if raw is not None else ''
    return text if text.startswith('RIHS01_') else store.hash_rihs01(msgtype)


def check_topics(topics) -> list:
    """Absolute, distinct topic names, else ValueError (one line)."""
    out = []
    for t in topics:
        if not isinstance(t, str) or not t.startswith('/') or t.endswith('/') or \
                any(c.isspace() for c in t) or '//' in t:
            raise ValueError(f'topic {t!r}: not an absolute ROS topic name (like /ns/topic)')
        if t not in out:
            out.append(t)
    if not out:
        raise ValueError('no topics to record')
    return out


def record(path, topics, *, storage: str = 'mcap', duration_s: float | None = None,
           use_sim_time: bool = False, stop: threading.Event | None = None,
           domain_id: int | None = None) -> RecordResult:
    """
    Record ``topics`` into the bag directory ``path`` until ``duration_s`` or ``stop``.

    Recording ends when ``duration_s`` (wall seconds) have passed or ``stop`` is set
    (SIGINT in the ``record`` command); the bag is complete and renamed onto ``path`` at
    the end, nothing is left on an error.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    topics = check_topics(topics)
    if duration_s is not None and not duration_s > 0:
        raise ValueError(f'--duration must be > 0 s, got {duration_s:g}')
    store = bags.typestore()
    stop = stop or threading.Event()
    inbox: queue.Queue = queue.Queue()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    t0 = time.monotonic()
    result = RecordResult(str(path), {}, {})
    try:
        node = rclpy.create_node('thermal_piml_recorder', context=context,
                                 parameter_overrides=[Parameter('use_sim_time',
                                                                value=bool(use_sim_time))])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spin = threading.Thread(target=executor.spin, daemon=True)
        spin.start()
        try:
            with bags.open_bag_writer(path, storage) as writer:
                conns, subs = {}, []

                def receiver(topic):
                    def callback(raw, info):
                        # as rosbag2: the node clock with use_sim_time, else the
                        # middleware's receive time
                        got = info.get('received_timestamp') if isinstance(info, dict) else 0
                        stamp = (int(got) if got and not use_sim_time
                                 else node.get_clock().now().nanoseconds)
                        inbox.put((topic, stamp, raw))
                    return callback

                def discover():
                    graph = dict(node.get_topic_names_and_types())
                    for topic in topics:
                        if topic in conns or topic in result.skipped or topic not in graph:
                            continue
                        msgtype = graph[topic][0]
                        if msgtype not in store.types:
                            result.skipped[topic] = f'type {msgtype} not in the typestore'
                            continue
                        infos = node.get_publishers_info_by_topic(topic)
                        if not infos:
                            continue
                        try:
                            cls = _message_class(msgtype)
                        except (ImportError, AttributeError, ValueError):
                            result.skipped[topic] = f'no Python message type {msgtype}'
                            continue
                        offered = [i.qos_profile for i in infos]
                        msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
                        conns[topic] = writer.add_connection(
                            topic, msgtype, msgdef=msgdef,
                            rihs01=_type_hash(infos[0], msgtype, store),
                            offered_qos_profiles=[_qos_to_rosbags(p) for p in offered])
                        result.types[topic] = msgtype
                        result.counts[topic] = 0

                        subs.append(node.create_subscription(
                            cls, topic, receiver(topic),
                            subscription_qos(offered), raw=True))

                while not stop.is_set():
                    if duration_s is not None and time.monotonic() - t0 >= duration_s:
                        break
                    discover()
                    _drain(inbox, writer, conns, result, timeout=DISCOVERY_PERIOD_S)
                for sub in subs:
                    node.destroy_subscription(sub)
                _drain(inbox, writer, conns, result, timeout=0.0)
        finally:
            # the spin thread must be out of rcl before the node, the context and, at
            # exit, the middleware go away (else the process can abort in C++)
            executor.shutdown(timeout_sec=SHUTDOWN_TIMEOUT_S)
            spin.join(timeout=SHUTDOWN_TIMEOUT_S)
            if spin.is_alive():
                raise RuntimeError(f'record: the executor did not stop within '
                                   f'{SHUTDOWN_TIMEOUT_S:g} s')
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    result.missing = [t for t in topics if t not in conns and t not in result.skipped]
    result.seconds = time.monotonic() - t0
    return result


def _drain(inbox, writer, conns, result, timeout: float) -> None:
    """Write every queued message (waiting up to ``timeout`` for the first)."""
    try:
        item = inbox.get(timeout=timeout) if timeout > 0 else inbox.get_nowait()
    except queue.Empty:
        return
    while True:
        topic, stamp_ns, raw = item
        writer.write(conns[topic], max(0, int(stamp_ns)), bytes(raw))
        result.counts[topic] += 1
        try:
            item = inbox.get_nowait()
        except queue.Empty:
            return
