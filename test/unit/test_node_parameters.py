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
The node's parameter table without ROS: frame_id, unknown names, the launch file.

The declaration on a real rclpy node is tested in test/ros/test_parameter_declaration.py
and with node processes in test/ros/test_node_namespace.py.
"""
from __future__ import annotations

import ast
import re

from helpers import REPO_ROOT
from hypothesis import given
from hypothesis import strategies as st
import pytest
from thermal_piml_ros.common.constants import BODY_FRAME_ID
from thermal_piml_ros.node import parameters
from thermal_piml_ros.training import bags

FRAME_ROW = parameters.rows_by_name(parameters.phase1_rows())['frame_id']


def test_one_frame_for_the_live_state_and_the_bags():
    assert BODY_FRAME_ID == 'base_link'                     # REP-105 body frame
    assert FRAME_ROW.default == BODY_FRAME_ID == bags.FRAME_ID
    assert not FRAME_ROW.read_only                          # ros2 param set frame_id ...
    doc = (REPO_ROOT / 'docs' / 'ros_node.md').read_text()
    assert '| `frame_id` | `base_link` |' in doc


@pytest.mark.parametrize('frame', ['base_link', 'sat1_base_link', 'sat1/base_link', 'b'])
def test_frame_ids_tf2_accepts_are_accepted(frame):
    assert parameters.value_problem(FRAME_ROW, frame) is None


@pytest.mark.parametrize('frame, why', [('', 'empty'), ('/base_link', "start with '/'"),
                                        ('base link', 'whitespace'), ('base\tlink', 'white'),
                                        ('a\x00b', 'control'), (5, 'string')])
def test_bad_frame_ids_are_refused_naming_why(frame, why):
    problem = parameters.value_problem(FRAME_ROW, frame)
    assert problem is not None and why in problem and '\n' not in problem


@given(st.text(max_size=40))
def test_frame_id_check_accepts_exactly_the_plain_relative_names(text):
    plain = bool(text) and not text.startswith('/') and all(
        c.isprintable() and not c.isspace() for c in text)
    assert (parameters.value_problem(FRAME_ROW, text) is None) == plain


def test_unknown_names_leave_out_the_table_and_rclpys_own():
    known = {'publish_rate_hz', 'limits.main_1.max_k'}
    names = ['publish_rate_hz', 'use_sim_time', 'start_type_description_service',
             'qos_overrides./diagnostics.publisher.depth', 'limits.main_1.max_k',
             'zeta', 'camera.exposure_ms']
    assert parameters.unknown_names(names, known) == ['camera.exposure_ms', 'zeta']


def test_the_unknown_warning_is_one_line_naming_them_and_bounded():
    few = parameters.unknown_warning(['a.b', 'c'])
    assert '\n' not in few and few.endswith(': a.b, c') and '2 parameter(s)' in few
    many = parameters.unknown_warning([f'p{i:03d}' for i in range(500)])
    assert '\n' not in many and 'p009' in many and 'p010' not in many
    assert '(and 490 more)' in many and len(many) < 400


def test_no_rclpy_private_attributes_are_used():
    """The node reads overrides through the public API (has/get/list/undeclare)."""
    private = re.compile(r"_parameter_overrides|\._parameters\b|'_parameters'")
    offenders = [str(p.relative_to(REPO_ROOT))
                 for d in ('thermal_piml_ros', 'training', 'launch', 'scripts')
                 for p in sorted((REPO_ROOT / d).rglob('*.py'))
                 if private.search(p.read_text())]
    assert offenders == []


def test_the_launch_file_takes_a_namespace_argument():
    """launch_ros is not in the PyPI wheels: the file is checked as source."""
    tree = ast.parse((REPO_ROOT / 'launch' / 'thermal_estimator.launch.py').read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Name)]
    declared = {c.args[0].value: {k.arg: ast.literal_eval(k.value) for k in c.keywords
                                  if k.arg == 'default_value'
                                  and isinstance(k.value, ast.Constant)}
                for c in calls if c.func.id == 'DeclareLaunchArgument'}
    assert declared['namespace'] == {'default_value': ''}
    assert {'params_file', 'use_sim_time'} <= set(declared)
    (node,) = [c for c in calls if c.func.id == 'Node']
    kw = {k.arg: k.value for k in node.keywords}
    ns = kw['namespace']
    assert isinstance(ns, ast.Call) and ns.func.id == 'LaunchConfiguration'
    assert ns.args[0].value == 'namespace'
    assert ast.literal_eval(kw['name']) == 'thermal_estimator'
