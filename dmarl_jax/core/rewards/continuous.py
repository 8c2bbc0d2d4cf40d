r"""The paper's continuous reward: eq. (4) at the goal, eq. (5) elsewhere.

.. math::

   r = \begin{cases} \beta_g / (1 + d^{n_g}) & \text{at the goal} \\
   -\beta_s d^{n_s} - \epsilon & \text{otherwise} \end{cases}

The paper uses one beta and one n for both (``reward.beta``, ``reward.n``);
``goal_beta``, ``goal_n``, ``step_beta`` and ``step_n`` split them.
Success: the distance is within ``env.tolerance``.
"""

import math

import jax.numpy as jnp
import numpy as np

from dmarl_jax.core.registry import Bounds, Param
from dmarl_jax.core.reward_base import Reward, power_bound, safe_power

_N: Bounds = {"low": 0, "high": 64}
_POS: Bounds = {"low": 0, "high": math.inf, "low_open": True}
PARAMS = (
    Param("beta", 1.0, "eq. (4)/(5) beta, for goal and punishment unless split", **_POS),
    Param("n", 2.0, "eq. (4)/(5) exponent n, unless split", **_N),
    Param("epsilon", 0.0, "eq. (5) constraint term epsilon", low=0, high=math.inf),
    Param("goal_beta", None, "eq. (4) beta (default: beta)", **_POS),
    Param("goal_n", None, "eq. (4) n (default: n)", **_N),
    Param("step_beta", None, "eq. (5) beta (default: beta)", **_POS),
    Param("step_n", None, "eq. (5) n (default: n)", **_N),
)


def _pick(rw, key, fallback):
    return rw[key] if rw[key] is not None else rw[fallback]


def traced(rw):
    """goal_beta, goal_n, step_beta, step_n (beta and n unless split) and
    step_eps."""
    return {
        "goal_beta": _pick(rw, "goal_beta", "beta"),
        "goal_n": _pick(rw, "goal_n", "n"),
        "step_beta": _pick(rw, "step_beta", "beta"),
        "step_n": _pick(rw, "step_n", "n"),
        "step_eps": rw["epsilon"],
    }


def goal_reward(d, p):
    r"""Eq. (4): :math:`\beta / (1 + d^n)`."""
    return p.goal_beta / (1.0 + safe_power(d, p.goal_n, jnp.float32(1.0)))


def punishment(d, p):
    r"""Eq. (5): :math:`-\beta d^n - \epsilon`."""
    return -safe_power(d, p.step_n, p.step_beta) - p.step_eps


def continuous_reward(d, reached, truncated, q_elbow, p):
    """Eq. (4) where the goal is reached, eq. (5) elsewhere (truncated or not)."""
    del truncated, q_elbow
    return jnp.where(reached, goal_reward(d, p), punishment(d, p))


def step_bound(rw, d):
    """(bound on eq. (4), bound on |eq. (5)|) up to distance d >= 1:
    beta / (1 + d^n) <= beta, and beta d^n + epsilon with the saturation
    of :func:`~dmarl_jax.core.reward_base.safe_power`."""
    t = traced(rw)
    return t["goal_beta"], power_bound(t["step_beta"], t["step_n"], d) + rw["epsilon"]


def max_abs(rw, d):
    goal, step = step_bound(rw, d)
    return np.maximum(goal, step)


def saturation(rw):
    """eq. (5)'s scale saturates at 2**115."""
    key = "reward.step_beta" if rw["step_beta"] is not None else "reward.beta"
    return key, _pick(rw, "step_beta", "beta"), "eq. (5)"


MAGNITUDE_KEYS = "reward.beta (goal_beta, step_beta), reward.n (step_n), reward.epsilon"

REWARD = Reward(
    name="continuous",
    reward=continuous_reward,
    params=PARAMS,
    traced=traced,
    max_abs=max_abs,
    magnitude_keys=MAGNITUDE_KEYS,
    saturation=saturation,
)
