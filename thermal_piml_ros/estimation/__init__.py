"""
Estimation: the node's work that needs no ROS.

Surface limits, the model set, the prediction service core, the Kalman estimator and
the deadline monitor that the node wraps.
"""
