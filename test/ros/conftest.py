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
Fixtures of the ROS tests: a real node process, real clients, DDS on loopback.

Every test module here gets its own ``ROS_DOMAIN_ID`` (fixture ``ros_domain_id``:
1..101, derived from the pid and the module name) and, for the whole module, the
local-DDS settings in this process (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, that
domain id; autouse fixture ``local_dds``). Child processes get ``ros_env``: the whole
environment (the ros-wheels bootstrapper needs LD_LIBRARY_PATH and its guard variable
together) plus those settings. ``running_node(params, clock=...)`` starts
``thermal_piml_ros.node.estimator_node`` and an rclpy client; node processes are
always stopped in a ``finally``.
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import threading
import time

from helpers import REPO_ROOT as REPO
import pytest
from thermal_piml_ros.common.io_utils import patched_environ

PARAMS_FILE = REPO / 'config' / 'thermal_estimator.yaml'
NODE = '/thermal_estimator'
PY = sys.executable


def domain_id_for(module_name: str) -> int:
    """Pick a ROS_DOMAIN_ID in 1..101 for one test module of this pytest process."""
    salt = sum((i + 1) * ord(c) for i, c in enumerate(module_name))
    return 1 + (os.getpid() * 13 + salt) % 101


def child_env(domain_id: int) -> dict:
    """Return the current environment plus the local-DDS settings, the repo on PYTHONPATH."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO)] + [p for p in
                                                       env.get('PYTHONPATH', '').split(os.pathsep)
                                                       if p])
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


class NodeProcess:
    """``python -m thermal_piml_ros.node.estimator_node`` in its own process."""

    def __init__(self, env: dict, params: dict | None = None,
                 params_file: pathlib.Path | str | None = PARAMS_FILE, ros_args=(),
                 executable=(PY, '-m', 'thermal_piml_ros.node.estimator_node'), cwd=REPO,
                 extra_params_files=()):
        self.log = tempfile.NamedTemporaryFile('w+', prefix='thermal_estimator_',
                                               suffix='.log', delete=False)
        cmd = [*executable, '--ros-args', *ros_args]
        for path in ([params_file] if params_file else []) + list(extra_params_files):
            cmd += ['--params-file', str(path)]
        for k, v in (params or {}).items():
            cmd += ['-p', f'{k}:={v}']
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=self.log,
                                     stderr=subprocess.STDOUT)
        self.returncode = None
        self.stop_seconds = None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_text(self) -> str:
        self.log.flush()
        return pathlib.Path(self.log.name).read_text(errors='replace')

    def stop(self, sig=signal.SIGINT, timeout: float = 10.0):
        """Send ``sig`` and wait; returns (exit status, seconds until exit). Idempotent."""
        if self.returncode is None:
            t = time.monotonic()
            if self.proc.poll() is None:
                self.proc.send_signal(sig)
            try:
                self.returncode = self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.returncode = self.proc.wait()
            self.stop_seconds = time.monotonic() - t
        return self.returncode, self.stop_seconds

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.stop(timeout=5.0)
        with contextlib.suppress(Exception):
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        self.log.close()
        with contextlib.suppress(OSError):
            os.unlink(self.log.name)


class RosClient:
    """An rclpy node in the test process (own context and domain, spun in a thread)."""

    def __init__(self, domain_id: int, node: str = NODE):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import Temperature
        from thermal_piml_interfaces.msg import OrbitState, ThermalLoads, ThermalState
        from thermal_piml_interfaces.srv import PredictTemperatures

        self.rclpy = rclpy
        self.node_path = node
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('acceptance_test_client', context=self.context)
        self.Request = PredictTemperatures.Request
        self.client = self.node.create_client(PredictTemperatures,
                                              f'{node}/predict_temperatures')
        self.lock = threading.Lock()
        self.states = []
        self.diagnostics = []
        self.node.create_subscription(ThermalState, f'{node}/thermal_state', self._state_cb, 50)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag_cb, 50)
        self.loads_pub = self.node.create_publisher(ThermalLoads, f'{node}/thermal_loads', 10)
        self.orbit_pub = self.node.create_publisher(OrbitState, f'{node}/orbit_state', 10)
        self.temp_pub = self.node.create_publisher(Temperature, f'{node}/measured_temperatures',
                                                   100)
        self.ThermalLoads, self.OrbitState, self.Temperature = ThermalLoads, OrbitState, \
            Temperature
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self._clock_stop = None

    def _state_cb(self, msg) -> None:
        with self.lock:
            self.states.append((time.monotonic(), msg))
            del self.states[:-200]

    def _diag_cb(self, msg) -> None:
        with self.lock:
            self.diagnostics.append((time.monotonic(), msg))
            del self.diagnostics[:-200]

    # ------------------------------------------------------------------ helpers
    def wait_for_service(self, timeout: float) -> bool:
        return self.client.wait_for_service(timeout_sec=timeout)

    def call(self, timeout: float = 30.0, **fields):
        """Call ~/predict_temperatures; returns the response (fails the test on timeout)."""
        req = self.Request(**fields)
        future = self.client.call_async(req)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            time.sleep(0.002)
        if not future.done():
            self.client.remove_pending_request(future)
            pytest.fail(f'no answer from predict_temperatures within {timeout:g} s')
        return future.result()

    def wait_for(self, predicate, timeout: float, what: str = 'condition'):
        """Poll ``predicate()`` until it returns something truthy; return it."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            got = predicate()
            if got:
                return got
            time.sleep(0.02)
        pytest.fail(f'timed out after {timeout:g} s waiting for {what}')

    def latest_state(self, after: float = 0.0):
        with self.lock:
            for t, m in reversed(self.states):
                if t >= after:
                    return m
        return None

    def latest_diagnostics(self, after: float = 0.0, prefix: str = 'thermal_estimator:'):
        """
        Return the newest /diagnostics array from the node, or None.

        Only arrays received after ``after`` count; the result is {status name: Status}.
        """
        from thermal_piml_ros.node.diagnostics import from_msg
        with self.lock:
            for t, m in reversed(self.diagnostics):
                if t >= after and any(s.name.startswith(prefix) for s in m.status):
                    return {s.name: from_msg(s) for s in m.status}
        return None

    def publish_measurement(self, frame_id: str, kelvin: float, variance: float = 0.0):
        msg = self.Temperature()
        msg.header.frame_id = frame_id
        msg.temperature = kelvin - 273.15          # sensor_msgs/Temperature is in Celsius
        msg.variance = variance
        self.temp_pub.publish(msg)

    def publish_loads(self, loads) -> None:
        msg = self.ThermalLoads()
        msg.loads_w = [float(x) for x in loads]
        self.loads_pub.publish(msg)

    def start_clock(self, start_s: float = 1000.0, rate_hz: float = 50.0) -> None:
        """Publish /clock (simulated time from ``start_s``, advancing with wall time)."""
        from rosgraph_msgs.msg import Clock
        pub = self.node.create_publisher(Clock, '/clock', 10)
        stop = threading.Event()
        t0 = time.monotonic()

        def run():
            while not stop.is_set():
                t = start_s + time.monotonic() - t0
                msg = Clock()
                msg.clock.sec = int(t)
                msg.clock.nanosec = int((t - int(t)) * 1e9)
                pub.publish(msg)
                stop.wait(1.0 / rate_hz)
        threading.Thread(target=run, daemon=True).start()
        self._clock_stop = stop

    def set_parameters(self, values: dict, timeout: float = 10.0):
        """Call SetParameters on the node; returns the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        cli = self.node.create_client(SetParameters, f'{self.node_path}/set_parameters')
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            req = SetParameters.Request(parameters=[
                Parameter(k, value=v).to_parameter_msg()
                for k, v in values.items()])
            future = cli.call_async(req)
            end = time.monotonic() + timeout
            while not future.done() and time.monotonic() < end:
                time.sleep(0.01)
            assert future.done(), 'set_parameters timed out'
            return future.result().results
        finally:
            self.node.destroy_client(cli)

    def get_parameters(self, names, timeout: float = 10.0) -> dict:
        """Call GetParameters on the node; returns {name: python value} (None: not set)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        cli = self.node.create_client(GetParameters, f'{self.node_path}/get_parameters')
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            future = cli.call_async(GetParameters.Request(names=list(names)))
            self.wait_for(future.done, timeout, 'get_parameters')
            return {n: parameter_value_to_python(v)
                    for n, v in zip(names, future.result().values)}
        finally:
            self.node.destroy_client(cli)

    def list_parameters(self, timeout: float = 10.0) -> list:
        """Call ListParameters on the node (every name, recursively)."""
        from rcl_interfaces.srv import ListParameters
        cli = self.node.create_client(ListParameters, f'{self.node_path}/list_parameters')
        try:
            assert cli.wait_for_service(timeout_sec=timeout)
            future = cli.call_async(ListParameters.Request())
            self.wait_for(future.done, timeout, 'list_parameters')
            return list(future.result().result.names)
        finally:
            self.node.destroy_client(cli)

    def close(self) -> None:
        if self._clock_stop is not None:
            self._clock_stop.set()
        with contextlib.suppress(Exception):
            self.executor.shutdown(timeout_sec=2.0)
        # the spin thread ends before the node goes (as in training/recorder.py): without
        # this join one client's spin thread kept looping with the GIL after close and
        # starved the test process
        self.thread.join(timeout=5.0)
        with contextlib.suppress(Exception):
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            self.rclpy.try_shutdown(context=self.context)


