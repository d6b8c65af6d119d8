<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>thermal_piml_ros</name>
  <version>0.1.0</version>
  <description>Fast spacecraft surface-temperature prediction: a differentiable JAX finite-difference
    conduction + radiation solver with a PyTorch transfer network choosing the nodalization
    (PIML-A / PIML-AS), baselines, an rclpy prediction service and estimator, and offline
    training from rosbag2 recordings and Thermal Desktop exports.</description>
  <maintainer email="thermal-piml@example.com">thermal_piml_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the package maps to one of these keys: test/unit/test_package_xml.py.
       Keys ending in -pip that rosdistro does not have yet: docs/ros_node.md. -->

  <!-- ROS -->
  <depend>rclpy</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rcl_interfaces</depend>
  <depend>thermal_piml_interfaces</depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python, in rosdistro -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- Python, not in rosdistro yet (the python3-<name>-pip convention) -->
  <exec_depend>python3-jax-pip</exec_depend>
  <exec_depend>python3-threadpoolctl-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>builtin_interfaces</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-flake8</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
