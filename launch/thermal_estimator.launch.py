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
Launch the thermal_estimator node with the shipped parameters.

For users with a full ROS 2 Jazzy install (launch, launch_ros); nothing in this
package depends on this file (the PyPI wheels have no launch):

    ros2 launch thermal_piml_ros thermal_estimator.launch.py
    ros2 launch thermal_piml_ros thermal_estimator.launch.py namespace:=sat1 \
        params_file:=/my/params.yaml use_sim_time:=true

The shipped parameter file is keyed ``/**:``, so it applies under any namespace.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    """Declare the launch arguments and the thermal_estimator node."""
    share = get_package_share_directory('thermal_piml_ros')
    params = LaunchConfiguration('params_file')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the node (e.g. sat1; empty: none)'),
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'config', 'thermal_estimator.yaml'),
            description='thermal_estimator parameters (a /**: ros__parameters: file)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock instead of the system clock'),
        Node(package='thermal_piml_ros', executable='thermal_estimator',
             name='thermal_estimator', namespace=LaunchConfiguration('namespace'),
             output='screen', emulate_tty=True,
             parameters=[params,
                         {'use_sim_time': ParameterValue(use_sim_time, value_type=bool)}]),
    ])
