"""Evaluation of every model on the held-out orbits: metrics, rollouts, figures, the report."""
