"""thermal_piml_ros: fast physics-informed spacecraft surface-temperature prediction.

The core (everything directly in this package) imports no ROS; the ROS node
lives in :mod:`thermal_piml_ros.node` and the offline training in the
top-level :mod:`training` package.
"""
__version__ = '0.1.0'
