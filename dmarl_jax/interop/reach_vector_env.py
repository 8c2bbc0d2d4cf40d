"""``num_envs`` arms stepped in one compiled call as a
``gymnasium.vector.VectorEnv``: :class:`ReachVectorEnv`, registered as the
vector entry point of the ids ``dmarl_jax/<config>-v0`` by
:mod:`dmarl_jax.interop.gymnasium_env`, which also describes its seeding."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dmarl_jax.core.env import EnvParams, EnvState, ReachEnv
from dmarl_jax.interop import render
from dmarl_jax.interop.gym_programs import build_env, check_actions, goal_option, gymnasium_space, programs, seed_words

__all__ = ["ReachVectorEnv"]


class ReachVectorEnv(VectorEnv):
    """``num_envs`` arms stepped in one compiled call, a
    ``gymnasium.vector.VectorEnv`` with ``SameStep`` automatic reset.

    Args:
      name_or_path, gymnax_env, env_params, max_episode_steps, **overrides: as
        :class:`~dmarl_jax.interop.reach_gym_env.ReachGymEnv`.
      num_envs: the number of arms B.
      render_mode: None, or ``"rgb_array"``: :meth:`render` returns one
        frame per lane.

    ``single_action_space`` and ``single_observation_space`` are
    :class:`~dmarl_jax.interop.reach_gym_env.ReachGymEnv`'s; ``action_space`` and ``observation_space`` are
    them batched (MultiDiscrete or Box with a leading axis B).

    ``step(actions)`` with actions [B, J] (or [B] joint actions with
    ``actions={"space": "discrete"}``) returns (obs [B, ...], rewards
    float64 [B], terminations [B], truncations [B], infos). A lane whose
    episode ends in the step is reset in the same step
    (``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``): its
    ``obs`` is the next episode's first observation, its ``infos`` entries
    (``distance``, ``pos``, ``is_success``, each with its ``_key`` mask)
    describe that first state, and ``infos["final_obs"]`` (an object array
    [B], None where the episode goes on, mask ``_final_obs``) and
    ``infos["final_info"]`` (mask ``_final_info``) hold the finished
    episode's last observation and info. ``final_obs`` and ``final_info``
    appear only in steps where some episode ends, as Gymnasium's own vector
    envs do.

    ``reset(seed=None, options=None)``: ``seed`` an int (lane i gets seed +
    i), a list with one int or None per lane, or None; ``options={"goal":
    g}`` with g [G] or [B, G] sets the goals (G = 3, or 12 for a pose
    goal: the position, then the rotation row by row).
    """

    # An instance attribute, as VectorEnv declares it; __init__ gives each instance its own copy.
    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        name_or_path=None,
        num_envs: int = 1,
        *,
        gymnax_env: ReachEnv | None = None,
        env_params: EnvParams | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **overrides,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        self.gymnax_env, self.env_params = build_env(name_or_path, gymnax_env, env_params, max_episode_steps, overrides)
        self.metadata = dict(type(self).metadata)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        gx, p = self.gymnax_env, self.env_params
        self.single_action_space = gymnasium_space(gx.action_space(p))
        self.single_observation_space = gymnasium_space(gx.observation_space(p))
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._programs = programs(gx)
        self._words = np.zeros((self.num_envs, 2), np.uint32)
        self._seeded = np.zeros(self.num_envs, bool)
        self._episode: jax.Array | None = None
        self._states: EnvState | None = None

    @property
    def max_steps(self) -> int:
        """The step limit at which an episode is truncated."""
        return self.gymnax_env.spec.max_steps

    @property
    def states(self) -> EnvState | None:
        """The B lanes' :class:`~dmarl_jax.core.env.EnvState`, batched (JAX
        arrays; None before the first reset)."""
        return self._states

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        B = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)):
            super().reset(seed=None if seed is None else int(seed))
            seeds: list[int | None] = [None] * B if seed is None else [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ValueError(f"seed must be an int, None or a list of {B} seeds, got {seed!r}")
        fresh = np.zeros(B, bool)
        for i, s in enumerate(seeds):
            if s is not None or not self._seeded[i]:
                rng = self.np_random if s is None else seeding.np_random(int(s))[0]
                self._words[i], fresh[i] = seed_words(rng), True
        self._seeded[:] = True
        previous = jnp.zeros(B, jnp.int32) if self._episode is None else self._episode + 1
        episode = jnp.where(jnp.asarray(fresh), 0, previous)
        goal = goal_option(options, self.gymnax_env.spec, self.env_params, batch=B)
        last = self._states if self.gymnax_env.spec.start == "continue" else None
        states, obs, info = self._programs.vreset(
            jnp.asarray(self._words), episode, self.env_params, goal, last, jnp.asarray(fresh)
        )
        self._states, self._episode = states, episode
        obs, info = jax.device_get((obs, info))
        return np.array(obs), self._infos(info)

    def step(self, actions):
        if self._states is None:
            raise RuntimeError("call reset before step")
        a = check_actions(actions, self.action_space.shape, self.gymnax_env.num_actions)
        out = self._programs.vstep(
            jnp.asarray(self._words), self._episode, self._states, jnp.asarray(a), self.env_params
        )
        self._states, self._episode = out[0], out[1]
        obs, reward, terminated, truncated, now, final_obs, final = jax.device_get(out[2:])
        terminated, truncated = np.array(terminated, bool), np.array(truncated, bool)
        infos = self._infos(now)
        done = terminated | truncated
        if done.any():
            lanes = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                lanes[i] = np.array(final_obs[i])
            infos["final_obs"], infos["_final_obs"] = lanes, done.copy()
            infos["final_info"], infos["_final_info"] = self._infos(final, done), done.copy()
        return np.array(obs), np.asarray(reward, np.float64), terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """With ``render_mode="rgb_array"``, one frame per lane, as
        Gymnasium's vector envs return them (``gymnasium.wrappers.vector.HumanRendering``
        tiles them): :meth:`ReachGymEnv.render
        <dmarl_jax.interop.reach_gym_env.ReachGymEnv.render>`'s frame of each
        lane's arm; None without a render mode."""
        if self.render_mode is None:
            return None
        if self._states is None:
            raise RuntimeError("call reset before render")
        p = self.env_params
        return render.arm_images(p.robot, self._states.q, self._states.goal, float(p.tolerance))

    def _infos(self, info: dict, mask: np.ndarray | None = None) -> dict:
        """Gymnasium's batched info: each key's [B] array with its ``_key``
        mask; lanes outside ``mask`` zeroed (as in ``final_info``)."""
        mask = np.ones(self.num_envs, bool) if mask is None else mask
        arrays: dict[str, np.ndarray] = {
            "distance": np.asarray(info["distance"], np.float64),
            "pos": np.asarray(info["pos"], np.float32),
            "is_success": np.asarray(info["is_success"], bool),
        }
        out = {}
        for key, value in arrays.items():
            keep = mask.reshape(mask.shape + (1,) * (value.ndim - 1))
            out[key], out[f"_{key}"] = np.where(keep, value, np.zeros_like(value)), mask.copy()
        return out
