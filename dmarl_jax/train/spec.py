"""What a run is: its static structure (:class:`TrainSpec`), its traced
values (:class:`Params`), the loop's carry (:class:`RunState`) and its
outputs (:class:`TrainResult`)."""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from dmarl_jax.agents import architectures, learners
from dmarl_jax.agents.base import TIE_BREAKS, AgentParams, Architecture, Learner
from dmarl_jax.core.env import EnvParams, EnvSpec, EnvState, JointTrigTables

#: A schedule: ``count -> value``, as optax's schedules
#: (``optax.linear_schedule(0.5, 0.05, 100)`` is one), evaluated on the
#: episode indices [K] of a run.
Schedule = Callable[[jax.Array], jax.Array]


@dataclasses.dataclass(frozen=True)
class TrainSpec:
    """Static structure of a run (closes over the compiled program).

    Attributes:
      env: the task's static structure.
      episodes: K, episodes per run.
      learner: how each agent learns (:mod:`dmarl_jax.agents.learners`).
      architecture: how agents are laid out over the joints
        (:mod:`dmarl_jax.agents.architectures`).
      tie_break: equal maximal Q values go to a random one of them
        (``random``) or to the lowest action index (``first``, MATLAB's
        ``max`` in the authors' code).
      bootstrap_terminal: the TD target at a reached goal still adds
        gamma Q(s', a') (the authors' code); by default a termination does
        not bootstrap.
      shaping: add the potential-based progress term
        :func:`dmarl_jax.core.rewards.shaping` to every step's reward.
      trace_episodes: episodes whose joint trajectory is recorded.
      return_q: also return the final Q tables.
      alpha_schedule, epsilon_schedule: a fixed :data:`Schedule` of the
        episode index (an optax schedule, say) in place of the traced
        exponential one of :class:`AgentParams` (``alpha``, ``alpha_decay``,
        ``alpha_min``; likewise epsilon); None keeps the traced one, which
        sweeps can vary.
    """

    env: EnvSpec
    episodes: int = 100
    learner: Learner = dataclasses.field(default_factory=lambda: learners.get("sarsa"))
    architecture: Architecture = dataclasses.field(default_factory=lambda: architectures.get("per_joint"))
    tie_break: str = "random"
    bootstrap_terminal: bool = False
    shaping: bool = False
    trace_episodes: tuple = ()
    return_q: bool = False
    alpha_schedule: Schedule | None = None
    epsilon_schedule: Schedule | None = None

    def __post_init__(self):
        if not isinstance(self.learner, Learner):
            raise TypeError(f"TrainSpec.learner must be a Learner (dmarl_jax.agents.learners.get(name)), "
                            f"got {self.learner!r}")
        if not isinstance(self.architecture, Architecture):
            raise TypeError(f"TrainSpec.architecture must be an Architecture "
                            f"(dmarl_jax.agents.architectures.get(name)), got {self.architecture!r}")
        if self.tie_break not in TIE_BREAKS:
            raise ValueError(f"TrainSpec.tie_break must be one of {TIE_BREAKS}, got {self.tie_break!r}")
        if int(self.episodes) < 1:
            raise ValueError(f"TrainSpec.episodes must be >= 1, got {self.episodes!r}")
        bad = [e for e in self.trace_episodes if not 0 <= e < self.episodes]
        if bad:
            raise ValueError(f"TrainSpec.trace_episodes must lie in [0, {self.episodes}), got {bad}")
        if len(set(self.trace_episodes)) != len(self.trace_episodes):
            raise ValueError(f"TrainSpec.trace_episodes must not repeat, got {self.trace_episodes}")
        for name in ("alpha_schedule", "epsilon_schedule"):
            if getattr(self, name) is not None and not callable(getattr(self, name)):
                raise TypeError(f"TrainSpec.{name} must be a callable count -> value, got {getattr(self, name)!r}")

    @property
    def table_shape(self) -> tuple:
        """(agents, states per agent, actions per agent) of the Q tables."""
        return self.architecture.table_shape(self.env)

    @property
    def n_agents(self) -> int:
        return self.table_shape[0]

    @property
    def select_words(self) -> int:
        """Words of an iteration that choose the actions."""
        return self.architecture.select_words(self.env)

    @property
    def words_per_step(self) -> int:
        """uint32 random words one loop iteration draws: the selection's
        words first, then the learner's uniforms (one per agent each), so
        the other learners' draws are unchanged."""
        return self.select_words + self.n_agents * self.learner.uniforms


class Params(NamedTuple):
    """Everything a sweep may vary: a pytree of traced arrays."""

    env: EnvParams
    agent: AgentParams


class RunState(NamedTuple):
    """Carry of one run. Shapes: N agents (J per-joint, or 1 centralized),
    S states and A actions per agent, J joints, K episodes.

    An iteration of the loop is either a *step* (apply the actions, reward,
    TD update) or, right after an episode ended (``fresh``), the *reset* of
    the next episode (new goal, start pose, first actions): one
    :meth:`dmarl_jax.core.env.ReachEnv.autostep` either way.
    """

    key: jax.Array
    n: jnp.ndarray  # int32 iterations so far (indexes the random draws)
    fresh: jnp.ndarray  # bool: this iteration resets for episode ``ep``
    env: EnvState
    # The ``rotated`` kinematics' per-run pairs (JointTrigTables); otherwise None.
    trig: JointTrigTables | None
    obs: jnp.ndarray  # [N] int32 each table's state
    act: jnp.ndarray  # [N] int32 action to take next
    ep: jnp.ndarray  # int32 current episode
    ret: jnp.ndarray  # float32 return of the current episode so far
    q: jnp.ndarray  # [N, S, A] float32
    extra: jnp.ndarray  # the learner's extra table [N, S, A] (lenient temperatures); otherwise [0]
    d_prev: jnp.ndarray  # shaping: [1] float32 distance before the step; otherwise [0]
    # [K, 5] float32 of every episode: its goal (x, y, z), epsilon and
    # learning rate (one row gathered per iteration).
    episodes: jnp.ndarray
    # [K, 4] float32 per-episode logs: steps, success (0 or 1), return and
    # final distance (one row written per episode; the schema bounds
    # env.max_steps by 10^7, so a step count is exact in float32).
    logs: jnp.ndarray
    start_distance: jnp.ndarray  # [K] float32
    trace_q: jnp.ndarray  # [T, max_steps + 1, J] float32
    trace_goal: jnp.ndarray  # [T, 3] float32


class TrainResult(NamedTuple):
    """Per-run outputs (a leading batch axis when batched).

    steps: [K] steps of each episode; success: [K] goal reached;
    returns: [K] sum of rewards; final_distance, start_distance: [K] distance
    to the goal at the end and at the start of each episode; total_steps:
    steps over all episodes; q_tables: [N, S, A] final tables (empty unless
    ``return_q``); trace_q: [T, max_steps + 1, J] joint path of each traced
    episode (NaN after its end); trace_goal: [T, 3].
    """

    steps: jnp.ndarray
    success: jnp.ndarray
    returns: jnp.ndarray
    final_distance: jnp.ndarray
    start_distance: jnp.ndarray
    total_steps: jnp.ndarray
    q_tables: jnp.ndarray
    trace_q: jnp.ndarray
    trace_goal: jnp.ndarray
