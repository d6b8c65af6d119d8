"""
The ROS 2 face of thermal_piml_ros (rclpy): the ``thermal_estimator`` node and its tools.

* :mod:`.estimator_node` -- the node (service, estimator topic, /diagnostics);
* :mod:`.parameters` -- its parameter table and validation;
* :mod:`.diagnostics` -- REP-107 status building;
* :mod:`.planner_client`, :mod:`.health_monitor`, :mod:`.load_test` -- separate-process
  clients (a planner, a health monitor, a load benchmark).

Importing this package imports no ROS; the modules that need rclpy import it themselves.
"""
