"""The arm's joints as agents, in JaxMARL's ``MultiAgentEnv`` protocol.

:class:`MultiAgentReachEnv` wraps a :class:`~dmarl_jax.core.env.ReachEnv`
(one agent choosing one increment per joint) as J agents ``joint_0`` ..
``joint_{J-1}``, one per joint, each choosing its joint's increment:
``reset(key) -> (obs, state)`` and ``step(key, state, actions) -> (obs,
state, rewards, dones, infos)`` with JaxMARL's automatic reset, every dict
keyed by agent (``dones`` also by ``"__all__"``). The dynamics are
ReachEnv's own: ``step`` calls :meth:`ReachEnv.step` with the agents'
actions stacked in agent order, so the same keys and actions give the same
states, rewards and episode ends bit for bit.

The class is JaxMARL's protocol by duck typing, not a subclass: importing
jaxmarl loads all of its environments (seconds, and it prints to stdout),
and nothing in JaxMARL's wrappers or baselines tests for the base class.
The spaces are gymnax's ``Discrete`` and ``Box`` where gymnax is installed
(it is with jaxmarl, whose ``get_space_dim`` accepts them), else
:mod:`dmarl_jax.core.spaces`' same-named classes; both have JaxMARL's
``n``, ``shape``, ``dtype``, ``sample(key)`` and ``contains(x)``.

Observations (:meth:`MultiAgentReachEnv.get_obs`):

- ``indices`` (the default): agent i's int32 [1], its tabular state index
  (ReachEnv's ``obs[i]``: the goal reaching index times max(n_bins, 1)
  plus its joint's bin);
- ``continuous``: float32 [2 + 9 + J]: its joint's two features (cos, sin
  of its angle; a prismatic joint's travel in [-1, 1] and 0), the task's
  shared nine (tool, goal, goal - tool, divided by the reach), and its
  one-hot id.

:meth:`MultiAgentReachEnv.world_state` is the single-agent continuous
observation of a state, float32 [2 J + 9] (towards a ``pose`` goal
[2 J + 15], with the goal frame's axes in the tool frame), for centralised
critics.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp

from dmarl_jax.core import observations, spaces
from dmarl_jax.core.env import EnvParams, EnvState, ReachEnv
from dmarl_jax.interop.make import make

__all__ = ["MultiAgentReachEnv", "make_multi_agent"]

#: Entries of the continuous observation the agents share towards a position goal (tool, goal, goal - tool).
N_SHARED = 9


class MultiAgentReachEnv:
    """J joint agents reaching one goal together (see the module's docstring).

    Args:
      env: the single-agent env (:func:`dmarl_jax.make`'s).
      params: its params; default ``env.default_params``.

    Attributes:
      agents: ``["joint_0", ..., "joint_{J-1}"]``, in the order of the
        joints (agent i moves joint i).
      num_agents: J.
      observation_spaces, action_spaces: each agent's space, by name.
      env, params: the wrapped ReachEnv and the params it runs with.
    """

    def __init__(self, env: ReachEnv, params: EnvParams | None = None):
        self.env = env
        self.params = env.default_params if params is None else params
        spec = env.spec
        self.num_agents = spec.n_joints
        self.agents = [f"joint_{i}" for i in range(spec.n_joints)]
        self.continuous = spec.observation == "continuous"
        # The continuous view of a state, through ReachEnv's own observation.
        self._world = ReachEnv(dataclasses.replace(spec, observation="continuous"), self.params)
        self.observation_spaces = {a: self._observation_space() for a in self.agents}
        self.action_spaces = {a: spaces.discrete(spec.n_actions) for a in self.agents}

    def __repr__(self) -> str:
        return f"MultiAgentReachEnv({self.env.name!r}, {self.num_agents} agents)"

    @property
    def name(self) -> str:
        return self.env.name

    @property
    def max_steps(self) -> int:
        """The step limit at which an episode is truncated."""
        return self.env.spec.max_steps

    @property
    def agent_classes(self) -> dict:
        """One class, ``joint``, holding every agent."""
        return {"joint": list(self.agents)}

    @property
    def world_state_size(self) -> int:
        """Entries of :meth:`world_state`: 2 J + 9 (2 J + 15 towards a ``pose`` goal)."""
        return observations.n_features(self.num_agents, self.env.spec.goal_mode)

    def observation_space(self, agent: str):
        """Agent ``agent``'s observation space: a Box of int32 [1] in
        0 .. n_states - 1 (``indices``), or of float32 [2 + 9 + J]."""
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str):
        """Agent ``agent``'s action space: Discrete(n_actions), its joint's increment."""
        return self.action_spaces[self._check_agent(agent)]

    # -- the protocol --------------------------------------------------------
    @partial(jax.jit, static_argnums=(0,))
    def reset(self, key: jax.Array) -> tuple[dict, EnvState]:
        """(obs, state) of a new episode towards a goal drawn from ``key`` (:meth:`ReachEnv.reset`)."""
        obs, state = self.env.reset(key, self.params)
        return self._split(obs), state

    @partial(jax.jit, static_argnums=(0,))
    def step(self, key: jax.Array, state: EnvState, actions: dict, reset_state: EnvState | None = None):
        """One step of every joint, and where the episode ended the next one's
        start: :meth:`ReachEnv.step` (its key use, its reset), or
        ``reset_state`` where given (JaxMARL's option).

        Args:
          key: the step's key.
          state: the current state.
          actions: one int array of shape () or (1,) per agent, its
            joint's increment index in 0 .. n_actions - 1.
          reset_state: the state to start from where the episode ended;
            default a new episode drawn from ``key``.

        Returns:
          (obs, state, rewards, dones, infos): :meth:`step_env`'s, with
          ``obs`` and ``state`` the next episode's where it ended.
        """
        obs, new, reward, terminated, truncated, info = self.env.step(
            key, state, self.joint_action(actions), self.params
        )
        done = terminated | truncated
        if reset_state is not None:
            new = jax.tree.map(lambda a, b: jnp.where(done, a, b), reset_state, new)
            obs = jnp.where(done, self.env.get_obs(reset_state, self.params), obs)
        return self._split(obs), new, *self._outcome(reward, terminated, truncated, info)

    def step_env(self, key: jax.Array, state: EnvState, actions: dict):
        """One step without a reset (:meth:`ReachEnv.step_env`).

        Returns:
          (obs, state, rewards, dones, infos): ``rewards`` the shared
          float32 reward for every agent; ``dones`` the episode's end
          (goal reached or step limit) for every agent and ``"__all__"``;
          ``infos`` float32 / bool [J], one value repeated per agent (the
          shape JaxMARL's IPPO scripts reshape to one per actor):
          ``distance`` to the goal, ``success`` and ``terminated`` (the goal
          is reached), ``truncated`` (the step limit is hit first; never
          both).
        """
        obs, new, reward, terminated, info = self.env.step_env(key, state, self.joint_action(actions), self.params)
        return self._split(obs), new, *self._outcome(reward, terminated, info["truncated"], info)

    def get_obs(self, state: EnvState) -> dict:
        """Each agent's observation of ``state``, by name."""
        return self._split(self.env.get_obs(state, self.params))

    def get_avail_actions(self, state: EnvState) -> dict:
        """Every action is available to every agent: bool [n_actions] each."""
        del state
        return {a: jnp.ones((self.env.spec.n_actions,), bool) for a in self.agents}

    def world_state(self, state: EnvState) -> jax.Array:
        """float32 [:attr:`world_state_size`]: the single-agent continuous
        observation of ``state`` (ReachEnv's with ``observation.kind =
        "continuous"``); towards a ``pose`` goal the same features of the
        goal's position, then its rotation row by row [9]."""
        return self._world.get_obs(state, self.params)

    def joint_action(self, actions: dict) -> jax.Array:
        """[J] int32, the agents' actions stacked in agent order (ReachEnv's
        action).

        Raises:
          ValueError: an agent is missing or unknown, or an action is not an
            integer array of shape () or (1,) (at trace time).
        """
        names = set(actions)
        if names != set(self.agents):
            missing, unknown = sorted(set(self.agents) - names), sorted(names - set(self.agents))
            raise ValueError(
                f"actions must have one entry per agent {self.agents[0]} .. {self.agents[-1]}; "
                f"missing {missing}, unknown {unknown}"
            )
        stacked = []
        for agent in self.agents:
            a = jnp.asarray(actions[agent])
            if a.shape not in ((), (1,)) or not jnp.issubdtype(a.dtype, jnp.integer):
                raise ValueError(
                    f"actions[{agent!r}] must be an integer array of shape () or (1,), got {a.dtype} of shape {a.shape}"
                )
            stacked.append(a.reshape(()))
        return jnp.stack(stacked).astype(jnp.int32)

    # -- pieces --------------------------------------------------------------
    def _check_agent(self, agent: str) -> str:
        if agent not in self.observation_spaces:
            raise KeyError(f"agent must be one of {self.agents[0]} .. {self.agents[-1]}, got {agent!r}")
        return agent

    def _observation_space(self):
        J = self.num_agents
        if not self.continuous:
            n = self.env.spec.n_states
            return spaces.box(0, n - 1, (1,), jnp.int32)
        low, high = observations.continuous_bounds(J, self.env.spec.goal_mode)
        low = jnp.concatenate([low[:2], low[2 * J :], jnp.zeros(J)]).astype(jnp.float32)
        high = jnp.concatenate([high[:2], high[2 * J :], jnp.ones(J)]).astype(jnp.float32)
        return spaces.box(low, high, low.shape, jnp.float32)

    def _split(self, obs: jax.Array) -> dict:
        """Each agent's view of ReachEnv's observation ``obs``."""
        if not self.continuous:
            return {a: obs[i : i + 1] for i, a in enumerate(self.agents)}
        J = self.num_agents
        shared, ids = obs[2 * J :], jnp.eye(J, dtype=jnp.float32)
        return {a: jnp.concatenate([obs[2 * i : 2 * i + 2], shared, ids[i]]) for i, a in enumerate(self.agents)}

    def _outcome(self, reward, terminated, truncated, info) -> tuple[dict, dict, dict]:
        """(rewards, dones, infos) of one step."""
        reward = jnp.asarray(reward, jnp.float32)
        done = terminated | truncated
        rewards = {a: reward for a in self.agents}
        dones = {**{a: done for a in self.agents}, "__all__": done}
        per_agent = lambda x: jnp.full((self.num_agents,), x)
        infos = {
            "distance": per_agent(jnp.asarray(info["distance"], jnp.float32)),
            "success": per_agent(terminated),
            "terminated": per_agent(terminated),
            "truncated": per_agent(truncated),
        }
        return rewards, dones, infos


def make_multi_agent(name_or_path, **overrides) -> MultiAgentReachEnv:
    """The joints of a config's arm as agents, as ``jaxmarl.make`` returns an
    env (it holds its params).

    Args:
      name_or_path: a shipped config's name (``"paper_planar"``) or a TOML file.
      **overrides: config values, per section or as dotted keys
        (:func:`dmarl_jax.interop.make.config_of`);
        ``observation={"kind": "continuous"}`` gives each agent the vector
        observation.

    Example::

      env = dmarl_jax.make_multi_agent("paper_planar")
      obs, state = env.reset(jax.random.key(0))
      actions = {a: env.action_space(a).sample(k) for a, k in zip(env.agents, jax.random.split(key, env.num_agents))}
      obs, state, rewards, dones, infos = env.step(jax.random.key(1), state, actions)
    """
    env, params = make(name_or_path, **overrides)
    return MultiAgentReachEnv(env, params)
