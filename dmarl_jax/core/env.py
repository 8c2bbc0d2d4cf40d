"""The reaching task as a pure environment in gymnax's protocol.

:class:`ReachEnv` implements gymnax 1.1's ``Environment`` protocol natively
(no gymnax import; the methods are :class:`~dmarl_jax.core.protocol.GymnaxProtocol`'s):
``reset(key, params=None)``, ``step(key, state, action, params=None)`` with
its automatic reset and ``info["final_observation"]``, ``step_env``,
``reset_env``, ``get_obs``, ``is_terminal``, ``discount``,
``default_params``, ``name``, ``num_actions``, ``action_space`` and
``observation_space``, so gymnax's wrappers and PureJaxRL-style loops drive
it. :func:`dmarl_jax.make` builds one from a config. The goal modes (how a
goal is drawn and what it holds) are in :mod:`dmarl_jax.core.goals`.

The training loop steps the same class through three pieces:
:meth:`ReachEnv.start` (an episode's first state), :meth:`ReachEnv.advance`
(the joints after one action per joint) and :meth:`ReachEnv.evaluate` (what
a state looks like to the agents: observation, reward, termination).
:meth:`ReachEnv.autostep` is a step with a deferred automatic reset: where
the previous step ended an episode, the call starts the next one instead
(the actions are ignored), so one call costs one kinematics pass either way.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.core import goals, observations, rewards, rotated, spaces
from dmarl_jax.core.goals import GOAL_MODES, PoseError
from dmarl_jax.core.kinematics import (
    apply_joint_limits,
    joint_trig,
    pose_from_trig,
    pose_single,
    position_from_trig,
    position_single,
)
from dmarl_jax.core.protocol import GymnaxProtocol, info_of
from dmarl_jax.core.robots import Robot
from dmarl_jax.core.rotated import JointTrigTables

__all__ = [
    "GOAL_MODES",
    "KINEMATICS",
    "START_MODES",
    "EnvParams",
    "EnvSpec",
    "EnvState",
    "Evaluation",
    "JointTrigTables",
    "ReachEnv",
    "distance",
    "uniforms_from_bits",
]
START_MODES = ("home", "continue")
KINEMATICS = ("exact", "rotated")


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """Static structure of the task: everything that fixes array shapes or
    control flow. Hashable, so it can close over a compiled function.

    Attributes:
      n_joints: number of joints (one agent each).
      n_actions: number of increments each agent chooses from.
      n_bins: joint-angle bins per agent, one count for all or a tuple with
        one per agent; 0 or 1 means goal index only.
      angle_mode: ``relative`` or ``absolute`` joint feature for the bins.
      goal_mode: ``joints`` (uniform joint configuration mapped through
        forward kinematics: reachable by construction), ``annulus``
        (uniform radius and angle, as the authors' SCARA code) or ``pose``
        (the tool pose, position and rotation, of a uniform joint
        configuration); :mod:`dmarl_jax.core.goals`.
      first_quadrant: annulus goals get |x|, |y| (the authors' code).
      start: ``home`` (every episode from the home pose, authors' code) or
        ``continue`` (from where the last episode ended).
      reward_kind: one of :data:`dmarl_jax.core.rewards.NAMES`: the
        reward and the success rule (:mod:`dmarl_jax.core.rewards`).
      elbow_joint: joint index whose angle the reward reads (the
        ``authors`` kind penalises it when < 0).
      max_steps: step limit; reaching it truncates the episode.
      observation: ``indices`` ([J] int32 per-agent states, what the
        tabular learners see) or ``continuous`` (the float32 vector of
        :func:`dmarl_jax.core.observations.continuous`, towards ``pose``
        goals :func:`~dmarl_jax.core.observations.pose_continuous`).
      action_space: ``multidiscrete`` ([J] int32, one increment per joint) or
        ``discrete`` (one of A**J joint actions: :func:`~dmarl_jax.core.spaces.decode_joint_action`).
      kinematics: ``exact`` (every position from the sin and cos of the
        joint angles) or ``rotated`` (each joint's (cos, sin) carried in
        the state and turned by its action's precomputed increment, limits
        and the home pose from precomputed pairs: no transcendental in a
        step, positions within rounding of the exact ones; see
        :class:`JointTrigTables`).
    """

    n_joints: int
    n_actions: int = 5
    n_bins: int | tuple = 0
    angle_mode: str = "relative"
    goal_mode: str = "joints"
    first_quadrant: bool = False
    start: str = "home"
    reward_kind: str = "continuous"
    elbow_joint: int = 1
    max_steps: int = 400
    kinematics: str = "exact"
    observation: str = "indices"
    action_space: str = "multidiscrete"

    def __post_init__(self):
        checks = (
            ("angle_mode", observations.ANGLE_MODES),
            ("goal_mode", GOAL_MODES),
            ("start", START_MODES),
            ("reward_kind", rewards.REWARD_KINDS),
            ("kinematics", KINEMATICS),
            ("observation", observations.KINDS),
            ("action_space", spaces.ACTION_SPACES),
        )
        for field, allowed in checks:
            if getattr(self, field) not in allowed:
                raise ValueError(f"EnvSpec.{field} must be one of {allowed}, got {getattr(self, field)!r}")
        for field in ("n_joints", "n_actions", "max_steps"):
            if int(getattr(self, field)) < 1:
                raise ValueError(f"EnvSpec.{field} must be >= 1, got {getattr(self, field)!r}")
        if not 0 <= self.elbow_joint < self.n_joints:
            raise ValueError(f"EnvSpec.elbow_joint must be in [0, {self.n_joints}), got {self.elbow_joint}")
        spaces.check_action_space(self.action_space, self.n_actions, self.n_joints, "EnvSpec.action_space")

    @property
    def n_goal_indices(self) -> int:
        """Goal reaching indices: 27, or 27 x 27 for ``pose`` goals."""
        return observations.n_goal_indices(self.goal_mode)

    @property
    def n_states(self) -> int:
        return observations.n_states(self.n_bins, self.n_goal_indices)

    @property
    def goal_size(self) -> int:
        """Entries of one goal: 3 (a position), or 12 for ``pose``."""
        return goals.goal_size(self.goal_mode)

    @property
    def n_goal_uniforms(self) -> int:
        """Uniform draws one goal needs."""
        return goals.n_goal_uniforms(self.goal_mode, self.n_joints)


class EnvParams(NamedTuple):
    """Traced task parameters (any of them can be swept).

    Attributes:
      robot: the chain.
      increments: [A] action multipliers shared by all joints.
      step_size: [J] increment unit per joint: joint j's action k moves it by
        increments[k] * step_size[j].
      tolerance: success when the distance to the goal is <= tolerance
        (and whatever else the reward kind's success rule asks; for
        ``pose`` goals, the position's distance).
      dead_zone: half-width of the zero band of the goal reaching index.
      goal_q_low, goal_q_high: [J] joint box sampled by ``joints`` and
        ``pose`` goals.
      goal_r_low, goal_r_high, goal_phi_low, goal_phi_high, goal_z: the
        ``annulus`` goal distribution; reward: reward parameters.
      angle_tolerance: ``pose`` goals: success also needs the rotation
        angle between tool and goal frames <= angle_tolerance (rad).
      angle_scale: ``pose`` goals: rho, length per radian, in the distance
        sqrt(d_pos^2 + (rho angle)^2) that the reward reads and in the
        orientation's dead zone (:func:`dmarl_jax.core.goals.pose_error`).
        Read only by ``pose`` goals, so their defaults change no other task.
    """

    robot: Robot
    increments: jnp.ndarray
    step_size: jnp.ndarray
    tolerance: jnp.ndarray
    dead_zone: jnp.ndarray
    goal_q_low: jnp.ndarray
    goal_q_high: jnp.ndarray
    goal_r_low: jnp.ndarray
    goal_r_high: jnp.ndarray
    goal_phi_low: jnp.ndarray
    goal_phi_high: jnp.ndarray
    goal_z: jnp.ndarray
    reward: rewards.RewardParams
    angle_tolerance: jnp.ndarray = np.float32(0.2)  # type: ignore[assignment]
    angle_scale: jnp.ndarray = np.float32(0.1)  # type: ignore[assignment]

    def replace(self, **changes) -> EnvParams:
        """New params with ``changes`` (field=value), as gymnax's and flax's ``.replace``."""
        return self._replace(**changes)


class EnvState(NamedTuple):
    """q: [J] joints; goal: [3] a position, or for ``pose`` goals [12] the
    position then the rotation row by row (:mod:`dmarl_jax.core.goals`);
    t: int32 steps taken in this episode; trig: ``rotated`` kinematics'
    [J, 2] (cos, sin) of each joint carried from step to step, or None."""

    q: jnp.ndarray
    goal: jnp.ndarray
    t: jnp.ndarray
    trig: jnp.ndarray | None = None

    @property
    def time(self) -> jnp.ndarray:
        """gymnax's name of the step count ``t``."""
        return self.t


def distance(goal: jnp.ndarray, pos: jnp.ndarray) -> jnp.ndarray:
    """Euclidean distance d of the end effector [3] to the goal [3]."""
    return jnp.sqrt(jnp.sum(jnp.square(goal - pos)))


def uniforms_from_bits(bits: jnp.ndarray) -> jnp.ndarray:
    """Uniform float32 in [0, 1) from uint32 words (24 random bits each)."""
    return (bits >> 8).astype(jnp.float32) * jnp.float32(2.0**-24)


class Evaluation(NamedTuple):
    """What the agents see of a state (:meth:`ReachEnv.evaluate`).

    obs: [J] int32 per-agent state indices (or the ``continuous``
    observation, float32 [2 J + 9]); pos: [3] end-effector position;
    distance: its distance to the goal (for a ``pose`` goal the combined
    distance of :class:`~dmarl_jax.core.goals.PoseError`); reward: the
    reward of arriving in this state; terminated: the goal is reached (SARSA must not
    bootstrap); truncated: the step limit is hit first (SARSA bootstraps);
    pose: a ``pose`` goal's :class:`~dmarl_jax.core.goals.PoseError`, else
    None.
    """

    obs: jnp.ndarray
    pos: jnp.ndarray
    distance: jnp.ndarray
    reward: jnp.ndarray
    terminated: jnp.ndarray
    truncated: jnp.ndarray
    pose: PoseError | None = None


class ReachEnv(GymnaxProtocol):
    """Reach a random, reachable goal with the end effector.

    The dynamics are deterministic; the only randomness is the goal, drawn
    by :meth:`reset` from its key (the training loop draws its goals from its
    own counter-based words and passes them to :meth:`start` and
    :meth:`autostep`).

    Args:
      spec: the static structure.
      params: :attr:`default_params`, which ``reset`` and ``step`` use when
        given no params (:func:`dmarl_jax.make` sets the config's).
      name: :attr:`name` (the config's name with :func:`dmarl_jax.make`).
    """

    spec: EnvSpec
    _params: EnvParams | None

    def __init__(self, spec: EnvSpec, params: EnvParams | None = None, name: str = "ReachEnv"):
        self.spec, self._params, self._name = spec, params, name

    def __repr__(self) -> str:
        return f"ReachEnv({self._name!r}, {self.spec})"

    @property
    def rotated(self) -> bool:
        return self.spec.kinematics == "rotated"

    def trig_tables(self, params: EnvParams) -> JointTrigTables:
        """The ``rotated`` kinematics' pairs of one run. The training loop
        computes them once per run, before its loop, for a whole batch at
        once (sin and cos in vector code, as the loop's own)."""
        return rotated.trig_tables(params.robot, params.increments, params.step_size)

    def _tables(self, params: EnvParams, tables):
        if not self.rotated:
            return None
        return self.trig_tables(params) if tables is None else tables

    def sample_goal(self, u: jnp.ndarray, params: EnvParams) -> jnp.ndarray:
        """[spec.goal_size] goal from ``spec.n_goal_uniforms`` uniforms in
        [0, 1) (:func:`dmarl_jax.core.goals.sample`)."""
        return goals.sample(self.spec.goal_mode, self.spec.first_quadrant, u, params)

    # -- the pieces of reset and step ----------------------------------------
    def start(
        self, goal: jnp.ndarray, params: EnvParams, last: EnvState | None = None, tables: JointTrigTables | None = None
    ) -> EnvState:
        """An episode's first state: the goal, t = 0, and the home pose (or,
        in ``continue`` mode, where ``last``, the finished episode's state,
        ended)."""
        tables = self._tables(params, tables)
        if self.spec.start == "home" or last is None:
            q, trig = params.robot.home, (None if tables is None else tables.home)
        else:
            q = last.q
            trig = None if tables is None else (joint_trig(params.robot, q) if last.trig is None else last.trig)
        return EnvState(q=q, goal=goal, t=jnp.zeros((), jnp.int32), trig=trig)

    def advance(
        self, state: EnvState, actions: jnp.ndarray, params: EnvParams, tables: JointTrigTables | None = None
    ) -> EnvState:
        """The state after one action per joint ([J] int32 indices into
        ``params.increments``), one step later."""
        robot = params.robot
        unclipped = state.q + params.increments[actions] * params.step_size
        q = apply_joint_limits(robot, unclipped)
        tables = self._tables(params, tables)
        if tables is None:
            return EnvState(q=q, goal=state.goal, t=state.t + 1)
        trig = joint_trig(robot, state.q) if state.trig is None else state.trig
        trig = rotated.advance(robot, trig, actions, unclipped, tables)
        return EnvState(q=q, goal=state.goal, t=state.t + 1, trig=trig)

    def evaluate(self, state: EnvState, params: EnvParams) -> Evaluation:
        """Observation, reward and episode end of arriving in ``state``
        (after ``state.t`` steps of its episode): one kinematics pass.

        Towards a ``pose`` goal success needs the reward kind's rule on the
        position's distance and the rotation angle within
        ``angle_tolerance``, the reward reads the combined distance, and
        each agent sees the 729 goal reaching indices of
        :func:`~dmarl_jax.core.observations.pose_goal_index` (and its bin),
        or the continuous observation adds the orientation's 6 features."""
        rot, pos = self._tool(state, params)
        kind, q_elbow = self.spec.reward_kind, state.q[self.spec.elbow_joint]
        if rot is None:
            err = None
            dist = distance(state.goal, pos)
            reached = rewards.success(kind, dist, params.tolerance, q_elbow)
        else:
            err = goals.pose_error(state.goal, rot, pos, params.angle_scale)
            dist = err.distance
            reached = rewards.success(kind, err.position, params.tolerance, q_elbow) & (
                err.angle <= params.angle_tolerance
            )
        truncated = (state.t >= self.spec.max_steps) & ~reached
        r = rewards.reward(kind, dist, reached, truncated, q_elbow, params.reward)
        obs = self._observe(state, params, rot, pos, err)
        return Evaluation(obs=obs, pos=pos, distance=dist, reward=r, terminated=reached, truncated=truncated, pose=err)

    def _tool(self, state: EnvState, params: EnvParams) -> tuple[jnp.ndarray | None, jnp.ndarray]:
        """(rotation [3, 3], position [3]) of the tool in ``state``; the
        rotation only towards ``pose`` goals (None otherwise), from the
        carried (cos, sin) pairs where the kinematics are ``rotated``."""
        robot, pose = params.robot, self.spec.goal_mode == "pose"
        if state.trig is None:
            return pose_single(robot, state.q) if pose else (None, position_single(robot, state.q))
        ct, st = state.trig[:, 0], state.trig[:, 1]
        d = robot.d + jnp.where(robot.prismatic, state.q, 0.0)
        return pose_from_trig(robot, ct, st, d) if pose else (None, position_from_trig(robot, ct, st, d))

    def _observe(self, state: EnvState, params: EnvParams, rot, pos: jnp.ndarray, err: PoseError | None) -> jnp.ndarray:
        """The observation of ``state`` (tool at rot, pos; rot and its PoseError err None but towards pose goals)."""
        robot, spec = params.robot, self.spec
        if spec.observation == "continuous":
            if rot is None:
                return observations.continuous(robot, state.q, pos, state.goal)
            r_e = goals.relative_rotation(rot, goals.goal_rotation(state.goal))
            return observations.pose_continuous(robot, state.q, pos, goals.goal_position(state.goal), r_e)
        if err is not None:
            g = observations.pose_goal_index(
                pos, goals.goal_position(state.goal), err.rotation, params.dead_zone, params.angle_scale
            )
            return observations.states(robot, state.q, g, spec.n_bins, spec.angle_mode)
        return observations.observe(robot, state.q, pos, state.goal, params.dead_zone, spec.n_bins, spec.angle_mode)

    def autostep(
        self,
        state: EnvState,
        actions: jnp.ndarray,
        params: EnvParams,
        reset,
        goal: jnp.ndarray,
        tables: JointTrigTables | None = None,
    ):
        """:meth:`step_env`, or where ``reset`` is True the start of a new
        episode towards ``goal`` (the actions are then ignored, and the new
        episode's first observation comes back with no reward, terminated
        and truncated False). The training loop's iteration: a reset is
        deferred to the call after the step that ended an episode, so each
        call evaluates one state.

        Returns:
          (obs [J], state, reward, terminated, truncated, info); info has
          ``pos`` and ``distance`` (:func:`~dmarl_jax.core.protocol.info_of`).
        """
        stepped = self.advance(state, actions, params, tables)
        started = self.start(goal, params, state, tables)
        new = jax.tree.map(lambda a, b: jnp.where(reset, a, b), started, stepped)
        ev = self.evaluate(new, params)
        reward = jnp.where(reset, 0.0, ev.reward)
        return ev.obs, new, reward, ev.terminated & ~reset, ev.truncated & ~reset, info_of(ev)
