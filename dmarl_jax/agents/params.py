"""The traced learning parameters, :class:`AgentParams`: the keys every
learner reads (learning rate, discount and exploration schedules, initial
Q value), declared here, and every learner's own keys, declared in its
module (:attr:`dmarl_jax.agents.base.Learner.params`). The config schema's
``[agent]`` numbers and the build of AgentParams derive from
:data:`PARAMS`; nothing lists a learner's keys but its module."""

from __future__ import annotations

import math

from dmarl_jax.agents import learners
from dmarl_jax.core.registry import Bounds, Param, merged, traced_tuple

_UNIT: Bounds = {"low": 0, "high": 1}
_UNIT_OPEN0: Bounds = {"low": 0, "high": 1, "low_open": True}
#: The keys every learner reads.
COMMON = (
    Param("alpha", 0.3, "learning rate", **_UNIT_OPEN0),
    Param("alpha_decay", 1.0, "alpha multiplied by this per episode", **_UNIT_OPEN0),
    Param("alpha_min", 0.0, "floor of the alpha schedule", **_UNIT),
    Param("gamma", 1.0, "discount", **_UNIT),
    Param("epsilon", 0.01, "exploration probability", **_UNIT),
    Param("epsilon_decay", 0.99, "epsilon multiplied by this per episode", **_UNIT_OPEN0),
    Param("epsilon_min", 0.0, "floor of the epsilon schedule", **_UNIT),
    Param("q_init", 0.0, "initial Q value", low=-math.inf, high=math.inf),
)
#: Every traced ``[agent]`` key, {key: Param}: :data:`COMMON`, then each
#: learner's own (in the order of :data:`dmarl_jax.agents.learners.NAMES`).
PARAMS = merged([("the agents layer", COMMON)] + [(v.name, v.params) for v in learners.values()])

AgentParams = traced_tuple(
    "AgentParams",
    __name__,
    {k: p.default for k, p in PARAMS.items()},
    """Traced learning parameters, float32 scalars (any can be swept).

One field per key of :data:`PARAMS`, named after it. alpha, alpha_decay,
alpha_min: the learning rate of episode e is max(alpha alpha_decay^e,
alpha_min); likewise epsilon. Then every learner's own (alpha_neg of the
hysteretic learners, lenient_k, lenient_decay and lenient_t0 of the lenient
one, ...). A learner reads only the fields it needs.
""",
)
