"""
Prediction models behind one interface.

The registry of model names, the physical models (hf, lf, persistence), PIML-A/AS, the
ANN, the transfer network, checkpoints.
"""
