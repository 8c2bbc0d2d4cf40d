"""The reward kinds, one module each, named after the kind (the config's
``reward.kind`` value) and holding its
:class:`dmarl_jax.core.reward_base.Reward` as ``REWARD``: its formula, its
success rule, its ``[reward]`` config keys with their defaults, bounds and
docs, its traced parameters and its float32 bound. The config schema, the
build of :class:`RewardParams` and the config checks derive from these
records. A new kind is a new module here plus its test; nothing else names
it.

Shared by every kind: the potential-based shaping term (:func:`shaping`),
whose keys (``reward.shaping*``) the schema lists itself.
"""

from __future__ import annotations

import jax.numpy as jnp

from dmarl_jax.core.registry import Registry, merged, traced_tuple
from dmarl_jax.core.reward_base import LOG2_MAX_MAGNITUDE, Reward, safe_power, within_tolerance
from dmarl_jax.core.rewards.continuous import goal_reward, punishment  # the paper's eq. (4) and (5)

__all__ = [
    "KINDS",
    "LOG2_MAX_MAGNITUDE",
    "NAMES",
    "PARAMS",
    "REWARD_KINDS",
    "Reward",
    "RewardParams",
    "get",
    "goal_reward",
    "potential",
    "punishment",
    "reward",
    "safe_power",
    "shaping",
    "success",
    "within_tolerance",
]

_REGISTRY = Registry(__name__, __path__, "REWARD", "reward kind")
#: Every kind's name, in alphabetical order.
NAMES = REWARD_KINDS = _REGISTRY.names
get = _REGISTRY.get
#: Every kind's Reward, in the order of :data:`NAMES`.
KINDS: tuple[Reward, ...] = _REGISTRY.values()
#: Every kind's ``[reward]`` keys, {key: Param}, in order of declaration.
PARAMS = merged((k.name, k.params) for k in KINDS)
#: The shaping's traced fields and their defaults (read only when a run shapes).
SHAPING_FIELDS = {"shaping_beta": 1.0, "shaping_n": 1.0, "shaping_gamma": 1.0}


def _fields() -> dict:
    out: dict = {}
    for kind in KINDS:
        for field, value in kind.traced({p.key: p.default for p in kind.params}).items():
            if field in out and out[field] != value:
                raise AssertionError(f"reward kind {kind.name!r} defaults {field} to {value}, another to {out[field]}")
            out[field] = value
    return {**out, **SHAPING_FIELDS}


RewardParams = traced_tuple(
    "RewardParams",
    __name__,
    _fields(),
    """Traced reward parameters; every field a float32 scalar.

Every kind's fields (what its ``traced`` makes of the ``[reward]``
section), in the order of :data:`NAMES`, then the shaping's. A kind reads
only its own fields; every field has its kind's default, so a caller that
builds one kind's parameters leaves the others out. The shaping fields are
read only when a run shapes (:func:`shaping`).
""",
)


def reward(kind: str, d, reached, truncated, q_elbow, p):
    """The shared reward of one transition.

    Args:
      kind: one of :data:`NAMES` (static).
      d: distance of the end effector to the goal after the action.
      reached: the goal was reached (the episode terminates).
      truncated: the step limit ended the episode without reaching the goal.
      q_elbow: the angle of joint ``reward.elbow_joint`` (read by the kinds
        whose ``elbow`` is set).
      p: :class:`RewardParams`.

    Returns:
      float32 scalar reward.

    Raises:
      ValueError: an unknown kind (the message lists the kinds).
    """
    return get(kind).reward(d, reached, truncated, q_elbow, p)


def success(kind: str, d, tolerance, q_elbow):
    """Whether a state at distance ``d`` is the goal under ``kind``'s rule
    (the episode terminates there)."""
    return get(kind).success(d, tolerance, q_elbow)


def potential(d, p):
    r"""Progress potential :math:`\Phi(d) = -\beta_\Phi d^{n_\Phi}`."""
    return -safe_power(d, p.shaping_n, p.shaping_beta)


def shaping(d_prev, d, reached, p):
    r"""Potential-based shaping term (Ng, Harada and Russell, 1999).

    .. math:: F = \gamma_s \Phi(d') - \Phi(d), \quad \Phi(d) = -\beta_\Phi d^{n_\Phi}

    added to the reward of any kind: moving towards the goal earns a
    positive F, moving away a negative one. A reached goal is terminal and
    its potential is taken as 0, as the theorem requires of absorbing
    states; a truncated step keeps :math:`\Phi(d')` (the run bootstraps
    there). With :math:`\gamma_s` equal to the agent's gamma this is Ng et
    al.'s shaping, which leaves the optimal policies of the unshaped task
    unchanged; another :math:`\gamma_s` is a heuristic.

    Args:
      d_prev: distance to the goal before the step.
      d: distance after it.
      reached: the step reached the goal (terminal).
      p: parameters (shaping_beta, shaping_n, shaping_gamma).
    """
    phi_next = jnp.where(reached, 0.0, potential(d, p))
    return p.shaping_gamma * phi_next - potential(d_prev, p)
