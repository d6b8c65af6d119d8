"""Shared foundations of every layer: constants, errors, files, paths, threads, JAX settings."""
