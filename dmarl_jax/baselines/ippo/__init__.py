"""IPPO: independent PPO with the arm's joints as agents, in JaxMARL's
manner, beside the centralized PPO of :mod:`dmarl_jax.baselines.ppo`.

Each joint is an agent of
:func:`dmarl_jax.make_multi_agent` ``(name, observation={"kind": "continuous"})``
and sees its own joint's features, the task's shared ones and its one-hot
id. One actor and one critic, their parameters shared by every joint, act
and judge on that observation alone; all joints get the shared reward, and
the advantages, the bootstrap of truncated steps and the probability ratios
are per agent (:mod:`dmarl_jax.baselines.multi_agent`). The hyperparameters
are :class:`~dmarl_jax.baselines.ppo.PPOConfig`'s, traced as PPO's so that a
search vmaps candidates; the output is PPO's, scored by
:func:`dmarl_jax.baselines.ppo.episodes` and :mod:`dmarl_jax.baselines.scoring`::

  python -m dmarl_jax.baselines.ippo --config paper_planar --seeds 64
"""

from __future__ import annotations

from dmarl_jax.baselines import multi_agent
from dmarl_jax.baselines.ppo import Hyper, PPOConfig, episodes
from dmarl_jax.interop.multi_agent import MultiAgentReachEnv

__all__ = ["Hyper", "PPOConfig", "episodes", "make_train"]


def make_train(env: MultiAgentReachEnv, config: PPOConfig):
    """``train(key, hyper=None) -> dict``: one seed's IPPO run, pure and
    jittable (:func:`dmarl_jax.baselines.multi_agent.make_train` with each
    agent's critic on its own observation)."""
    return multi_agent.make_train(env, config, centralized=False)
