"""Values found by module name: the learners and the architectures are
packages of one module each, named after the value it holds
(:class:`dmarl_jax.core.registry.Registry`, shared with the reward kinds)."""

from dmarl_jax.core.registry import Registry

__all__ = ["Registry"]
