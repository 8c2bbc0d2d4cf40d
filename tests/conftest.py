"""Test-wide settings: loud failures on silent broadcasting, the CPU, and
the shared helpers of this folder importable from every subfolder."""

import os
import sys
from pathlib import Path

# Tests run on the CPU; a second virtual device is not requested here
# (tests that need several devices start a subprocess with XLA_FLAGS).
os.environ.setdefault("JAX_PLATFORMS", "cpu")
sys.path.insert(0, str(Path(__file__).parent))

import jax

jax.config.update("jax_numpy_rank_promotion", "raise")
