"""The values the agents layer is made of: learners and architectures as
small records of pure functions (after optax's
``GradientTransformation(init, update)``); the traced learning parameters
they read are :class:`dmarl_jax.agents.params.AgentParams`.

A learner says how one agent learns from one transition: its TD target and
the increment it adds to Q(s, a) (plus any extra per-entry table, such as
the lenient learner's temperatures). An architecture says how agents are
laid out over the joints: how many tables, how the env's per-joint
observation becomes each table's state, how a table's action becomes joint
increments, and how actions are selected. Training, control, memory
planning and validation ask these values; nothing else in the library
names a learner or an architecture.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

#: Ways to break ties among equal maximal Q values: uniformly at random
#: (default), or the lowest action index (MATLAB's ``max``, as the authors'
#: code; with Q = 0 everywhere at the start this favours action 0).
TIE_BREAKS = ("random", "first")


class Learner(NamedTuple):
    """A tabular TD learner, for one agent and one transition.

    Attributes:
      name: the config's ``agent.learner`` value.
      target: ``target(q_t [A], a_t, epsilon, tie_break) -> scalar``, the
        value bootstrapped at s_t (SARSA: Q(s_t, a_t); Q-learning:
        max_a Q(s_t, a); expected SARSA: the epsilon-greedy expectation).
      update: ``update(delta, alpha, extra_sa, u, p) -> (increment,
        extra_sa')``: what is added to Q(s_{t-1}, a_{t-1}) for TD error
        ``delta`` at learning rate ``alpha``, and the new value of the
        learner's extra table at that entry (None when it has none). ``u``
        is a uniform in [0, 1) when ``uniforms`` is 1, else None; ``p`` the
        :class:`~dmarl_jax.agents.params.AgentParams`, which holds the
        learner's own ``params`` under their keys' names.
      init_extra: ``init_extra(shape, p) -> [N, S, A]`` extra table (e.g.
        temperatures), or None.
      uniforms: random uniforms one agent draws per step (0 or 1).
      rate_keys: the ``agent.*`` config keys whose values the learner uses
        as learning rates (for the float32 bound of the config checks).
      params: the ``agent.*`` config keys the learner adds
        (:class:`~dmarl_jax.core.registry.Param`: default, bounds, doc),
        each a traced float32 field of AgentParams of its name; two
        learners may declare one key alike.
    """

    name: str
    target: Callable[..., Any]
    update: Callable[..., Any]
    init_extra: Callable[..., Any] | None = None
    uniforms: int = 0
    rate_keys: tuple = ("alpha",)
    params: tuple = ()


def plain_update(delta, alpha, extra_sa, u, p):
    """The increment alpha * delta (SARSA, Q-learning, expected SARSA)."""
    del u, p
    return alpha * delta, extra_sa


class Architecture(NamedTuple):
    """How agents are laid out over the joints. ``spec`` is the task's
    :class:`dmarl_jax.core.env.EnvSpec` (static).

    Attributes:
      name: the config's ``agent.architecture`` value.
      table_shape: ``table_shape(spec) -> (agents N, states S, actions A)``.
      select_words: ``select_words(spec) -> int``, uint32 words one
        selection of every agent's action draws.
      states: ``states(obs [J], spec) -> [N]`` int32, each table's state
        from the env's per-joint observation.
      env_actions: ``env_actions(act [N], spec) -> [J]`` int32 per-joint
        increments from each table's action.
      select: ``select(rows [N, A], epsilon, words [W], spec, tie_break) ->
        [N]`` int32, epsilon-greedy actions from each table's row at its
        state; epsilon = 0 gives the greedy policy.
    """

    name: str
    table_shape: Callable[..., tuple]
    select_words: Callable[..., int]
    states: Callable[..., Any]
    env_actions: Callable[..., Any]
    select: Callable[..., Any]
