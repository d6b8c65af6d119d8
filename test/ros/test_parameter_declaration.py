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
declare_parameters on a real rclpy node in this process (no node process, no DDS peer).

Each node gets its own context whose arguments are the ``--ros-args`` under test, so
the overrides come from rcl exactly as in the node process: params files keyed ``/**``
or by node name, ``-p`` overrides, a namespace.
"""
from __future__ import annotations

import contextlib
import subprocess
import sys

from helpers import REPO_ROOT
import pytest
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.node import parameters
import yaml


@pytest.fixture
def declared(ros_domain_id, node_params_file, tmp_path, capfd):
    """
    Declare the table on a fresh node made from a params file and ROS arguments.

    Call it with an extra params file's content (or None), ``--ros-args`` items and
    ``options`` (NODE_OPTIONS by default); returns (values, node, stderr so far).
    """
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    stack = contextlib.ExitStack()

    def run(file_params=None, *ros_args, options=parameters.NODE_OPTIONS):
        args = ['test', '--ros-args', '--params-file', str(node_params_file)]
        if file_params is not None:
            path = tmp_path / f'extra_{len(list(tmp_path.iterdir()))}.yaml'
            path.write_text(yaml.safe_dump(file_params))
            args += ['--params-file', str(path)]
        context = rclpy.Context()
        rclpy.init(args=args + list(ros_args), context=context, domain_id=ros_domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        stack.callback(rclpy.try_shutdown, context=context)
        node = Node('thermal_estimator', context=context, start_parameter_services=False,
                    **options)
        stack.callback(node.destroy_node)
        values, _, _ = parameters.declare_parameters(node, load_spacecraft)
        return values, node, capfd.readouterr().err
    with stack:
        yield run


@pytest.mark.ros
def test_unknown_keys_warn_once_and_are_undeclared(declared):
    extra = {'/**': {'ros__parameters': {'camera': {'gain': 2}, 'zz_rate': 1.0,
                                         'publish_rate_hz': 20}}}
    values, node, err = declared(extra, '-r', '__ns:=/sat1')
    lines = [x for x in err.splitlines() if 'does not know' in x]
    assert len(lines) == 1 and lines[0].endswith(': camera.gain, zz_rate'), err
    assert not node.has_parameter('camera.gain') and not node.has_parameter('zz_rate')
    assert values['publish_rate_hz'] == 20.0 and isinstance(values['publish_rate_hz'], float)
    assert node.get_parameter('publish_rate_hz').value == 20.0      # int given, float kept
    assert values['limits.optical_bench.max_k'] == 318.15           # the shipped file
    assert node.describe_parameter('limits.optical_bench.max_k').floating_point_range


@pytest.mark.ros
def test_no_warning_when_every_key_is_known(declared):
    _, _, err = declared(None, '-p', 'use_sim_time:=true', '-p', 'frame_id:=sat_body')
    assert 'does not know' not in err


@pytest.mark.ros
@pytest.mark.parametrize('arg, message', [
    ('publish_rate_hz:=-5.0', "parameter 'publish_rate_hz': must be >= 0.1, got -5"),
    ('frame_id:=/base_link', "parameter 'frame_id': must not start with '/'"),
    ('default_model:=3', "parameter 'default_model': must be a string, got 3"),
    # rcl drops a -p value whose type differs from the file's: this one comes in a file
    ({'limits': {'gimbal_1': {'max_k': 'abc'}}},
     "parameter 'limits.gimbal_1.max_k': must be a number, got 'abc'")])
def test_bad_values_of_known_parameters_still_stop_the_node(declared, arg, message):
    with pytest.raises(parameters.ParameterError) as info:
        if isinstance(arg, dict):
            declared({'/**': {'ros__parameters': arg}})
        else:
            declared(None, '-p', arg)
    assert str(info.value).startswith(message) and '\n' not in str(info.value)


@pytest.mark.ros
def test_a_node_without_the_options_still_gets_the_file_values(declared):
    """Without automatic declaration rclpy applies the overrides at declaration itself."""
    values, node, _ = declared(None, '-p', 'frame_id:=sat_body', options={})
    assert values['frame_id'] == 'sat_body'
    assert values['limits.optical_bench.max_k'] == 318.15


@pytest.mark.ros
def test_an_empty_list_in_a_shared_file_is_no_crash(ros_env, node_params_file, tmp_path):
    """
    Fall back to declaration without automatic overrides when rclpy cannot declare one.

    rclpy cannot declare an empty list (no type) automatically: the node is created
    without that option and still validates the rows (a bad value: exit 2 naming it).
    """
    shared = tmp_path / 'shared.yaml'
    shared.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'plugins': [], 'publish_rate_hz': -5.0}}}))
    r = subprocess.run(
        [sys.executable, '-m', 'thermal_piml_ros.node.estimator_node', '--ros-args',
         '--params-file', str(node_params_file), '--params-file', str(shared)],
        cwd=REPO_ROOT, env=ros_env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-1000:]
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert any('[WARN]' in x and 'parameter names are not checked' in x for x in lines)
    assert lines[-1].startswith("thermal_estimator: error: parameter 'publish_rate_hz'")
    assert 'Traceback' not in r.stderr and 'PARAMETER_NOT_SET' not in r.stderr
