"""Learning: the JAX-PyTorch bridge, the relaxed nodalization (its gradient) and the losses."""
