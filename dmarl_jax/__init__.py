"""dmarl_jax: distributed (per-joint) tabular RL on multi-link robot arms in JAX."""

__version__ = "0.1.0"
