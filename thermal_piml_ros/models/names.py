"""
The names of the prediction models: the one list the node, the CLI and training share.

Imports nothing, so a client tool can check a model name without loading a model.
"""

PIML_MODELS = ('piml-a', 'piml-as')                 # transfer network + FD solver
LEARNED_MODELS = PIML_MODELS + ('ann',)             # loaded from checkpoints
PHYSICS_MODELS = ('hf', 'lf', 'persistence')        # need no checkpoint (the fallbacks)
MODEL_NAMES = LEARNED_MODELS + PHYSICS_MODELS
