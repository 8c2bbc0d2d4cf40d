"""What a run is: its static structure (:class:`TrainSpec`), its traced
values (:class:`Params`, checked against a spec by :func:`check_params`),
the loop's carry (:class:`RunState`) and its outputs (:class:`TrainResult`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.agents import architectures, learners
from dmarl_jax.agents.base import TIE_BREAKS, Architecture, Learner
from dmarl_jax.agents.params import AgentParams
from dmarl_jax.core.env import EnvParams, EnvSpec, EnvState, JointTrigTables
from dmarl_jax.core.rewards import RewardParams
from dmarl_jax.core.robots import Robot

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
            raise TypeError(
                f"TrainSpec.learner must be a Learner (dmarl_jax.agents.learners.get(name)), got {self.learner!r}"
            )
        if not isinstance(self.architecture, Architecture):
            raise TypeError(
                f"TrainSpec.architecture must be an Architecture "
                f"(dmarl_jax.agents.architectures.get(name)), got {self.architecture!r}"
            )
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


@dataclasses.dataclass(frozen=True)
class _Leaf:
    """What one leaf of a run's :class:`Params` must be: its shape (without
    a batch axis), its dtype, the reason for the shape, and whether it may
    be None (an empty node: a robot without a tool)."""

    shape: tuple
    dtype: np.dtype
    why: str
    optional: bool = False


#: The Robot fields that are flags (bool); every other Robot field is float32.
_BOOL_ROBOT_FIELDS = ("prismatic", "wrap")
#: The EnvParams fields with one value per joint ([J]) and per action ([A]).
_PER_JOINT_ENV_FIELDS = ("step_size", "goal_q_low", "goal_q_high")
_PER_ACTION_ENV_FIELDS = ("increments",)


def param_layout(spec: TrainSpec) -> Params:
    """The leaves one run's :class:`Params` must have under ``spec``, as
    :func:`dmarl_jax.config.params` builds them: the Robot's fields, the
    step sizes and the joint goal box [J] (J = ``spec.env.n_joints``), the
    increments [A] (A = ``spec.env.n_actions``), every other field a
    scalar; bool robot flags, float32 elsewhere.

    Args:
      spec: the run's static structure.

    Returns:
      A Params whose leaves are records of (shape, dtype, why): the shape
      without a batch axis, and the reason for it.
    """
    J, A = spec.env.n_joints, spec.env.n_actions
    f32, flag = np.dtype(np.float32), np.dtype(bool)
    joint = f"one per joint, spec.env.n_joints = {J}"
    scalar = _Leaf((), f32, "a scalar")
    robot: dict[str, Any] = {f: _Leaf((J,), flag if f in _BOOL_ROBOT_FIELDS else f32, joint) for f in Robot._fields}
    robot["tool"] = _Leaf((3,), f32, "a translation (x, y, z), or None without a tool", optional=True)
    env: dict[str, Any] = {f: scalar for f in EnvParams._fields}
    env.update({f: _Leaf((J,), f32, joint) for f in _PER_JOINT_ENV_FIELDS})
    env.update({f: _Leaf((A,), f32, f"one per action, spec.env.n_actions = {A}") for f in _PER_ACTION_ENV_FIELDS})
    reward: dict[str, Any] = {f: scalar for f in RewardParams._fields}
    env.update(robot=Robot(**robot), reward=RewardParams(**reward))
    agent: dict[str, Any] = {f: scalar for f in AgentParams._fields}
    return Params(env=EnvParams(**env), agent=AgentParams(**agent))


def _is_node(x) -> bool:
    return isinstance(x, tuple) and hasattr(x, "_fields")


def _leaves(expected, given, path: str):
    """(path, expected leaf, given leaf) of every leaf of ``expected``,
    checking that ``given`` has the same NamedTuple at every node."""
    if not _is_node(expected):
        yield path, expected, given
        return
    if type(given) is not type(expected):
        raise ValueError(
            f"{path} must be of type {type(expected).__name__} (as dmarl_jax.config.params builds "
            f"it), got {type(given).__name__}"
        )
    for f in expected._fields:
        yield from _leaves(getattr(expected, f), getattr(given, f), f"{path}.{f}")


def _is_concrete(x) -> bool:
    """A leaf whose values can be read on the host now (outside a trace)."""
    if isinstance(x, jax.core.Tracer):
        return False
    if isinstance(x, jax.Array):
        return x.is_fully_addressable
    return isinstance(x, (np.ndarray, np.generic, float, int))


def key_batch(keys, batch: bool) -> int:
    """The number of runs ``keys`` are for, checking their shape.

    Args:
      keys: typed PRNG keys (``jax.random.key``) or raw uint32 key data
        (one trailing axis of key words).
      batch: a batch of keys ([B]) is expected, else one key.

    Returns:
      B for a batch, 1 for one key.

    Raises:
      ValueError: ``keys`` has another number of axes.
    """
    shape = tuple(np.shape(keys))
    typed = jax.dtypes.issubdtype(keys.dtype, jax.dtypes.prng_key)
    run_shape = shape if typed else shape[:-1]
    if len(run_shape) != (1 if batch else 0):
        want = "a batch of keys, shape (B,)" if batch else "one key, shape ()"
        raise ValueError(
            f"keys have shape {shape}{'' if typed else ' (raw key data)'}, the call needs {want} "
            f"(jax.random.key; raw key data has one more trailing axis)"
        )
    return int(run_shape[0]) if batch else 1


def check_params(spec: TrainSpec, params, batch: int | None = None) -> None:
    """Checks ``params`` against ``spec``: :func:`dmarl_jax.train.make_train`
    and :func:`dmarl_jax.train.make_train_batch` call it on their inputs.

    What is checked where: the structure (a :class:`Params` of the library's
    NamedTuples), every leaf's shape (:func:`param_layout`, with a leading
    batch axis of ``batch`` runs when given) and dtype are static, so they
    are checked whenever the function is traced (under a caller's
    ``jax.jit``, ``jax.vmap`` or the sweep engine's sharded program too):
    at trace time, adding nothing to the compiled program. Values are traced
    under ``jax.jit``, so finiteness is checked only where they are concrete
    (a call outside any trace, or a direct call of this function, say before
    a ``jax.jit``); tracer leaves are skipped. Configs reach the engine
    finite (:mod:`dmarl_jax.config.values` refuses inf and NaN).

    Dtypes are compared as JAX sees its inputs: float64 arrays and Python
    floats become float32 when 64-bit mode is off (the default), the cast
    every JAX input gets, and are accepted; other dtypes (float16,
    bfloat16, integers for a float32 field, non-bool robot flags) are
    refused, as are float64 leaves in 64-bit mode.

    Args:
      spec: the static structure the params must fit.
      params: one run's Params, or a batch of them (every leaf with a
        leading axis of ``batch`` runs).
      batch: the number of runs, or None for one run.

    Raises:
      ValueError: one line naming the first offending field
        (``params.env.robot.a has shape (2,), the spec needs (3,) ...``).
    """
    for path, want, x in _leaves(param_layout(spec), params, "params"):
        if x is None and want.optional:
            continue
        if not hasattr(x, "shape") and not isinstance(x, (float, int, np.generic)):
            raise ValueError(f"{path} must be an array ({want.why}, {want.dtype}), got {type(x).__name__}")
        shape = tuple(np.shape(x))
        full = want.shape if batch is None else (batch,) + want.shape
        if batch is not None and shape[1:] == want.shape and len(shape) == len(full):
            if shape[0] != batch:
                raise ValueError(f"{path} has batch size {shape[0]}, the keys have batch size {batch}")
        elif shape != full:
            why = want.why if batch is None else f"a leading batch axis of {batch} runs, then {want.why}"
            raise ValueError(f"{path} has shape {shape}, the spec needs {full} ({why})")
        dtype = jax.dtypes.canonicalize_dtype(x.dtype if hasattr(x, "dtype") else np.result_type(x))
        if dtype != want.dtype:
            raise ValueError(f"{path} has dtype {dtype}, the spec needs {want.dtype}")
        if dtype == np.float32 and _is_concrete(x):
            v = np.asarray(x)
            bad = ~np.isfinite(v)
            if bad.any():
                where = "" if batch is None else f" in run {int(np.argwhere(bad)[0][0])}"
                raise ValueError(f"{path} must be finite, got {v[bad].flat[0]}{where}")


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
    # [K, G + 2] float32 of every episode: its goal (G = env.goal_size:
    # x, y, z, then a pose goal's rotation), epsilon and learning rate (one
    # row gathered per iteration).
    episodes: jnp.ndarray
    # [K, 4] float32 per-episode logs: steps, success (0 or 1), return and
    # final distance (one row written per episode; the schema bounds
    # env.max_steps by 10^7, so a step count is exact in float32).
    logs: jnp.ndarray
    start_distance: jnp.ndarray  # [K] float32
    trace_q: jnp.ndarray  # [T, max_steps + 1, J] float32
    trace_goal: jnp.ndarray  # [T, 3] float32 (a goal's position)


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
