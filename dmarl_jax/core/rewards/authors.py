r"""The authors' code's reward: eq. (4) at the goal, eq. (5) times an elbow
penalty elsewhere, and the elbow in the success rule.

.. math::

   r = \begin{cases} \beta_g / (1 + d^{n_g}) & \text{at the goal} \\
   -(\beta_s d^{n_s} + \epsilon)\, \mathrm{pen}(q_e) & \text{otherwise} \end{cases}

with pen = 1 when the elbow angle q_e (joint ``reward.elbow_joint``) is
>= 0, otherwise ``elbow_offset + elbow_gain * |q_e in degrees|`` (10 +
0.1 |deg| there). Success: within ``env.tolerance`` of the goal *and* the
elbow >= 0. The keys of eq. (4)/(5) are those of
:mod:`dmarl_jax.core.rewards.continuous`.
"""

import math

import jax.numpy as jnp
import numpy as np

from dmarl_jax.core.registry import Param
from dmarl_jax.core.reward_base import Reward
from dmarl_jax.core.rewards import continuous

PARAMS = continuous.PARAMS + (
    Param("elbow_offset", 10.0, "authors kind: penalty offset", low=0, high=math.inf),
    Param("elbow_gain", 0.1, "authors kind: penalty per degree", low=0, high=math.inf),
)


def traced(rw):
    """The continuous kind's fields, elbow_offset and elbow_gain."""
    return {**continuous.traced(rw), "elbow_offset": rw["elbow_offset"], "elbow_gain": rw["elbow_gain"]}


def elbow_penalty(q_elbow, p):
    """1 when the elbow angle is >= 0, otherwise ``offset + gain * |angle
    in degrees|``."""
    return jnp.where(q_elbow < 0, p.elbow_offset + p.elbow_gain * jnp.abs(jnp.degrees(q_elbow)), 1.0)


def authors_reward(d, reached, truncated, q_elbow, p):
    """r = -(beta_s d^n_s + eps) * pen; eq. (4) (1e8 / (1 + d^2) in the
    authors' code) when reached."""
    del truncated
    return jnp.where(reached, continuous.goal_reward(d, p), continuous.punishment(d, p) * elbow_penalty(q_elbow, p))


def success(d, tolerance, q_elbow):
    """Within tolerance, with the elbow >= 0."""
    return (d <= tolerance) & (q_elbow >= 0)


def max_abs(rw, d):
    """Joint angles stay in [-pi, pi]: the penalty is at most offset + gain * 180."""
    goal, step = continuous.step_bound(rw, d)
    step = step * np.maximum(1.0, rw["elbow_offset"] + rw["elbow_gain"] * 180.0)
    return np.maximum(goal, step)


REWARD = Reward(
    name="authors",
    reward=authors_reward,
    params=PARAMS,
    traced=traced,
    max_abs=max_abs,
    magnitude_keys=continuous.MAGNITUDE_KEYS + ", reward.elbow_offset/elbow_gain",
    success=success,
    elbow=True,
    saturation=continuous.saturation,
)
