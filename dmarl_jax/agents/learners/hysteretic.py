r"""Hysteretic SARSA: the SARSA target with two learning rates (after
Matignon, Laurent and Le Fort-Piat 2007).

.. math::

   Q(s, a) \leftarrow Q(s, a) + \begin{cases} \alpha\,\delta & \delta \ge 0 \\
   \alpha_{neg}\,\delta & \delta < 0 \end{cases}

A smaller :math:`\alpha_{neg}` makes an agent slow to unlearn what a
teammate's exploration made look bad.
"""

import jax.numpy as jnp

from dmarl_jax.agents.base import Learner
from dmarl_jax.agents.td import sarsa_target
from dmarl_jax.core.registry import Param

#: The rate of negative TD errors (``agent.alpha_neg``; hysteretic Q-learning's too).
ALPHA_NEG = Param("alpha_neg", 0.03, "hysteretic: learning rate of negative TD errors", low=0, high=1, low_open=True)


def hysteretic_update(delta, alpha, extra_sa, u, p):
    """alpha * delta for delta >= 0, p.alpha_neg * delta otherwise."""
    del u
    return jnp.where(delta >= 0, alpha, p.alpha_neg) * delta, extra_sa


LEARNER = Learner(
    name="hysteretic",
    target=sarsa_target,
    update=hysteretic_update,
    rate_keys=("alpha", "alpha_neg"),
    params=(ALPHA_NEG,),
)
