"""MAPPO: IPPO's actors (:mod:`dmarl_jax.baselines.ippo`) with one
centralized critic, in JaxMARL's manner.

The actor, its parameters shared by every joint, acts on each agent's own
continuous observation as IPPO's does; the critic, likewise one parameter
set, sees the env's world state (``env.world_state(state)``, the
single-agent continuous observation of the whole arm) for every agent. With
the shared reward every agent's value, and so its advantage, is then the
same; the probability ratios stay per agent
(:mod:`dmarl_jax.baselines.multi_agent`)::

  python -m dmarl_jax.baselines.mappo --config paper_planar --seeds 64
"""

from __future__ import annotations

from dmarl_jax.baselines import multi_agent
from dmarl_jax.baselines.ppo import Hyper, PPOConfig, episodes
from dmarl_jax.interop.multi_agent import MultiAgentReachEnv

__all__ = ["Hyper", "PPOConfig", "episodes", "make_train"]


def make_train(env: MultiAgentReachEnv, config: PPOConfig):
    """``train(key, hyper=None) -> dict``: one seed's MAPPO run, pure and
    jittable (:func:`dmarl_jax.baselines.multi_agent.make_train` with the
    critic on the world state)."""
    return multi_agent.make_train(env, config, centralized=True)
