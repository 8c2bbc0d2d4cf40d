"""The reaching task as a Gymnasium env and vector env (the ``gym`` extra).

:class:`ReachGymEnv` is a ``gymnasium.Env`` over one arm and
:class:`ReachVectorEnv` a ``gymnasium.vector.VectorEnv`` stepping ``num_envs``
arms in one compiled call (``jax.vmap`` over :meth:`ReachEnv.step
<dmarl_jax.core.env.ReachEnv.step>`, which resets a finished episode in the
same step). Both take numpy actions and return numpy observations, so
Stable-Baselines3, CleanRL or RLlib drive them like any Gymnasium env.

They live in :mod:`~dmarl_jax.interop.reach_gym_env` and
:mod:`~dmarl_jax.interop.reach_vector_env`, on the compiled programs of
:mod:`~dmarl_jax.interop.gym_programs`; this module re-exports them.

``import dmarl_jax`` registers ``dmarl_jax/<config>-v0`` for every shipped
config once Gymnasium is imported, before or after it, and never imports
Gymnasium itself (:mod:`dmarl_jax.interop.registration`); importing this
module registers them too (:func:`register_envs`), and so does naming the
module in the id, ``gymnasium.make("dmarl_jax.interop.gymnasium_env:dmarl_jax/paper_scara-v0")``.
``gymnasium.make``'s keyword arguments are config overrides
(:func:`dmarl_jax.interop.make.make`), e.g. ``observation={"kind": "continuous"}``.

Seeding: ``reset(seed=s)`` seeds :attr:`np_random` (``super().reset``) and
draws the episode chain's base key from it, two uint32 words w0, w1, as
``fold_in(key(w0), w1)``; the k-th episode after it (k = 0 for the seeded
reset, +1 for every later ``reset()`` without a seed) draws its goal as
:meth:`ReachEnv.reset_env` does from ``split(fold_in(base, k))[1]``, the key
:meth:`ReachEnv.step` resets with when given ``fold_in(base, k)``. Lane i of
a vector env reset with seed s runs the chain of a single env reset with seed
s + i, automatic resets included, so the vector env's lanes are the episodes
of ``gymnasium.vector.SyncVectorEnv`` over single envs in ``SameStep`` mode.

Episodes end by the env's own rules: ``terminated`` when the goal is reached,
``truncated`` at the config's step limit (``env.max_steps``, also
:attr:`ReachGymEnv.max_steps`). The ids are registered without a TimeLimit
wrapper; ``gymnasium.make(id, max_episode_steps=n)`` adds one, which can only
end episodes earlier.
"""

from __future__ import annotations

import gymnasium

from dmarl_jax.interop import registration
from dmarl_jax.interop.gym_programs import gymnasium_space
from dmarl_jax.interop.reach_gym_env import ReachGymEnv
from dmarl_jax.interop.reach_vector_env import ReachVectorEnv
from dmarl_jax.interop.registration import ENTRY_POINT, NAMESPACE, VECTOR_ENTRY_POINT, VERSION, env_id

__all__ = ["ReachGymEnv", "ReachVectorEnv", "env_id", "gymnasium_space", "register_envs"]
__all__ += ["ENTRY_POINT", "NAMESPACE", "VECTOR_ENTRY_POINT", "VERSION"]


def register_envs() -> list[str]:
    """Register ``dmarl_jax/<name>-v0`` for every shipped config
    (``dmarl_jax.config.shipped()``), with :class:`ReachGymEnv` as entry
    point and :class:`ReachVectorEnv` as vector entry point, no TimeLimit
    wrapper (the env truncates at its own step limit). Ids already in the
    registry are left as they are. Called on import of this module
    (:func:`dmarl_jax.interop.registration.register_envs`).

    Returns:
      The ids this call registered.
    """
    return registration.register_envs(gymnasium)


register_envs()
