"""Estimation (no ROS): surface limits, the model set, the prediction service core, the
Kalman estimator and the deadline monitor that the node wraps.
"""
