"""Offline training side of thermal_piml_ros: data generation, datasets, training, evaluation."""
