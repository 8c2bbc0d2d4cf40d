"""The centralized baseline: one agent over the product of the per-joint
states and the joint action (the "classical RL" the paper argues against).

The per-joint agent j sees ``s_j = g * nb + b_j`` (goal reaching index g,
shared by all, and its own joint bin b_j; nb = max(n_bins, 1)). The single
centralized agent sees every joint's bin and the goal index once (it is
shared, so it is not repeated per joint) and picks one action per joint:

- state  ``s_c = g * nb**J + sum_j b_j * nb**j``, in ``[0, 27 nb**J)``;
- action ``a_c = sum_j a_j * A**j``, in ``[0, A**J)``; the environment still
  receives the decoded per-joint actions.

All functions are pure and work on int32 arrays; the sizes they index are
bounded by the table-size guard of :mod:`dmarl_jax.config.sizes`, so
``27 nb**J`` and ``A**J`` fit in int32 whenever a config is accepted.
"""

from __future__ import annotations

import jax.numpy as jnp

from dmarl_jax.agents.base import Architecture
from dmarl_jax.agents.selection import kth_true
from dmarl_jax.core import observations


def n_states(n_joints: int, n_bins, n_goal: int = observations.N_GOAL_INDICES) -> int:
    """States of the centralized table: n_goal * nb**J (27 goal reaching
    indices, 729 for ``pose`` goals; nb the largest bin count, at least 1)."""
    return n_goal * observations.max_bins(n_bins) ** n_joints


def n_actions(n_joints: int, n_actions_per_joint: int) -> int:
    """Actions of the centralized table: A**J."""
    return n_actions_per_joint**n_joints


def table_shape(spec) -> tuple:
    """(1 agent, 27 nb**J states, A**J joint actions)."""
    return (1, n_states(spec.n_joints, spec.n_bins, spec.n_goal_indices), n_actions(spec.n_joints, spec.n_actions))


def _powers(base: int, n: int) -> jnp.ndarray:
    return jnp.asarray([base**j for j in range(n)], jnp.int32)


def encode_state(obs: jnp.ndarray, n_bins) -> jnp.ndarray:
    """[J] per-joint states -> [1] centralized state.

    Every per-joint state carries the same goal index ``obs_j // nb``; it is
    taken from joint 0.
    """
    nb = observations.max_bins(n_bins)
    J = obs.shape[-1]
    g = obs[..., 0] // nb
    bins = obs % nb
    s = g * nb**J + jnp.sum(bins * _powers(nb, J), axis=-1)
    return s[..., None].astype(jnp.int32)


def decode_action(a_c: jnp.ndarray, n_joints: int, n_actions_per_joint: int) -> jnp.ndarray:
    """[1] joint action -> [J] per-joint actions: joint j's action is digit
    j of ``a_c`` in base A."""
    A = n_actions_per_joint
    return ((a_c // _powers(A, n_joints)) % A).astype(jnp.int32)


def epsilon_greedy(
    q: jnp.ndarray, epsilon, words: jnp.ndarray, n_joints: int, n_actions_per_joint: int, tie_break: str = "random"
) -> jnp.ndarray:
    """Epsilon-greedy choice of a joint action from J + 1 uint32 words.

    :func:`dmarl_jax.agents.selection.epsilon_greedy` picks with 16 random
    bits, which cannot index A**J actions once A**J exceeds 65536 (and its
    int32 products would overflow). Here: word 0's high 16 bits decide
    exploration as there; an exploring action draws each joint's digit from
    word j's low 16 bits (uniform over the A**J joint actions); a greedy one
    picks among the tied maxima with word J's 24 high bits (random
    tie-break; a fresh table ties everywhere, so it explores) or takes the
    first of them.

    Args:
      q: [A**J] the centralized agent's action values at its state.
      epsilon: probability of a random joint action.
      words: [J + 1] uint32.
      n_joints, n_actions_per_joint: J and A (static).
      tie_break: ``random`` or ``first`` (static).

    Returns:
      int32 joint action index.
    """
    A = n_actions_per_joint
    hi = (words[0] >> 16).astype(jnp.float32) * jnp.float32(1.0 / 65536.0)
    explore = hi < epsilon
    lo = (words[:n_joints] & jnp.uint32(0xFFFF)).astype(jnp.int32)
    digits = (lo * A) >> 16  # as the per-joint selection: exact for A < 32768
    random_action = jnp.sum(digits * _powers(A, n_joints))
    ties = q == jnp.max(q)
    if tie_break == "first":
        greedy = kth_true(ties, 0)
    else:
        n_ties = jnp.sum(ties.astype(jnp.int32))
        u = (words[n_joints] >> 8).astype(jnp.float32) * jnp.float32(2.0**-24)
        k = jnp.minimum((u * n_ties.astype(jnp.float32)).astype(jnp.int32), n_ties - 1)
        greedy = kth_true(ties, k)
    return jnp.where(explore, random_action, greedy).astype(jnp.int32)


def select(rows, epsilon, words, spec, tie_break="random"):
    """[1] the joint action of the one agent, from its row rows[0]."""
    return epsilon_greedy(rows[0], epsilon, words, spec.n_joints, spec.n_actions, tie_break)[None]


ARCHITECTURE = Architecture(
    name="centralized",
    table_shape=table_shape,
    select_words=lambda spec: spec.n_joints + 1,
    states=lambda obs, spec: encode_state(obs, spec.n_bins),
    env_actions=lambda act, spec: decode_action(act, spec.n_joints, spec.n_actions),
    select=select,
)
