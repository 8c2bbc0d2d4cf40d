"""MAPPO's hyperparameters per shipped config: IPPO's table
(:mod:`dmarl_jax.baselines.ippo.tuned`), confirmed for MAPPO on the same
seeds and budgets (docs/baselines.md)."""

from dmarl_jax.baselines.ippo.tuned import TUNED

__all__ = ["TUNED"]
