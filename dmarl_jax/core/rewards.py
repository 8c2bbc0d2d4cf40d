"""Reward functions: the paper's continuous eq. (4)/(5), discrete, and the
authors'-code variant."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import jax.numpy as jnp

REWARD_KINDS = ("continuous", "discrete", "authors")

# 2**this (about 4.2e34) stays finite in float32 (max ~3.4e38) with room for
# sums over an episode; magnitudes are clipped here rather than overflowing.
# config.check_numerics bounds Q values with it.
LOG2_MAX_MAGNITUDE = 115.0
_F32_TINY = float(jnp.finfo(jnp.float32).tiny)


class RewardParams(NamedTuple):
    """Traced reward parameters; every field a float32 scalar.

    ``continuous`` uses goal_beta/goal_n at the goal, step_beta/step_n/step_eps
    elsewhere (the paper uses one beta and one n for both: the config sets
    them equal). ``authors`` uses the same fields plus the elbow penalty.
    ``discrete`` uses goal_value, step_value and fail_value. The shaping
    fields are read only when a run shapes (:func:`shaping`); their defaults
    let callers that never shape leave them out.
    """

    goal_beta: jnp.ndarray
    goal_n: jnp.ndarray
    step_beta: jnp.ndarray
    step_n: jnp.ndarray
    step_eps: jnp.ndarray
    elbow_offset: jnp.ndarray
    elbow_gain: jnp.ndarray
    goal_value: jnp.ndarray
    step_value: jnp.ndarray
    fail_value: jnp.ndarray
    shaping_beta: jnp.ndarray = np.float32(1.0)
    shaping_n: jnp.ndarray = np.float32(1.0)
    shaping_gamma: jnp.ndarray = np.float32(1.0)


def safe_power(d: jnp.ndarray, n: jnp.ndarray, scale: jnp.ndarray) -> jnp.ndarray:
    r"""``scale * d**n`` for d >= 0, n >= 0, scale > 0, computed in log space.

    .. math:: \mathrm{scale}\, d^n = 2^{\log_2 \mathrm{scale} + n \log_2 d}

    The log-magnitude is clipped at 2**115 (about 4.2e34), so a large exponent
    saturates instead of overflowing float32 to inf (config.check_numerics
    bounds what such rewards can add up to); ``0**0`` is 1 and ``0**n`` is 0.
    A tiny d underflows to 0 gracefully: d is floored at float32's smallest
    normal number (below it XLA on CPU flushes to zero and log2 would give
    -inf, whose product with n = 0 is NaN).
    Base 2 on purpose: XLA's CPU ``exp``/``log`` can round differently in
    vectorised and scalar code paths, which would make a run's numbers depend
    on its batch size; ``exp2``/``log2`` do not (tests/test_train.py).
    """
    log_d = jnp.log2(jnp.maximum(d, _F32_TINY))
    n_log_d = jnp.where(n == 0, 0.0, n * log_d)
    mag = jnp.exp2(jnp.minimum(jnp.log2(scale) + n_log_d, LOG2_MAX_MAGNITUDE))
    # The floor would turn scale * 0**n into scale * tiny**n, which a large
    # scale lifts far above 0.
    return jnp.where((d == 0) & (n != 0), 0.0, mag)


def goal_reward(d, p: RewardParams):
    r"""Eq. (4): :math:`\beta / (1 + d^n)`."""
    return p.goal_beta / (1.0 + safe_power(d, p.goal_n, jnp.float32(1.0)))


def punishment(d, p: RewardParams):
    r"""Eq. (5): :math:`-\beta d^n - \epsilon`."""
    return -safe_power(d, p.step_n, p.step_beta) - p.step_eps


def elbow_penalty(q_elbow, p: RewardParams):
    """The authors' code: 1 when the elbow angle is >= 0, otherwise
    ``offset + gain * |angle in degrees|`` (10 + 0.1 |deg| there)."""
    return jnp.where(q_elbow < 0, p.elbow_offset + p.elbow_gain * jnp.abs(jnp.degrees(q_elbow)), 1.0)


def reward(kind: str, d, reached, truncated, q_elbow, p: RewardParams):
    """The shared reward of one transition.

    Args:
      kind: one of :data:`REWARD_KINDS` (static).
      d: distance of the end effector to the goal after the action.
      reached: the goal was reached (the episode terminates).
      truncated: the step limit ended the episode without reaching the goal.
      q_elbow: the elbow joint angle (only ``authors`` reads it).
      p: parameters.

    Returns:
      float32 scalar reward.
    """
    if kind == "continuous":
        return jnp.where(reached, goal_reward(d, p), punishment(d, p))
    if kind == "authors":
        # r = -(beta_s d^n_s) * pen; the goal reward 1e8/(1+d^2) when reached.
        return jnp.where(reached, goal_reward(d, p), punishment(d, p) * elbow_penalty(q_elbow, p))
    if kind == "discrete":
        return jnp.where(reached, p.goal_value, jnp.where(truncated, p.fail_value, p.step_value))
    raise ValueError(f"reward kind must be one of {REWARD_KINDS}, got {kind!r}")


def potential(d, p: RewardParams):
    r"""Progress potential :math:`\Phi(d) = -\beta_\Phi d^{n_\Phi}`."""
    return -safe_power(d, p.shaping_n, p.shaping_beta)


def shaping(d_prev, d, reached, p: RewardParams):
    r"""Potential-based shaping term (Ng, Harada and Russell, 1999).

    .. math:: F = \gamma_s \Phi(d') - \Phi(d), \quad \Phi(d) = -\beta_\Phi d^{n_\Phi}

    added to the reward of eq. (4)/(5) (or any kind): moving towards the
    goal earns a positive F, moving away a negative one. A reached goal is
    terminal and its potential is taken as 0, as the theorem requires of
    absorbing states; a truncated step keeps :math:`\Phi(d')` (the run
    bootstraps there). With :math:`\gamma_s` equal to the agent's gamma this
    is Ng et al.'s shaping, which leaves the optimal policies of the
    unshaped task unchanged; another :math:`\gamma_s` is a heuristic.

    Args:
      d_prev: distance to the goal before the step.
      d: distance after it.
      reached: the step reached the goal (terminal).
      p: parameters (shaping_beta, shaping_n, shaping_gamma).
    """
    phi_next = jnp.where(reached, 0.0, potential(d, p))
    return p.shaping_gamma * phi_next - potential(d_prev, p)
