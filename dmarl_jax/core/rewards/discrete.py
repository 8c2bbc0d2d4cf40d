"""Discrete rewards: ``goal_value`` at the goal, ``fail_value`` on the step
that hits the step limit, ``step_value`` on every other step (+1, -1 and 0
by default). Success: within ``env.tolerance`` of the goal."""

import jax.numpy as jnp
import numpy as np

from dmarl_jax.core.registry import Param
from dmarl_jax.core.reward_base import Reward

PARAMS = (
    Param("goal_value", 1.0, "discrete kind: reward at the goal"),
    Param("step_value", 0.0, "discrete kind: reward of an ordinary step"),
    Param("fail_value", -1.0, "discrete kind: reward of the step that hits the limit"),
)


def traced(rw):
    return {k: rw[k] for k in ("goal_value", "step_value", "fail_value")}


def discrete_reward(d, reached, truncated, q_elbow, p):
    del d, q_elbow
    return jnp.where(reached, p.goal_value, jnp.where(truncated, p.fail_value, p.step_value))


def max_abs(rw, d):
    """The largest of the three values' magnitudes."""
    del d
    return np.maximum(np.maximum(np.abs(rw["goal_value"]), np.abs(rw["step_value"])), np.abs(rw["fail_value"]))


REWARD = Reward(
    name="discrete",
    reward=discrete_reward,
    params=PARAMS,
    traced=traced,
    max_abs=max_abs,
    magnitude_keys="reward.goal_value/step_value/fail_value",
)
