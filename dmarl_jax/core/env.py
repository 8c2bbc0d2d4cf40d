"""The reaching task as a pure environment in gymnax's protocol.

:class:`ReachEnv` implements gymnax 1.1's ``Environment`` protocol natively
(no gymnax import): ``reset(key, params=None)``, ``step(key, state, action,
params=None)`` with its automatic reset and ``info["final_observation"]``,
``step_env``, ``reset_env``, ``get_obs``, ``is_terminal``, ``discount``,
``default_params``, ``name``, ``num_actions``, ``action_space`` and
``observation_space``, so gymnax's wrappers and PureJaxRL-style loops drive
it. :func:`dmarl_jax.make` builds one from a config.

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

from dmarl_jax.core import observations, rewards, spaces
from dmarl_jax.core.kinematics import apply_joint_limits, joint_trig, position_from_trig, position_single, rotate
from dmarl_jax.core.robots import Robot

GOAL_MODES = ("joints", "annulus")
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
        forward kinematics: reachable by construction) or ``annulus``
        (uniform radius and angle, as the authors' SCARA code).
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
        :func:`dmarl_jax.core.observations.continuous`).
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

    def __post_init__(self):
        checks = (
            ("angle_mode", observations.ANGLE_MODES),
            ("goal_mode", GOAL_MODES),
            ("start", START_MODES),
            ("reward_kind", rewards.REWARD_KINDS),
            ("kinematics", KINEMATICS),
            ("observation", observations.KINDS),
        )
        for field, allowed in checks:
            if getattr(self, field) not in allowed:
                raise ValueError(f"EnvSpec.{field} must be one of {allowed}, got {getattr(self, field)!r}")
        for field in ("n_joints", "n_actions", "max_steps"):
            if int(getattr(self, field)) < 1:
                raise ValueError(f"EnvSpec.{field} must be >= 1, got {getattr(self, field)!r}")
        if not 0 <= self.elbow_joint < self.n_joints:
            raise ValueError(f"EnvSpec.elbow_joint must be in [0, {self.n_joints}), got {self.elbow_joint}")

    @property
    def n_states(self) -> int:
        return observations.n_states(self.n_bins)

    @property
    def n_goal_uniforms(self) -> int:
        """Uniform draws one goal needs."""
        return self.n_joints if self.goal_mode == "joints" else 2


class EnvParams(NamedTuple):
    """Traced task parameters (any of them can be swept).

    Attributes:
      robot: the chain.
      increments: [A] action multipliers shared by all joints.
      step_size: [J] increment unit per joint: joint j's action k moves it by
        increments[k] * step_size[j].
      tolerance: success when the distance to the goal is <= tolerance
        (and whatever else the reward kind's success rule asks).
      dead_zone: half-width of the zero band of the goal reaching index.
      goal_q_low, goal_q_high: [J] joint box sampled by ``joints`` goals.
      goal_r_low, goal_r_high, goal_phi_low, goal_phi_high, goal_z: the
        ``annulus`` goal distribution.
      reward: reward parameters.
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


class EnvState(NamedTuple):
    """q: [J] joints; goal: [3]; t: int32 steps taken in this episode;
    trig: ``rotated`` kinematics' [J, 2] (cos theta_i, sin theta_i) carried
    from step to step, or None (computed from q)."""

    q: jnp.ndarray
    goal: jnp.ndarray
    t: jnp.ndarray
    trig: jnp.ndarray | None = None

    @property
    def time(self) -> jnp.ndarray:
        """gymnax's name of the step count ``t``."""
        return self.t


class JointTrigTables(NamedTuple):
    """What the ``rotated`` kinematics precompute per run
    (:meth:`ReachEnv.trig_tables`), as (cos, sin) pairs [..., 2].

    Attributes:
      step: [J, A, 2] each action's increment of each joint (the identity
        on a prismatic joint, whose theta does not move).
      lower, upper: [J, 2] a clipped joint at its limits.
      home: [J, 2] the home pose.
    """

    step: jnp.ndarray
    lower: jnp.ndarray
    upper: jnp.ndarray
    home: jnp.ndarray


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
    distance: its distance to the goal; reward: the reward of arriving in
    this state; terminated: the goal is reached (SARSA must not bootstrap);
    truncated: the step limit is hit first (SARSA bootstraps).
    """

    obs: jnp.ndarray
    pos: jnp.ndarray
    distance: jnp.ndarray
    reward: jnp.ndarray
    terminated: jnp.ndarray
    truncated: jnp.ndarray


class ReachEnv:
    """Reach a random, reachable goal with the end effector.

    The dynamics are deterministic; the only randomness is the goal, drawn
    by :meth:`reset` from its key (the training loop draws its goals from its
    own counter-based words and passes them to :meth:`start` and
    :meth:`autostep`).

    Args:
      spec: the static structure.
      params: what :attr:`default_params` returns (``reset`` and ``step``
        use it when given no params); :func:`dmarl_jax.make` sets the
        config's.
      name: :attr:`name` (the config's name with :func:`dmarl_jax.make`).
    """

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
        robot = params.robot
        inc = params.increments[None, :] * params.step_size[:, None]  # [J, A]
        turn = jnp.stack([jnp.cos(inc), jnp.sin(inc)], axis=-1)
        identity = jnp.asarray([1.0, 0.0], jnp.float32)
        step = jnp.where(robot.prismatic[:, None, None], identity, turn)
        return JointTrigTables(
            step=step,
            lower=joint_trig(robot, robot.lower),
            upper=joint_trig(robot, robot.upper),
            home=joint_trig(robot, robot.home),
        )

    def _tables(self, params: EnvParams, tables):
        if not self.rotated:
            return None
        return self.trig_tables(params) if tables is None else tables

    # -- goals -------------------------------------------------------------
    def sample_goal(self, u: jnp.ndarray, params: EnvParams) -> jnp.ndarray:
        """[3] goal from ``spec.n_goal_uniforms`` uniforms in [0, 1)."""
        if self.spec.goal_mode == "joints":
            q = params.goal_q_low + u * (params.goal_q_high - params.goal_q_low)
            return position_single(params.robot, q)
        r = params.goal_r_low + u[0] * (params.goal_r_high - params.goal_r_low)
        phi = params.goal_phi_low + u[1] * (params.goal_phi_high - params.goal_phi_low)
        x, y = r * jnp.cos(phi), r * jnp.sin(phi)
        if self.spec.first_quadrant:
            x, y = jnp.abs(x), jnp.abs(y)
        return jnp.stack([x, y, params.goal_z])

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
        turned = rotate(trig, tables.step[jnp.arange(robot.n_joints), actions])
        # A clipped joint that hit a limit takes the limit's exact pair.
        clipped = ~robot.wrap & ~robot.prismatic
        trig = jnp.where(
            (clipped & (unclipped < robot.lower))[:, None],
            tables.lower,
            jnp.where((clipped & (unclipped > robot.upper))[:, None], tables.upper, turned),
        )
        return EnvState(q=q, goal=state.goal, t=state.t + 1, trig=trig)

    def evaluate(self, state: EnvState, params: EnvParams) -> Evaluation:
        """Observation, reward and episode end of arriving in ``state``
        (after ``state.t`` steps of its episode): one kinematics pass."""
        if state.trig is None:
            pos = position_single(params.robot, state.q)
        else:
            d = params.robot.d + jnp.where(params.robot.prismatic, state.q, 0.0)
            pos = position_from_trig(params.robot, state.trig[:, 0], state.trig[:, 1], d)
        dist = distance(state.goal, pos)
        q_elbow = state.q[self.spec.elbow_joint]
        reached = rewards.success(self.spec.reward_kind, dist, params.tolerance, q_elbow)
        truncated = (state.t >= self.spec.max_steps) & ~reached
        r = rewards.reward(self.spec.reward_kind, dist, reached, truncated, q_elbow, params.reward)
        if self.spec.observation == "continuous":
            obs = observations.continuous(params.robot, state.q, pos, state.goal)
        else:
            obs = observations.observe(
                params.robot, state.q, pos, state.goal, params.dead_zone, self.spec.n_bins, self.spec.angle_mode
            )
        return Evaluation(obs=obs, pos=pos, distance=dist, reward=r, terminated=reached, truncated=truncated)

    # -- gymnax's protocol ----------------------------------------------------
    @property
    def default_params(self) -> EnvParams:
        """The params ``reset`` and ``step`` use when given none."""
        if self._params is None:
            raise ValueError(
                "this ReachEnv has no default params: pass params to reset and step, or build "
                "the env with dmarl_jax.make(name) or ReachEnv(spec, params)"
            )
        return self._params

    @property
    def name(self) -> str:
        return self._name

    @property
    def num_actions(self) -> int:
        """Choices of each joint's agent (the action is one per joint:
        :meth:`action_space`)."""
        return self.spec.n_actions

    def action_space(self, params: EnvParams | None = None) -> spaces.MultiDiscrete:
        """[J] int32, one increment index in 0 .. n_actions - 1 per joint."""
        return spaces.MultiDiscrete([self.spec.n_actions] * self.spec.n_joints)

    def observation_space(self, params: EnvParams | None = None):
        """``indices``: MultiDiscrete, [J] states in 0 .. n_states - 1;
        ``continuous``: a Box, float32 [2 J + 9] (gymnax's Box where gymnax is
        installed; see :mod:`dmarl_jax.core.spaces`)."""
        J = self.spec.n_joints
        if self.spec.observation == "continuous":
            low, high = observations.continuous_bounds(J)
            return spaces.box(low, high, (observations.n_features(J),), jnp.float32)
        return spaces.MultiDiscrete([self.spec.n_states] * J)

    def reset_env(self, key, params: EnvParams, state: EnvState | None = None, tables: JointTrigTables | None = None):
        """(obs, state) of a new episode with a goal drawn from ``key``.
        ``state`` (optional) is the finished episode's, from which
        ``continue`` mode starts. ``tables``: the ``rotated`` kinematics'
        (:meth:`trig_tables`; computed from ``params`` when not given)."""
        u = jax.random.uniform(key, (self.spec.n_goal_uniforms,), jnp.float32)
        new = self.start(self.sample_goal(u, params), params, state, tables)
        return self.evaluate(new, params).obs, new

    def reset(
        self, key, params: EnvParams | None = None, state: EnvState | None = None, tables: JointTrigTables | None = None
    ):
        """:meth:`reset_env` with :attr:`default_params` when ``params`` is None."""
        return self.reset_env(key, self.default_params if params is None else params, state, tables)

    def step_env(
        self, key, state: EnvState, action: jnp.ndarray, params: EnvParams, tables: JointTrigTables | None = None
    ):
        """One step with one action per joint ([J] int32 indices into
        ``params.increments``), without a reset.

        Returns:
          (obs, state, reward, terminated, info): info has the end-effector
          ``pos``, the ``distance`` to the goal and ``truncated`` (the step
          limit is hit without reaching the goal). ``key`` is unused (the
          dynamics are deterministic).
        """
        del key
        new = self.advance(state, action, params, tables)
        ev = self.evaluate(new, params)
        return ev.obs, new, ev.reward, ev.terminated, {**_info(ev), "truncated": ev.truncated}

    def step(
        self,
        key,
        state: EnvState,
        action: jnp.ndarray,
        params: EnvParams | None = None,
        tables: JointTrigTables | None = None,
    ):
        """gymnax's step: :meth:`step_env`, and where the episode ended the
        next one's first observation and state (towards a goal drawn from
        ``key``; in ``continue`` mode from where this one ended).

        Returns:
          (obs, state, reward, terminated, truncated, info). ``truncated``
          is the step limit hit without reaching the goal (never both).
          info: ``pos``, ``distance``, ``terminated``, ``truncated`` and
          ``final_observation``, the finished episode's last observation
          (``obs`` itself where the episode goes on).
        """
        params = self.default_params if params is None else params
        key_step, key_reset = jax.random.split(key)
        obs_step, stepped, reward, terminated, info = self.step_env(key_step, state, action, params, tables)
        truncated = info["truncated"]
        done = terminated | truncated
        obs_reset, started = self.reset_env(key_reset, params, stepped, tables)
        new = jax.tree.map(lambda a, b: jnp.where(done, a, b), started, stepped)
        obs = jnp.where(done, obs_reset, obs_step)
        info = {**info, "terminated": terminated, "final_observation": obs_step}
        return obs, new, reward, terminated, truncated, info

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key=None) -> jnp.ndarray:
        """The observation of ``state``."""
        return self.evaluate(state, self.default_params if params is None else params).obs

    def observe(self, key, state: EnvState, action, params: EnvParams) -> jnp.ndarray:
        """gymnax 1.1's observation hook: :meth:`get_obs`."""
        del key, action
        return self.get_obs(state, params)

    def is_terminated(self, state: EnvState, params: EnvParams) -> jnp.ndarray:
        """The goal is reached: the reward kind's success rule (within
        ``tolerance``; with the ``authors`` reward, also the elbow joint >= 0)."""
        return self.evaluate(state, params).terminated

    def is_terminal(self, state: EnvState, params: EnvParams) -> jnp.ndarray:
        """gymnax's legacy name of :meth:`is_terminated`."""
        return self.is_terminated(state, params)

    def is_truncated(self, state: EnvState, params: EnvParams) -> jnp.ndarray:
        """The step limit is hit without reaching the goal."""
        return self.evaluate(state, params).truncated

    def discount(self, state: EnvState, params: EnvParams) -> jnp.ndarray:
        """0.0 where the goal is reached, 1.0 elsewhere."""
        return jnp.where(self.is_terminated(state, params), 0.0, 1.0)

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
          ``pos`` and ``distance``.
        """
        stepped = self.advance(state, actions, params, tables)
        started = self.start(goal, params, state, tables)
        new = jax.tree.map(lambda a, b: jnp.where(reset, a, b), started, stepped)
        ev = self.evaluate(new, params)
        return (ev.obs, new, jnp.where(reset, 0.0, ev.reward), ev.terminated & ~reset, ev.truncated & ~reset, _info(ev))


def _info(ev: Evaluation) -> dict:
    return {"pos": ev.pos, "distance": ev.distance}
