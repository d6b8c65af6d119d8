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
`thermal-piml record` of the running node becomes a dataset.

The node runs under a namespace (/sat1) with ``use_sim_time``; this test process is the
hardware-in-the-loop simulator: it drives /clock at 500 simulated seconds per wall second
for more than one orbit (~5,700 s) and publishes, at different simulated rates, the dense
truth on /sat1/simulator/thermal_state (ThermalState, every 30 s), the loads (every 20 s)
and the orbit state (every 60 s) to the node, and best-effort sensor readings (every 45 s).
The node publishes its estimate at 0.1 Hz of simulated time. ``record`` writes the bag
(the format rosbag2 writes, checked against the graph's type hashes and QoS), and
``dataset --bags --topics node --namespace /sat1 --truth-topic ...`` builds samples of
both orbits from it.
"""
from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time

from helpers import REPO_ROOT as REPO
import numpy as np
import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]

NS = '/sat1'
NODE = f'{NS}/thermal_estimator'
TRUTH = f'{NS}/simulator/thermal_state'
SPEED = 500.0            # simulated s per wall s
START_S = 1000.0         # simulated time when the simulation starts
PERIODS = {TRUTH: 30.0, f'{NODE}/thermal_loads': 20.0, f'{NODE}/orbit_state': 60.0,
           f'{NODE}/measured_temperatures': 45.0}
BETA = 30.0


class Simulator:
    """The simulated spacecraft: /clock plus truth, loads, orbit and sensor topics."""

    def __init__(self, domain_id: int, sc):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Temperature
        from thermal_piml_interfaces.msg import OrbitState, ThermalLoads, ThermalState
        from thermal_piml_interfaces.srv import PredictTemperatures

        from thermal_piml_ros.geometry.orbit import orbit_period_s
        from thermal_piml_ros.physics.physical_bounds import physical_bounds
        self.rclpy, self.sc = rclpy, sc
        self.types = {'clock': Clock, 'temp': Temperature, 'orbit': OrbitState,
                      'loads': ThermalLoads, 'state': ThermalState}
        self.period_s = orbit_period_s(sc.environment)
        self.max_q = physical_bounds(sc).max_loads_w
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('hil_simulator', context=self.context)
        self.service = self.node.create_client(PredictTemperatures,
                                               f'{NODE}/predict_temperatures')
        self.pubs = {
            '/clock': self.node.create_publisher(Clock, '/clock', 10),
            TRUTH: self.node.create_publisher(ThermalState, TRUTH, 10),
            f'{NODE}/thermal_loads': self.node.create_publisher(ThermalLoads,
                                                                f'{NODE}/thermal_loads', 10),
            f'{NODE}/orbit_state': self.node.create_publisher(OrbitState,
                                                              f'{NODE}/orbit_state', 10),
            f'{NODE}/measured_temperatures': self.node.create_publisher(
                Temperature, f'{NODE}/measured_temperatures', qos_profile_sensor_data),
        }
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        threading.Thread(target=self.executor.spin, daemon=True).start()
        rng = np.random.default_rng(7)
        self.offset_k = rng.uniform(-5.0, 5.0, sc.n_dense)
        self.load_share = rng.uniform(0.01, 0.05, sc.n_dense)
        self.published = dict.fromkeys(PERIODS, 0)

    # the simulated spacecraft (smooth, periodic, within the physical bounds)
    def truth_k(self, t: float) -> np.ndarray:
        return 285.0 + 8.0 * math.sin(2 * math.pi * t / self.period_s) + self.offset_k

    def loads_w(self, t: float) -> np.ndarray:
        phase = 2 * math.pi * t / self.period_s
        return self.max_q * self.load_share * (1.0 + 0.5 * math.cos(phase))

    def _stamp(self, msg, t: float, frame: str = 'base_link'):
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9)) % 1_000_000_000
        msg.header.frame_id = frame
        return msg

    def publish(self, topic: str, t: float) -> None:
        T = self.types
        if topic == TRUTH:
            m = T['state'](model='simulator', surface_names=self.sc.surface_names,
                           nodalization=list(self.sc.dense_nodalization),
                           temperatures_k=self.truth_k(t).tolist())
        elif topic.endswith('thermal_loads'):
            m = T['loads'](loads_w=self.loads_w(t).tolist())
        elif topic.endswith('orbit_state'):
            angle = (360.0 * t / self.period_s) % 360.0
            m = T['orbit'](orbit_number=int(t // self.period_s), beta_deg=BETA,
                           orbit_angle_deg=angle, in_eclipse=bool(150.0 < angle < 210.0))
        else:
            surface = self.sc.surface_names[0]
            m = T['temp'](temperature=float(self.truth_k(t)[0]) - 273.15, variance=0.01)
            self._stamp(m, t, f'{surface}/0')
            self.pubs[topic].publish(m)
            self.published[topic] += 1
            return
        self.pubs[topic].publish(self._stamp(m, t))
        self.published[topic] += 1

    def clock(self, t: float) -> None:
        m = self.types['clock']()
        m.clock.sec = int(t)
        m.clock.nanosec = int(round((t - int(t)) * 1e9)) % 1_000_000_000
        self.pubs['/clock'].publish(m)

    def run(self, end_s: float) -> None:
        """Run simulated time from START_S to ``end_s`` at SPEED; topics at their own rates."""
        due = {topic: START_S for topic in PERIODS}
        w0 = time.monotonic()
        t = START_S
        while t < end_s:
            t = min(end_s, START_S + SPEED * (time.monotonic() - w0))
            self.clock(t)
            for topic, period in PERIODS.items():
                while due[topic] <= t:
                    self.publish(topic, due[topic])
                    due[topic] += period
            time.sleep(0.004)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def recorder_subscribes(node, topic: str) -> bool:
    return any(i.node_name == 'thermal_piml_recorder'
               for i in node.get_subscriptions_info_by_topic(topic))


def wait(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    pytest.fail(f'timed out after {timeout:g} s waiting for {what}')


@pytest.fixture(scope='module')
def recording(tmp_path_factory, namespaced_node, ros_env, ros_domain_id):
    """(bag path, simulator counts, period, the recorder's stdout): one recording."""
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    sc = load_spacecraft(REPO / 'config' / 'spacecraft.yaml')
    bag = tmp_path_factory.mktemp('rec') / 'sat1_bag'
    sim = Simulator(ros_domain_id, sc)
    rec = None
    try:
        with namespaced_node(NS, {'use_sim_time': 'true', 'publish_rate_hz': 0.1}) as node:
            sim.clock(START_S)
            wait(lambda: sim.service.wait_for_service(timeout_sec=0.5) or not node.alive(),
                 150, 'the namespaced node')
            assert node.alive(), node.log_text()[-3000:]
            rec = subprocess.Popen(
                [sys.executable, '-m', 'thermal_piml_ros.cli', 'record', '--node', NS, TRUTH,
                 '/clock', '--out', str(bag), '--use-sim-time'],
                env=ros_env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True)
            # the recorder subscribed to every simulator topic and to the node's estimate
            wait(lambda: all(recorder_subscribes(sim.node, t)
                             for t in list(sim.pubs) + [f'{NODE}/thermal_state'])
                 and all(pub.get_subscription_count() > 0 for pub in sim.pubs.values())
                 or rec.poll() is not None, 60, "the recorder's subscriptions")
            assert rec.poll() is None, rec.communicate()[1]
            for _ in range(50):              # the recorder's clock is /clock before any data
                sim.clock(START_S)
                time.sleep(0.01)
            sim.run(START_S + 1.3 * sim.period_s)
            time.sleep(2.0)                  # the last messages reach the recorder
            rec.send_signal(signal.SIGINT)
            out, err = rec.communicate(timeout=60)
            assert rec.returncode == 0, err
        yield bag, dict(sim.published), sim, out
    finally:
        if rec is not None and rec.poll() is None:
            rec.kill()
        sim.close()


def test_the_bag_is_what_rosbag2_records(recording):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    from thermal_piml_ros.training import bags
    bag, published, sim, out = recording
    period = sim.period_s
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['ros_distro'] == 'jazzy'
    assert meta['storage_identifier'] == 'mcap'
    assert not list(bag.parent.glob('.sat1_bag*'))         # no temporary left
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(PERIODS) | {TRUTH, '/clock', f'{NODE}/thermal_state'} <= set(topics)
    sensors = f'{NODE}/measured_temperatures'      # published best effort (SensorDataQoS)
    for topic, n in published.items():      # every reliable message recorded
        if topic == sensors:                # best effort may drop under load, never add
            assert 0 < topics[topic]['message_count'] <= n, (topic, n)
        else:
            assert topics[topic]['message_count'] == n, (topic, n)
    best_effort = topics[f'{NODE}/measured_temperatures']['topic_metadata']
    assert [q['reliability'] for q in best_effort['offered_qos_profiles']] == ['best_effort']
    assert topics[TRUTH]['topic_metadata']['offered_qos_profiles'][0]['reliability'] == \
        'reliable'
    store = bags.typestore()
    with Reader(bag) as reader:       # the publishers' type hashes (from the graph) are the
        for c in reader.connections:  # ones rosbags computes for the bags `generate` writes
            assert c.digest.startswith('RIHS01_') and c.digest == store.hash_rihs01(c.msgtype)
    # different rates, more than one orbit, bag time = receive time on the /clock time
    with AnyReader([bag], default_typestore=bags.typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == TRUTH]
        pairs = [(ts, reader.deserialize(raw, c.msgtype).header.stamp)
                 for c, ts, raw in reader.messages(connections=conns)]
    stamps = np.array([s.sec + 1e-9 * s.nanosec for _, s in pairs])
    received = np.array([ts for ts, _ in pairs]) / 1e9
    assert stamps[-1] - stamps[0] > period
    np.testing.assert_allclose(np.diff(stamps), PERIODS[TRUTH], atol=1e-6)
    assert np.all(np.abs(received - stamps) < 60.0)        # sim time, not wall time
    n_state = topics[f'{NODE}/thermal_state']['message_count']
    assert n_state > 10, out


def test_the_recording_becomes_a_dataset(recording, tmp_path):
    from helpers import run_cli

    from thermal_piml_ros.training.dataset_format import load_dataset
    bag, published, sim, _ = recording
    period = sim.period_s
    out = tmp_path / 'ds.npz'
    r = run_cli('dataset', '--spacecraft', REPO / 'config' / 'spacecraft.yaml', '--bags', bag,
                '--topics', 'node', '--namespace', NS, '--truth-topic', TRUTH,
                '--cadence', 300, '--max-gap', 90, '--out', out)
    assert r.returncode == 0, r.stderr
    note = [ln for ln in r.stdout.splitlines() if ln.startswith('dataset: bag ')]
    assert len(note) == 1 and 'not used:' in note[0] and f'{NODE}/thermal_state' in note[0]
    ds = load_dataset(out)
    assert set(ds.orbit.tolist()) == {0, 1}                  # train and held-out orbits
    assert len(ds.split('train')) and len(ds.split('test'))
    assert ds.time_s[-1] - ds.time_s[0] > 0.9 * period
    np.testing.assert_allclose(np.diff(ds.time_s), 300.0)
    assert ds.meta['bag_topics']['truth'] == TRUTH
    assert not ds.meta['bag_topics']['truth_is_estimate']
    # T0 and Q are the simulator's truth and loads at the sample times (the first sample
    # is at START_S, where every topic has its first message; linear between messages)
    assert np.all(np.isfinite(ds.T_target)) and ds.T0.shape == (len(ds), sim.sc.n_dense)
    for k in (0, len(ds) // 2, len(ds) - 1):
        t = START_S + ds.time_s[k]
        np.testing.assert_allclose(ds.T0[k], sim.truth_k(t), atol=0.01)
        np.testing.assert_allclose(ds.Q[k], sim.loads_w(t), rtol=1e-3)
        assert ds.orbit[k] == int(t // period) and ds.beta_deg[k] == BETA
        assert ds.orbit_angle_deg[k] == pytest.approx((360.0 * t / period) % 360.0, abs=1e-6)
    # the node's own estimate is truth only when asked, and then with a warning line
    r = run_cli('dataset', '--spacecraft', REPO / 'config' / 'spacecraft.yaml', '--bags', bag,
                '--topics', 'node', '--namespace', NS, '--cadence', 600, '--out', out)
    assert r.returncode == 2 and 'no ground-truth topic' in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    est = tmp_path / 'est.npz'
    r = run_cli('dataset', '--spacecraft', REPO / 'config' / 'spacecraft.yaml', '--bags', bag,
                '--topics', 'node', '--namespace', NS, '--truth-from-estimate',
                '--cadence', 600, '--out', est)
    assert r.returncode == 0, r.stderr
    assert "warning: ground truth is the node's own estimate" in r.stderr
    assert load_dataset(est).meta['bag_topics']['truth_is_estimate'] is True


def test_record_on_system_time_stops_after_its_duration(tmp_path, ros_env, ros_domain_id):
    """Without use_sim_time the bag time is the receive time on the system clock."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import Temperature

    from helpers import run_cli
    from thermal_piml_ros.training import bags
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('probe', context=context)
    pub = node.create_publisher(Temperature, '/probe/temperature', 10)
    stop = threading.Event()

    def publish():
        while not stop.is_set():
            msg = Temperature(temperature=20.0)
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            stop.wait(0.02)
    threading.Thread(target=publish, daemon=True).start()
    bag = tmp_path / 'probe'
    try:
        t0 = time.time_ns()
        r = run_cli('record', '/probe/temperature', '--out', bag, '--duration', 6,
                    '--storage', 'sqlite3', env=ros_env, timeout=60)
        t1 = time.time_ns()
    finally:
        stop.set()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert r.returncode == 0, r.stderr
    assert 'record: ' in r.stdout and '/probe/temperature: ' in r.stdout
    with AnyReader([bag], default_typestore=bags.typestore()) as reader:
        rows = [(ts, reader.deserialize(raw, c.msgtype).header.stamp)
                for c, ts, raw in reader.messages()]
    assert len(rows) > 30            # up to 6 s at 50 Hz, less the recorder's discovery
    received = np.array([ts for ts, _ in rows])
    stamps = np.array([s.sec * 10**9 + s.nanosec for _, s in rows])
    assert np.all((received > t0) & (received < t1))
    assert np.all(received >= stamps) and np.all(received - stamps < 2 * 10**9)
    assert (received[-1] - received[0]) / 1e9 < 6.5


@pytest.mark.parametrize('args,words', [
    (['relative/topic'], 'not an absolute ROS topic name'),
    (['/a', '--duration', '0'], '--duration must be > 0 s'),
    (['/a', '--out-is-a-dir'], 'exists and is not a rosbag2 bag'),
    ([], 'no topics to record'),
])
def test_record_bad_input_one_line_nothing_written(tmp_path, capsys, args, words):
    from thermal_piml_ros.cli.main import main
    out = tmp_path / 'bag'
    if '--out-is-a-dir' in args:
        args = [a for a in args if a != '--out-is-a-dir'] + ['--force']
        out.mkdir()
        (out / 'keep.txt').write_text('mine')
    assert main(['record', *args, '--out', str(out)]) == 2     # refused before rclpy starts
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('thermal-piml record: error:'), err
    assert words in lines[0]
    assert (sorted(p.name for p in out.iterdir()) == ['keep.txt'] if out.exists()
            else not list(tmp_path.iterdir()))
