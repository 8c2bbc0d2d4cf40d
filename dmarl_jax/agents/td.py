r"""TD errors and targets of one transition of one agent (rlax-style
names: ``q_tm1`` at s_{t-1}, ``q_t`` at s_t).

The training loop calls :func:`td_error` for every agent (vmapped) with the
value ``q_tm1_a`` = Q(s_{t-1}, a_{t-1}) it gathered and the row ``q_t`` it
gathered at s_t for the selection of a_t; the learner's target reads that
row. Shape checks (chex) run at trace time only.

.. math:: \delta = r_t + \gamma_t\, \mathrm{target}(Q(s_t, \cdot), a_t) - Q(s_{t-1}, a_{t-1})

with :math:`\gamma_t` = 0 at a termination the learner must not bootstrap
over, and :math:`\gamma` otherwise (truncation included).
"""

from __future__ import annotations

import chex
import jax.numpy as jnp

from dmarl_jax.agents.base import Learner
from dmarl_jax.agents.selection import action_value, greedy_probabilities, row_max


def sarsa_target(q_t, a_t, epsilon=None, tie_break="random"):
    """Q(s_t, a_t) of the action selected next (paper Fig. 2 and 4)."""
    del epsilon, tie_break
    return action_value(q_t, a_t)


def max_target(q_t, a_t=None, epsilon=None, tie_break="random"):
    """max_a Q(s_t, a), eq. (1) (Q-learning)."""
    del a_t, epsilon, tie_break
    return row_max(q_t)


def expected_target(q_t, a_t=None, epsilon=0.0, tie_break="random"):
    r""":math:`\sum_a \pi(a \mid s_t) Q(s_t, a)` under the epsilon-greedy
    policy the agent acts with (expected SARSA, van Seijen et al. 2009)."""
    del a_t
    return jnp.sum(greedy_probabilities(q_t, epsilon, tie_break) * q_t)


def td_error(learner: Learner, q_tm1_a, r_t, discount_t, q_t, a_t, epsilon, tie_break: str = "random"):
    """TD error of one transition of one agent.

    Args:
      learner: whose target bootstraps.
      q_tm1_a: Q(s_{t-1}, a_{t-1}), scalar.
      r_t: reward, scalar.
      discount_t: gamma, or 0 where s_t is terminal and not bootstrapped.
      q_t: [A] Q values at s_t.
      a_t: action selected at s_t (int32 scalar).
      epsilon: exploration rate of the episode (expected SARSA's policy).
      tie_break: the selection's tie-break (static).

    Returns:
      float32 scalar delta.
    """
    chex.assert_rank([q_tm1_a, r_t, discount_t, q_t, a_t], [0, 0, 0, 1, 0])
    return r_t + discount_t * learner.target(q_t, a_t, epsilon, tie_break) - q_tm1_a
