"""
Estimation (no ROS): the parts of the node's work that need no ROS.

Surface limits, the model set, the prediction service core, the Kalman estimator and
the deadline monitor that the node wraps.
"""
