r"""Lenient Q-learning (after Wei and Luke, JMLR 2016, simplified).

A positive TD error is always applied; a negative one only with
probability :math:`1 - l`, :math:`l = 1 - e^{-k T(s,a)}`: while (s, a) is
young (hot), a low return is blamed on the teammates' exploration and
forgiven; as its temperature T decays with visits the agent becomes an
ordinary Q-learner. One temperature per (agent, state, action), starting at
``lenient_t0`` and multiplied by ``lenient_decay`` on every update of that
entry, forgiven or not; unlike LMRL2, no temperature diffusion to the
previous state and no leniency-dependent action selection.
"""

import math

import jax.numpy as jnp

from dmarl_jax.agents.base import Learner
from dmarl_jax.agents.td import max_target
from dmarl_jax.core.registry import Param

_LOG2_E = 1.4426950408889634
PARAMS = (
    Param("lenient_k", 2.0, "lenient: leniency 1 - exp(-k T(s, a))", low=0, high=math.inf),
    Param("lenient_decay", 0.995, "lenient: T(s, a) multiplied by this per update", low=0, high=1),
    Param("lenient_t0", 1.0, "lenient: initial temperature", low=0, high=math.inf),
)


def leniency(temperature, k):
    r"""Leniency :math:`l = 1 - e^{-k T(s, a)}` of a (state, action).

    Computed with exp2 (XLA's CPU exp may round differently in vectorised
    and scalar code, which would make a run depend on its batch size).
    """
    return 1.0 - jnp.exp2(-k * temperature * jnp.float32(_LOG2_E))


def lenient_update(delta, alpha, temperature, u, p):
    """(alpha * delta, or 0 for a forgiven negative error; the cooled
    temperature).

    Args:
      delta: TD error.
      alpha: learning rate.
      temperature: T(s, a) before this visit.
      u: a uniform in [0, 1).
      p: AgentParams (lenient_k, lenient_decay).
    """
    apply = (delta >= 0) | (u >= leniency(temperature, p.lenient_k))
    return jnp.where(apply, alpha * delta, 0.0), temperature * p.lenient_decay


def init_temperatures(shape, p):
    """Every entry starts at lenient_t0."""
    return jnp.full(shape, p.lenient_t0, jnp.float32)


LEARNER = Learner(
    name="lenient", target=max_target, update=lenient_update, init_extra=init_temperatures, uniforms=1, params=PARAMS
)
