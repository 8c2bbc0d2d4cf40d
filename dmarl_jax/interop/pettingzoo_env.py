"""The arm's joints as agents in a PettingZoo ``ParallelEnv`` over numpy.

:class:`ReachParallelEnv` steps a
:class:`~dmarl_jax.interop.multi_agent.MultiAgentReachEnv` (the agents
``joint_0`` .. ``joint_{J-1}``, one per joint, and their observations)
through compiled reset and step programs, numpy in and out, for MARL
libraries built on PettingZoo. :func:`parallel_env` builds one from a
config, as PettingZoo's ``parallel_env`` constructors do. An episode ends for
all agents at once (goal reached: terminated; step limit: truncated), after
which ``agents`` is empty until the next ``reset``.

Seeding: ``reset(seed=s)`` starts the env's key chain at
``jax.random.key(s)``; each reset draws its goal from the next key of that
chain (a reset without a seed goes on with it; the first reset without
any seed starts a chain from fresh entropy).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from pettingzoo import ParallelEnv

from dmarl_jax.core.env import EnvState
from dmarl_jax.interop import render
from dmarl_jax.interop.gym_programs import gymnasium_space
from dmarl_jax.interop.multi_agent import MultiAgentReachEnv, make_multi_agent

__all__ = ["ReachParallelEnv", "parallel_env"]


class ReachParallelEnv(ParallelEnv):
    """J joint agents reaching one goal together, a PettingZoo ``ParallelEnv``.

    Args:
      env: the multi-agent env (:func:`dmarl_jax.make_multi_agent`'s).
      render_mode: None, or ``"rgb_array"`` (the Gymnasium env's frame of
        the arm and the goal, :mod:`dmarl_jax.interop.render`).

    Spaces (Gymnasium's, one object per agent): ``action_space(agent)`` is
    Discrete(n_actions), the agent's joint's increment;
    ``observation_space(agent)`` is :class:`MultiAgentReachEnv`'s as a
    Gymnasium Box (int32 [1], the tabular state index, or float32 [2 + 9 +
    J]).

    ``reset(seed=None, options=None)`` -> (observations, infos);
    ``options`` is accepted and unused. ``step(actions)`` -> (observations,
    rewards, terminations, truncations, infos), one entry per live agent:
    rewards the shared float reward; infos ``{"distance": float,
    "success": bool}``.
    """

    metadata: dict[str, Any] = {"name": "dmarl_jax_reach_v0", "render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, env: MultiAgentReachEnv, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.env = env
        self.render_mode = render_mode
        self.possible_agents = list(env.agents)
        self.agents: list[str] = []
        self.observation_spaces = {a: gymnasium_space(env.observation_space(a)) for a in self.possible_agents}
        self.action_spaces = {a: gymnasium_space(env.action_space(a)) for a in self.possible_agents}
        self._n_actions = env.env.spec.n_actions
        self._continue = env.env.spec.start == "continue"
        self._key: jax.Array | None = None
        self._state: EnvState | None = None

        def reset(key, last):
            _, state = env.env.reset(key, env.params, last)
            return env.get_obs(state), state

        def step(state, actions):
            obs, new, rewards, dones, infos = env.step_env(jax.random.key(0), state, actions)
            return obs, new, rewards[env.agents[0]], infos

        self._reset = jax.jit(reset)
        self._step = jax.jit(step)

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    @property
    def state(self) -> EnvState | None:
        """The current :class:`~dmarl_jax.core.env.EnvState` (JAX arrays;
        None before the first reset)."""
        return self._state

    def reset(self, seed: int | None = None, options: dict | None = None):
        del options
        fresh = seed is not None or self._key is None
        chain = self._key
        if chain is None or seed is not None:
            s = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
            chain = jax.random.key(s)
        self._key, key = jax.random.split(chain)
        last = self._state if self._continue and not fresh else None
        obs, self._state = self._reset(key, last)
        self.agents = list(self.possible_agents)
        return self._host_obs(obs), {a: {} for a in self.agents}

    def step(self, actions: dict):
        if self._state is None or not self.agents:
            raise RuntimeError("the episode has ended (or none has started): call reset before step")
        obs, self._state, reward, info = self._step(self._state, self._device_actions(actions))
        reward, info = jax.device_get((reward, info))
        done_t, done_u = bool(info["terminated"][0]), bool(info["truncated"][0])
        agent_info = {"distance": float(info["distance"][0]), "success": done_t}
        live = self.agents
        out = (
            self._host_obs(obs),
            {a: float(reward) for a in live},
            {a: done_t for a in live},
            {a: done_u for a in live},
            {a: dict(agent_info) for a in live},
        )
        if done_t or done_u:
            self.agents = []
        return out

    def render(self):
        if self.render_mode is None:
            return None
        if self._state is None:
            raise RuntimeError("call reset before render")
        params = self.env.params
        return render.arm_image(params.robot, np.asarray(self._state.q), self._state.goal, float(params.tolerance))

    def close(self):
        pass

    def _host_obs(self, obs: dict) -> dict:
        obs = jax.device_get(obs)
        return {a: np.array(obs[a]) for a in self.possible_agents}

    def _device_actions(self, actions: dict) -> dict:
        """The live agents' actions as int32 arrays, each checked to be one
        integer in 0 .. n_actions - 1."""
        if set(actions) != set(self.agents):
            raise ValueError(f"actions must have one entry per live agent {self.agents}, got {sorted(actions)}")
        out = {}
        for agent in self.agents:
            a = np.asarray(actions[agent])
            if a.shape not in ((), (1,)) or not np.issubdtype(a.dtype, np.integer):
                raise ValueError(f"actions[{agent!r}] must be one integer, got {a.dtype} of shape {a.shape}")
            if not 0 <= int(a.reshape(())) < self._n_actions:
                raise ValueError(f"actions[{agent!r}] must be in 0 .. {self._n_actions - 1}, got {int(a.reshape(()))}")
            out[agent] = jnp.int32(int(a.reshape(())))
        return out


def parallel_env(name_or_path, render_mode: str | None = None, **overrides) -> ReachParallelEnv:
    """A config's arm as a PettingZoo ``ParallelEnv``, one agent per joint.

    Args:
      name_or_path: a shipped config's name (``"paper_planar"``) or a TOML file.
      render_mode: None or ``"rgb_array"``.
      **overrides: config values, per section or as dotted keys
        (``observation={"kind": "continuous"}``).
    """
    return ReachParallelEnv(make_multi_agent(name_or_path, **overrides), render_mode=render_mode)