@contextlib.contextmanager
def local_dds_environ(domain_id: int):
    """Set the local-DDS variables in this process for the duration (restored after)."""
    with patched_environ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                          'ROS_DOMAIN_ID': str(domain_id), 'ROS_LOCALHOST_ONLY': None}):
        yield


@contextlib.contextmanager
def start_running_node(env: dict, domain_id: int, params: dict | None = None,
                       startup_timeout: float = 150.0, clock: bool = False,
                       node: NodeProcess | None = None, namespace: str = '',
                       extra_params_files=()):
    """
    Start a node process (or take ``node``) and a client; yield both; always stop both.

    The node runs under ``namespace`` with the shipped parameter file, then
    ``extra_params_files``.
    """
    if node is None:
        ros_args = ('-r', f'__ns:={namespace}') if namespace else ()
        node = NodeProcess(env, params, ros_args=ros_args, extra_params_files=extra_params_files)
    client = None
    try:
        with local_dds_environ(domain_id):
            client = RosClient(domain_id, node=f'{namespace}{NODE}')
            if clock:
                client.start_clock()
            end = time.monotonic() + startup_timeout
            ready = False
            while time.monotonic() < end and node.alive():
                if client.wait_for_service(timeout=1.0):
                    ready = True
                    break
            if not ready:
                pytest.fail(f'thermal_estimator did not start (exit {node.proc.poll()}):\n'
                            f'{node.log_text()[-3000:]}')
            yield node, client
    finally:
        if client is not None:
            client.close()
        node.close()


