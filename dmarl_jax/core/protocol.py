"""gymnax 1.1's ``Environment`` protocol for :class:`~dmarl_jax.core.env.ReachEnv`.

:class:`GymnaxProtocol` holds the protocol's methods and properties
(``reset``, ``step`` with its automatic reset and
``info["final_observation"]``, ``reset_env``, ``step_env``, ``get_obs``,
``is_terminal``, ``discount``, ``default_params``, ``name``,
``num_actions``, ``action_space``, ``observation_space``), written in terms
of the env's own pieces: ``spec``, ``sample_goal``, ``start``, ``advance``
and ``evaluate``. ReachEnv inherits them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.core import observations, spaces


def info_of(ev: Any) -> dict:
    """The ``info`` of a step: the end effector's ``pos`` and its
    ``distance`` to the goal (the distance the reward reads); for a
    ``pose`` goal also its ``position_distance`` and its ``angle`` (rad)."""
    info = {"pos": ev.pos, "distance": ev.distance}
    if ev.pose is not None:
        info.update(position_distance=ev.pose.position, angle=ev.pose.angle)
    return info


def checked_action(action, shape: tuple[int, ...], n_choices: int):
    """``action`` checked for :meth:`GymnaxProtocol.step_env`: its
    ``shape`` (``(n_joints,)``, one choice per joint, or ``()`` for a
    ``discrete`` joint action) and an integer dtype whenever it is traced
    (so under ``jax.jit`` and ``jax.vmap`` too, adding nothing to the
    compiled program), and every choice in 0 .. n_choices - 1 where its
    values are concrete (a call outside any trace). Under a trace the
    values are not known: an out-of-range choice there indexes the
    increments as JAX indexes any array (a negative one from the end, the
    rest clamped), unchecked. A list, tuple or Python number comes back as
    a NumPy array, anything else as given.

    Raises:
      ValueError: one line naming the action's shape, dtype or choices and
        what is allowed.
    """
    if isinstance(action, (list, tuple, int, float, bool)):
        action = np.asarray(action)
    what = f"one choice in 0 .. {n_choices - 1} per joint" if shape else f"one joint action in 0 .. {n_choices - 1}"
    got = tuple(np.shape(action))
    if got != tuple(shape):
        raise ValueError(
            f"action has shape {got}; allowed: shape {tuple(shape)}, {what} (jax.vmap the step over a batch of arms)"
        )
    dtype = np.dtype(action.dtype if hasattr(action, "dtype") else np.result_type(action))
    if dtype == np.bool_ or not np.issubdtype(dtype, np.integer):
        raise ValueError(f"action has dtype {dtype}; allowed: integers (int32), {what}")
    if _is_concrete(action):
        values = np.asarray(action)
        bad = np.atleast_1d((values < 0) | (values >= n_choices))
        if bad.any():
            where = f" at joint {int(np.flatnonzero(bad)[0])}" if shape else ""
            raise ValueError(
                f"action {values.tolist()} has choice {np.atleast_1d(values)[bad][0]}{where}; "
                f"allowed: integers in 0 .. {n_choices - 1}"
            )
    return action


def _is_concrete(x) -> bool:
    """Whether ``x``'s values can be read on the host now (outside a trace)."""
    if isinstance(x, jax.core.Tracer):
        return False
    if isinstance(x, jax.Array):
        return x.is_fully_addressable
    return isinstance(x, (np.ndarray, np.generic))


