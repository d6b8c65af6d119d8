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
The ROS 2 face of thermal_piml_ros (rclpy): the ``thermal_estimator`` node and its tools.

* :mod:`.estimator_node` -- the node (service, estimator topic, /diagnostics);
* :mod:`.parameters` -- its parameter table and validation;
* :mod:`.diagnostics` -- REP-107 status building;
* :mod:`.planner_client`, :mod:`.health_monitor`, :mod:`.load_test` -- separate-process
  clients (a planner, a health monitor, a load benchmark).

Importing this package imports no ROS; the modules that need rclpy import it themselves.
"""
