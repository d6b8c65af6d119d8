"""Shared test setup: repo on sys.path, JAX in float64, a private on-disk cache."""
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# One cache for the whole test session (view factors are ray traced once, then reused).
os.environ.setdefault('THERMAL_PIML_CACHE', str(ROOT / 'build' / 'test-cache'))

import jax  # noqa: E402

jax.config.update('jax_enable_x64', True)
