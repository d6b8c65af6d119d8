"""Radiation: ray tracer, view factors, environment loads, Gebhart factors, the disk cache."""