class GymnaxProtocol:
    """gymnax's protocol over an env's ``start``, ``advance`` and
    ``evaluate`` (see the module's docstring). Its annotations say Any
    where :mod:`dmarl_jax.core.env`'s records go (EnvSpec, EnvParams,
    EnvState, Evaluation, JointTrigTables): that module imports this one."""

    spec: Any
    _params: Any
    _name: str

    if TYPE_CHECKING:

        def sample_goal(self, u: jnp.ndarray, params: Any) -> jnp.ndarray: ...

        def start(
            self,
            goal: jnp.ndarray,
            params: Any,
            last: Any = None,
            tables: Any = None,
        ) -> Any: ...

        def advance(self, state: Any, actions: jnp.ndarray, params: Any, tables: Any = None) -> Any: ...

        def evaluate(self, state: Any, params: Any) -> Any: ...

    @property
    def default_params(self) -> Any:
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
        """Choices of each entry of the action (:meth:`action_space`): each
        joint's agent's A, or with the ``discrete`` action space the A**J
        joint actions."""
        A, J = self.spec.n_actions, self.spec.n_joints
        return A**J if self.spec.action_space == "discrete" else A

    def action_space(self, params: Any = None):
        """``multidiscrete``: MultiDiscrete, [J] int32, one increment index in
        0 .. n_actions - 1 per joint; ``discrete``: Discrete(n_actions**J)
        (gymnax's where gymnax is installed), one joint action
        (:meth:`joint_actions`)."""
        if self.spec.action_space == "discrete":
            return spaces.discrete(self.num_actions)
        return spaces.MultiDiscrete([self.spec.n_actions] * self.spec.n_joints)

    def joint_actions(self, action: jnp.ndarray) -> jnp.ndarray:
        """[J] int32 per-joint increment indices of an action of
        :meth:`action_space`: itself, or a ``discrete`` joint action decoded
        with joint 0 the least significant digit in base n_actions
        (:func:`~dmarl_jax.core.spaces.decode_joint_action`)."""
        if self.spec.action_space == "discrete":
            return spaces.decode_joint_action(action, self.spec.n_actions, self.spec.n_joints)
        return action

    def observation_space(self, params: Any = None):
        """``indices``: MultiDiscrete, [J] states in 0 .. n_states - 1;
        ``continuous``: a Box, float32 [2 J + 9], or [2 J + 15] towards
        ``pose`` goals (gymnax's Box where gymnax is installed; see
        :mod:`dmarl_jax.core.spaces`)."""
        J, mode = self.spec.n_joints, self.spec.goal_mode
        if self.spec.observation == "continuous":
            low, high = observations.continuous_bounds(J, mode)
            return spaces.box(low, high, (observations.n_features(J, mode),), jnp.float32)
        return spaces.MultiDiscrete([self.spec.n_states] * J)

    def reset_env(self, key, params: Any, state: Any = None, tables: Any = None):
        """(obs, state) of a new episode with a goal drawn from ``key``.
        ``state`` (optional) is the finished episode's, from which
        ``continue`` mode starts. ``tables``: the ``rotated`` kinematics'
        (:meth:`trig_tables`; computed from ``params`` when not given)."""
        u = jax.random.uniform(key, (self.spec.n_goal_uniforms,), jnp.float32)
        new = self.start(self.sample_goal(u, params), params, state, tables)
        return self.evaluate(new, params).obs, new

    def reset(self, key, params: Any = None, state: Any = None, tables: Any = None):
        """:meth:`reset_env` with :attr:`default_params` when ``params`` is None."""
        return self.reset_env(key, self.default_params if params is None else params, state, tables)

    def step_env(self, key, state: Any, action: jnp.ndarray, params: Any, tables: Any = None):
        """One step with an action of :meth:`action_space` (one per joint,
        [J] int32 indices into ``params.increments``, or a ``discrete`` joint
        action: :meth:`joint_actions`), without a reset. The action's shape
        and dtype are checked when traced, its values where concrete
        (:func:`checked_action`).

        Returns:
          (obs, state, reward, terminated, info): info has the end-effector
          ``pos``, the ``distance`` to the goal and ``truncated`` (the step
          limit is hit without reaching the goal). ``key`` is unused (the
          dynamics are deterministic).
        """
        del key
        discrete = self.spec.action_space == "discrete"
        action = checked_action(action, () if discrete else (self.spec.n_joints,), self.num_actions)
        new = self.advance(state, self.joint_actions(action), params, tables)
        ev = self.evaluate(new, params)
        return ev.obs, new, ev.reward, ev.terminated, {**info_of(ev), "truncated": ev.truncated}

    def step(
        self,
        key,
        state: Any,
        action: jnp.ndarray,
        params: Any = None,
        tables: Any = None,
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

    def get_obs(self, state: Any, params: Any = None, key=None) -> jnp.ndarray:
        """The observation of ``state``."""
        return self.evaluate(state, self.default_params if params is None else params).obs

    def observe(self, key, state: Any, action, params: Any) -> jnp.ndarray:
        """gymnax 1.1's observation hook: :meth:`get_obs`."""
        del key, action
        return self.get_obs(state, params)

    def is_terminated(self, state: Any, params: Any) -> jnp.ndarray:
        """The goal is reached: the reward kind's success rule (within
        ``tolerance``; with the ``authors`` reward, also the elbow joint >= 0)."""
        return self.evaluate(state, params).terminated

    def is_terminal(self, state: Any, params: Any) -> jnp.ndarray:
        """gymnax's legacy name of :meth:`is_terminated`."""
        return self.is_terminated(state, params)

    def is_truncated(self, state: Any, params: Any) -> jnp.ndarray:
        """The step limit is hit without reaching the goal."""
        return self.evaluate(state, params).truncated

    def discount(self, state: Any, params: Any) -> jnp.ndarray:
        """0.0 where the goal is reached, 1.0 elsewhere."""
        return jnp.where(self.is_terminated(state, params), 0.0, 1.0)
