"""Geometry: spacecraft files (schema, parser, intersections), per-surface meshes, the orbit."""
