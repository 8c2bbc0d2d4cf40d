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

from dmarl_jax.core import observations, spaces


def info_of(ev: Any) -> dict:
    """The ``info`` of a step: the end effector's ``pos`` and its
    ``distance`` to the goal (the distance the reward reads); for a
    ``pose`` goal also its ``position_distance`` and its ``angle`` (rad)."""
    info = {"pos": ev.pos, "distance": ev.distance}
    if ev.pose is not None:
        info.update(position_distance=ev.pose.position, angle=ev.pose.angle)
    return info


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
        """Choices of each joint's agent (the action is one per joint:
        :meth:`action_space`)."""
        return self.spec.n_actions

    def action_space(self, params: Any = None) -> spaces.MultiDiscrete:
        """[J] int32, one increment index in 0 .. n_actions - 1 per joint."""
        return spaces.MultiDiscrete([self.spec.n_actions] * self.spec.n_joints)

    def observation_space(self, params: Any = None):
        """``indices``: MultiDiscrete, [J] states in 0 .. n_states - 1;
        ``continuous``: a Box, float32 [2 J + 9] (gymnax's Box where gymnax is
        installed; see :mod:`dmarl_jax.core.spaces`)."""
        J = self.spec.n_joints
        if self.spec.observation == "continuous":
            low, high = observations.continuous_bounds(J)
            return spaces.box(low, high, (observations.n_features(J),), jnp.float32)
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
