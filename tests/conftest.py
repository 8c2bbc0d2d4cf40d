"""Test-wide JAX settings: loud failures on silent broadcasting."""

import os

# Tests run on the CPU; a second virtual device is not requested here
# (tests that need several devices start a subprocess with XLA_FLAGS).
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_numpy_rank_promotion", "raise")
