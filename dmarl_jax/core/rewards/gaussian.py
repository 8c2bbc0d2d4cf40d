r"""A Gaussian reward of the distance, at every step:

.. math:: r = \beta\, e^{-d^2 / \sigma^2}

beta (``reward.gaussian_beta``) at the goal itself, beta / e at distance
sigma (``reward.gaussian_sigma``), towards 0 far away; the same formula on
the step that reaches the goal (which ends the episode, as with every kind)
and on a truncated step. Success: within ``env.tolerance`` of the goal.

Every reward is positive, so with ``agent.gamma`` = 1 a longer episode
earns more: the goal's pull comes from the discount (gamma < 1) or from
shaping (``reward.shaping``). |r| <= beta at any distance.
"""

import math

import jax.numpy as jnp
import numpy as np

from dmarl_jax.core.registry import Bounds, Param
from dmarl_jax.core.reward_base import LOG2_E, Reward

_POS: Bounds = {"low": 0, "high": math.inf, "low_open": True}
PARAMS = (
    Param("gaussian_beta", 1.0, "gaussian kind: beta of beta exp(-d^2 / sigma^2), the reward at the goal", **_POS),
    Param("gaussian_sigma", 1.0, "gaussian kind: sigma, the distance where the reward falls to beta / e", **_POS),
)


def traced(rw):
    return {"gaussian_beta": rw["gaussian_beta"], "gaussian_sigma": rw["gaussian_sigma"]}


def gaussian_reward(d, reached, truncated, q_elbow, p):
    """beta exp(-(d / sigma)^2), computed with exp2 (XLA's CPU exp may round
    differently in vectorised and scalar code). d / sigma first: a huge
    ratio squares to inf and the reward to 0, never NaN."""
    del reached, truncated, q_elbow
    x = d / p.gaussian_sigma
    return p.gaussian_beta * jnp.exp2(-(x * x) * jnp.float32(LOG2_E))


def max_abs(rw, d):
    """exp(-x) <= 1: |r| <= beta."""
    del d
    return np.asarray(rw["gaussian_beta"], np.float64)


REWARD = Reward(
    name="gaussian",
    reward=gaussian_reward,
    params=PARAMS,
    traced=traced,
    max_abs=max_abs,
    magnitude_keys="reward.gaussian_beta",
)