# ----------------------------------------------------------------------------- fixtures

@pytest.fixture(scope='module')
def ros_domain_id(request) -> int:
    """Give this test module's ROS_DOMAIN_ID."""
    return domain_id_for(request.module.__name__)


@pytest.fixture(scope='module', autouse=True)
def local_dds(ros_domain_id):
    """Local DDS in this process for the whole module (the environment is restored after)."""
    with local_dds_environ(ros_domain_id):
        yield ros_domain_id


@pytest.fixture(scope='module')
def ros_env(ros_domain_id) -> dict:
    """Give the environment of child processes (node, CLI, client scripts) of this module."""
    return child_env(ros_domain_id)


@pytest.fixture(scope='session')
def node_params_file() -> pathlib.Path:
    """Give the shipped parameter file of the node (config/thermal_estimator.yaml)."""
    return PARAMS_FILE


@pytest.fixture(scope='module')
def running_node(ros_env, ros_domain_id):
    """
    Start a node process and a client on this module's domain, as a context manager.

    ``with running_node(params, clock=False) as (node, client):`` gives a
    :class:`NodeProcess` and a :class:`RosClient`; both are stopped when the block ends.
    ``namespace='/sat1'`` starts it under a namespace; ``extra_params_files`` are passed
    after the shipped parameter file. ``env=`` replaces the environment and further
    keywords go to :class:`NodeProcess` (``executable=``, ``params_file=``, ``cwd=``).
    """
    def start(params: dict | None = None, *, startup_timeout: float = 150.0,
              clock: bool = False, env: dict | None = None, namespace: str = '',
              extra_params_files=(), **node_options):
        env = ros_env if env is None else env
        node = NodeProcess(env, params, **node_options) if node_options else None
        return start_running_node(env, ros_domain_id, params, node=node,
                                  startup_timeout=startup_timeout, clock=clock,
                                  namespace=namespace, extra_params_files=extra_params_files)
    return start


@pytest.fixture(scope='module')
def run_client_script(ros_env):
    """
    Run a short Python client script as its own process on this module's domain.

    ``run_client_script(code, timeout=60)`` returns the CompletedProcess.
    """
    def run(code: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
        return subprocess.run([PY, '-c', code], env=ros_env, cwd=REPO, capture_output=True,
                              text=True, timeout=timeout)
    return run


class NamespacedNodeProcess(NodeProcess):
    """The node process started under a namespace (``-r __ns:=NS``), no parameter file."""

    def __init__(self, env: dict, namespace: str, params: dict | None = None):
        super().__init__(env, params, params_file=None, ros_args=('-r', f'__ns:={namespace}'))


@pytest.fixture(scope='module')
def namespaced_node(ros_env):
    """
    Start a node process under a namespace, as a context manager.

    ``with namespaced_node('/sat1', params) as node:``; the node is stopped when the
    block ends; the caller waits for what it needs.
    """
    @contextlib.contextmanager
    def start(namespace: str, params: dict | None = None):
        node = NamespacedNodeProcess(ros_env, namespace, params)
        try:
            yield node
        finally:
            node.close()
    return start
