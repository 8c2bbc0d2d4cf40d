"""One arm reaching random goals as a ``gymnasium.Env``: :class:`ReachGymEnv`,
registered as the entry point of the ids ``dmarl_jax/<config>-v0`` by
:mod:`dmarl_jax.interop.gymnasium_env`, which also describes its seeding."""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.core.env import EnvParams, EnvState, ReachEnv
from dmarl_jax.interop import render
from dmarl_jax.interop.gym_programs import (
    build_env,
    check_actions,
    goal_option,
    gymnasium_space,
    host_info,
    programs,
    seed_words,
)

__all__ = ["ReachGymEnv"]


class ReachGymEnv(gymnasium.Env):
    """One arm reaching random goals, a ``gymnasium.Env``.

    Args:
      name_or_path: a shipped config's name (``"paper_scara"``) or a TOML
        file, built through :func:`dmarl_jax.interop.make.make`.
      gymnax_env, env_params: instead of a config, a
        :class:`~dmarl_jax.core.env.ReachEnv` and its params (default: its
        ``default_params``), as :func:`dmarl_jax.make` returns them.
      render_mode: None, or ``"rgb_array"`` (a uint8 frame of the arm, the
        goal and the tool, seen from above, with a side view for a
        non-planar arm: :mod:`dmarl_jax.interop.render`).
      max_episode_steps: the env's step limit (the override
        ``env={"max_steps": n}``); default the config's.
      **overrides: config overrides, per section (``observation={"kind":
        "continuous"}``) or as dotted keys.

    Spaces: ``action_space`` is MultiDiscrete([n_actions] * J), int32, one
    increment per joint, or with ``actions={"space": "discrete"}`` a
    ``gymnasium.spaces.Discrete(n_actions**J)``, one joint action (joint 0
    the least significant digit: :func:`dmarl_jax.core.spaces.decode_joint_action`);
    ``observation_space`` is MultiDiscrete([n_states] *
    J), int32, each joint agent's state index (``observation.kind =
    "indices"``), or a float32 Box [2 J + 9] (``"continuous"``; [2 J + 15]
    towards pose goals).

    ``reset(seed=None, options=None)`` -> (obs, info); ``options={"goal":
    [x, y, z]}`` sets the episode's goal instead of drawing one (a pose
    goal: the position, then the rotation row by row, 12 numbers).
    ``step(action)`` -> (obs, reward: float, terminated: bool, truncated:
    bool, info). info: ``distance`` (float, to the goal), ``pos`` (float32
    [3], the end effector) and ``is_success`` (bool, the goal is reached:
    ``terminated`` after a step).
    """

    # An instance attribute, as gymnasium.Env declares it (gymnasium.make reads the class's; __init__
    # gives each instance its own copy).
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        name_or_path=None,
        *,
        gymnax_env: ReachEnv | None = None,
        env_params: EnvParams | None = None,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        **overrides,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.gymnax_env, self.env_params = build_env(name_or_path, gymnax_env, env_params, max_episode_steps, overrides)
        self.metadata = dict(type(self).metadata)  # an instance's own: SyncVectorEnv writes into it
        self.render_mode = render_mode
        self.action_space = gymnasium_space(self.gymnax_env.action_space(self.env_params))
        self.observation_space = gymnasium_space(self.gymnax_env.observation_space(self.env_params))
        self._programs = programs(self.gymnax_env)
        self._words: np.ndarray | None = None
        self._episode = 0
        self._state: EnvState | None = None

    @property
    def max_steps(self) -> int:
        """The step limit at which an episode is truncated."""
        return self.gymnax_env.spec.max_steps

    @property
    def state(self) -> EnvState | None:
        """The current :class:`~dmarl_jax.core.env.EnvState` (JAX arrays;
        None before the first reset)."""
        return self._state

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        fresh = seed is not None or self._words is None
        if fresh:
            self._words, self._episode = seed_words(self.np_random), 0
        else:
            self._episode += 1
        last = None if fresh or self.gymnax_env.spec.start != "continue" else self._state
        goal = goal_option(options, self.gymnax_env.spec, self.env_params)
        state, obs, info = self._programs.reset(
            jnp.asarray(self._words), jnp.int32(self._episode), self.env_params, goal, last, jnp.bool_(False)
        )
        self._state = state
        obs, info = jax.device_get((obs, info))
        return np.array(obs), host_info(info)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset before step")
        a = check_actions(action, self.action_space.shape, self.gymnax_env.num_actions)
        new, obs, reward, terminated, truncated, info = self._programs.step(
            self._state, jnp.asarray(a), self.env_params
        )
        self._state = new
        obs, reward, terminated, truncated, info = jax.device_get((obs, reward, terminated, truncated, info))
        return np.array(obs), float(reward), bool(terminated), bool(truncated), host_info(info)

    def render(self):
        if self.render_mode is None:
            return None
        if self._state is None:
            raise RuntimeError("call reset before render")
        p = self.env_params
        return render.arm_image(p.robot, self._state.q, self._state.goal, float(p.tolerance))
