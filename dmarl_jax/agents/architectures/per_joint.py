"""One agent per joint, the paper's architecture (MA-SARSA, Fig. 4): agent
j has its own table over its own state (the shared goal reaching index and
its joint's bin, :func:`dmarl_jax.core.observations.observe`) and its own
increments; all agents get the same reward."""

from __future__ import annotations

import jax

from dmarl_jax.agents.base import Architecture
from dmarl_jax.agents.selection import epsilon_greedy


def table_shape(spec) -> tuple:
    """(J agents, 27 x max(bins, 1) states (27 x 27 x max(bins, 1) for
    ``pose`` goals), A actions)."""
    return (spec.n_joints, spec.n_states, spec.n_actions)


def select(rows, epsilon, words, spec, tie_break="random"):
    """Each agent's epsilon-greedy action from its own row and word."""
    del spec
    return jax.vmap(epsilon_greedy, in_axes=(0, None, 0, None))(rows, epsilon, words, tie_break)


ARCHITECTURE = Architecture(
    name="per_joint",
    table_shape=table_shape,
    select_words=lambda spec: spec.n_joints,
    states=lambda obs, spec: obs,
    env_actions=lambda act, spec: act,
    select=select,
)
