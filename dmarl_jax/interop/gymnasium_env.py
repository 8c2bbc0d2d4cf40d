"""The reaching task as a Gymnasium env and vector env (the ``gym`` extra).

:class:`ReachGymEnv` is a ``gymnasium.Env`` over one arm and
:class:`ReachVectorEnv` a ``gymnasium.vector.VectorEnv`` stepping ``num_envs``
arms in one compiled call (``jax.vmap`` over :meth:`ReachEnv.step
<dmarl_jax.core.env.ReachEnv.step>`, which resets a finished episode in the
same step). Both take numpy actions and return numpy observations, so
Stable-Baselines3, CleanRL or RLlib drive them like any Gymnasium env.

Importing this module registers ``dmarl_jax/<config>-v0`` for every shipped
config (:func:`register_envs`): Gymnasium 1.x loads no plugins from package
entry points, so ``import dmarl_jax.interop.gymnasium_env`` first, or name the
module in the id, ``gymnasium.make("dmarl_jax.interop.gymnasium_env:dmarl_jax/paper_scara-v0")``.
``gymnasium.make``'s keyword arguments are config overrides
(:func:`dmarl_jax.interop.make.make`), e.g. ``observation={"kind": "continuous"}``.

Seeding: ``reset(seed=s)`` seeds :attr:`np_random` (``super().reset``) and
draws the episode chain's base key from it, two uint32 words w0, w1, as
``fold_in(key(w0), w1)``; the k-th episode after it (k = 0 for the seeded
reset, +1 for every later ``reset()`` without a seed) draws its goal as
:meth:`ReachEnv.reset_env` does from ``split(fold_in(base, k))[1]``, the key
:meth:`ReachEnv.step` resets with when given ``fold_in(base, k)``. Lane i of
a vector env reset with seed s runs the chain of a single env reset with seed
s + i, automatic resets included, so the vector env's lanes are the episodes
of ``gymnasium.vector.SyncVectorEnv`` over single envs in ``SameStep`` mode.

Episodes end by the env's own rules: ``terminated`` when the goal is reached,
``truncated`` at the config's step limit (``env.max_steps``, also
:attr:`ReachGymEnv.max_steps`). The ids are registered without a TimeLimit
wrapper; ``gymnasium.make(id, max_episode_steps=n)`` adds one, which can only
end episodes earlier.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces as gym_spaces
from gymnasium.envs.registration import registry
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dmarl_jax import config as C
from dmarl_jax.core.env import EnvParams, EnvSpec, EnvState, ReachEnv
from dmarl_jax.interop import render
from dmarl_jax.interop.make import make

__all__ = ["ReachGymEnv", "ReachVectorEnv", "env_id", "gymnasium_space", "register_envs"]

NAMESPACE = "dmarl_jax"
VERSION = 0
ENTRY_POINT = f"{__name__}:ReachGymEnv"
VECTOR_ENTRY_POINT = f"{__name__}:ReachVectorEnv"


def env_id(name: str) -> str:
    """The Gymnasium id of a shipped config: ``dmarl_jax/<name>-v0``."""
    return f"{NAMESPACE}/{name}-v{VERSION}"


def register_envs() -> list[str]:
    """Register ``dmarl_jax/<name>-v0`` for every shipped config
    (``dmarl_jax.config.shipped()``), with :class:`ReachGymEnv` as entry
    point and :class:`ReachVectorEnv` as vector entry point, no TimeLimit
    wrapper (the env truncates at its own step limit). Ids already in the
    registry are left as they are. Called on import of this module.

    Returns:
      The ids this call registered.
    """
    added = []
    for name in C.shipped():
        id_ = env_id(name)
        if id_ in registry:
            continue
        gymnasium.register(
            id=id_, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT, kwargs={"name_or_path": name}
        )
        added.append(id_)
    return added


def gymnasium_space(space) -> gym_spaces.Space:
    """The Gymnasium space of one of the env's spaces
    (:mod:`dmarl_jax.core.spaces`' MultiDiscrete, or a Box or Discrete,
    gymnax's or the library's), with the same dtype."""
    if hasattr(space, "nvec"):
        return gym_spaces.MultiDiscrete(np.asarray(space.nvec), dtype=np.dtype(space.dtype))
    if hasattr(space, "low") and hasattr(space, "high"):
        dtype, shape = np.dtype(space.dtype), tuple(space.shape)
        low = np.broadcast_to(np.asarray(space.low, dtype), shape).copy()
        high = np.broadcast_to(np.asarray(space.high, dtype), shape).copy()
        return gym_spaces.Box(low, high, shape, dtype)
    if hasattr(space, "n"):
        return gym_spaces.Discrete(int(space.n))
    raise TypeError(f"no Gymnasium space for {space!r}")


def _build(
    name_or_path,
    gymnax_env: ReachEnv | None,
    env_params: EnvParams | None,
    max_episode_steps: int | None,
    overrides: dict,
) -> tuple[ReachEnv, EnvParams]:
    if gymnax_env is not None:
        if name_or_path is not None or overrides or max_episode_steps is not None:
            raise ValueError(
                "give either a config (name_or_path with overrides) or gymnax_env and env_params, not both"
            )
        return gymnax_env, (gymnax_env.default_params if env_params is None else env_params)
    if name_or_path is None:
        raise ValueError("give a config's name or TOML path, or gymnax_env (and env_params)")
    if max_episode_steps is not None:
        overrides = {**overrides, "env.max_steps": int(max_episode_steps)}
    return make(name_or_path, **overrides)


def _seed_words(rng: np.random.Generator) -> np.ndarray:
    """[2] uint32 words of an episode chain's base key."""
    return rng.integers(0, 2**32, size=2, dtype=np.uint32)


def _episode_key(words: jnp.ndarray, k: jnp.ndarray) -> jax.Array:
    """The key the k-th episode of a chain is reset with by
    :meth:`ReachEnv.step` (which draws the goal from ``split(key)[1]``)."""
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(words[0]), words[1]), k)


class _Programs(NamedTuple):
    reset: Any
    step: Any
    vreset: Any
    vstep: Any


def _programs(env: ReachEnv) -> _Programs:
    """The compiled reset and step of ``env``: a plain ReachEnv's are shared
    by every env and vector env of its structure (params are arguments, so
    a config's overrides of values reuse them), a subclass's are its own."""
    return _programs_of_spec(env.spec) if type(env) is ReachEnv else _compile(env)


@functools.cache
def _programs_of_spec(spec: EnvSpec) -> _Programs:
    return _compile(ReachEnv(spec))


def _compile(env: ReachEnv) -> _Programs:
    spec = env.spec

    def describe(state: EnvState, params: EnvParams):
        ev = env.evaluate(state, params)
        return ev.obs, {"distance": ev.distance, "pos": ev.pos, "is_success": ev.terminated}

    def reset(words, k, params, goal, last, fresh):
        """The k-th episode's first state, obs and info: towards ``goal``, or
        one drawn from the chain's key; from the home pose, or in
        ``continue`` mode from ``last`` unless ``fresh``."""
        if goal is None:
            _, drawn = env.reset_env(jax.random.split(_episode_key(words, k))[1], params)
            goal = drawn.goal
        state = env.start(goal, params)
        if last is not None and spec.start == "continue":
            going_on = env.start(goal, params, last)
            state = jax.tree.map(lambda a, b: jnp.where(fresh, a, b), state, going_on)
        return (state, *describe(state, params))

    def step(state, action, params):
        obs, new, reward, terminated, info = env.step_env(None, state, action, params)
        out = {"distance": info["distance"], "pos": info["pos"], "is_success": terminated}
        return new, obs, reward, terminated, info["truncated"], out

    def vstep(words, k, states, actions, params):
        keys = jax.vmap(_episode_key)(words, k + 1)
        obs, new, reward, terminated, truncated, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            keys, states, actions, params
        )
        _, now = jax.vmap(describe, in_axes=(0, None))(new, params)
        final = {"distance": info["distance"], "pos": info["pos"], "is_success": terminated}
        k = k + (terminated | truncated).astype(k.dtype)
        return new, k, obs, reward, terminated, truncated, now, info["final_observation"], final

    vreset = jax.vmap(reset, in_axes=(0, 0, None, 0, 0, 0))
    return _Programs(reset=jax.jit(reset), step=jax.jit(step), vreset=jax.jit(vreset), vstep=jax.jit(vstep))


def _check_actions(actions, shape: tuple, n_actions: int) -> np.ndarray:
    a = np.asarray(actions)
    if a.shape != shape or not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() >= n_actions:
        raise ValueError(f"actions must be integers in 0 .. {n_actions - 1} of shape {shape}, got {actions!r}")
    return a.astype(np.int32)


def _host_info(info: dict) -> dict:
    return {
        "distance": float(info["distance"]),
        "pos": np.array(info["pos"], np.float32),
        "is_success": bool(info["is_success"]),
    }


def _goal_option(options: dict | None, shape: tuple):
    goal = None if options is None else options.get("goal")
    return None if goal is None else jnp.asarray(np.broadcast_to(np.asarray(goal, np.float32), shape))


class ReachGymEnv(gymnasium.Env):
    """One arm reaching random goals, a ``gymnasium.Env``.

    Args:
      name_or_path: a shipped config's name (``"paper_scara"``) or a TOML
        file, built through :func:`dmarl_jax.interop.make.make`.
      gymnax_env, env_params: instead of a config, a
        :class:`~dmarl_jax.core.env.ReachEnv` and its params (default: its
        ``default_params``), as :func:`dmarl_jax.make` returns them.
      render_mode: None, or ``"rgb_array"`` (a matplotlib drawing of the
        arm and the goal, seen from above, with a side view for a non-planar
        arm).
      max_episode_steps: the env's step limit (the override
        ``env={"max_steps": n}``); default the config's.
      **overrides: config overrides, per section (``observation={"kind":
        "continuous"}``) or as dotted keys.

    Spaces: ``action_space`` is MultiDiscrete([n_actions] * J), int32, one
    increment per joint; ``observation_space`` is MultiDiscrete([n_states] *
    J), int32, each joint agent's state index (``observation.kind =
    "indices"``), or a float32 Box [2 J + 9] (``"continuous"``).

    ``reset(seed=None, options=None)`` -> (obs, info); ``options={"goal":
    [x, y, z]}`` sets the episode's goal instead of drawing one.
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
        self.gymnax_env, self.env_params = _build(name_or_path, gymnax_env, env_params, max_episode_steps, overrides)
        self.metadata = dict(type(self).metadata)  # an instance's own: SyncVectorEnv writes into it
        self.render_mode = render_mode
        self.action_space = gymnasium_space(self.gymnax_env.action_space(self.env_params))
        self.observation_space = gymnasium_space(self.gymnax_env.observation_space(self.env_params))
        self._programs = _programs(self.gymnax_env)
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
            self._words, self._episode = _seed_words(self.np_random), 0
        else:
            self._episode += 1
        last = None if fresh or self.gymnax_env.spec.start != "continue" else self._state
        goal = _goal_option(options, (3,))
        state, obs, info = self._programs.reset(
            jnp.asarray(self._words), jnp.int32(self._episode), self.env_params, goal, last, jnp.bool_(False)
        )
        self._state = state
        obs, info = jax.device_get((obs, info))
        return np.array(obs), _host_info(info)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset before step")
        a = _check_actions(action, self.action_space.shape, self.gymnax_env.spec.n_actions)
        new, obs, reward, terminated, truncated, info = self._programs.step(
            self._state, jnp.asarray(a), self.env_params
        )
        self._state = new
        obs, reward, terminated, truncated, info = jax.device_get((obs, reward, terminated, truncated, info))
        return np.array(obs), float(reward), bool(terminated), bool(truncated), _host_info(info)

    def render(self):
        if self.render_mode is None:
            return None
        if self._state is None:
            raise RuntimeError("call reset before render")
        return render.arm_image(
            self.env_params.robot,
            np.asarray(self._state.q),
            np.asarray(self._state.goal),
            float(self.env_params.tolerance),
            self.gymnax_env.name,
        )


class ReachVectorEnv(VectorEnv):
    """``num_envs`` arms stepped in one compiled call, a
    ``gymnasium.vector.VectorEnv`` with ``SameStep`` automatic reset.

    Args:
      name_or_path, gymnax_env, env_params, max_episode_steps, **overrides: as
        :class:`ReachGymEnv`.
      num_envs: the number of arms B.

    ``single_action_space`` and ``single_observation_space`` are
    :class:`ReachGymEnv`'s; ``action_space`` and ``observation_space`` are
    them batched (MultiDiscrete or Box with a leading axis B).

    ``step(actions)`` with actions [B, J] returns (obs [B, ...], rewards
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
    g}`` with g [3] or [B, 3] sets the goals.
    """

    # An instance attribute, as VectorEnv declares it; __init__ gives each instance its own copy.
    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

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
        if render_mode is not None:
            raise ValueError(f"ReachVectorEnv does not render, got render_mode={render_mode!r}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        self.gymnax_env, self.env_params = _build(name_or_path, gymnax_env, env_params, max_episode_steps, overrides)
        self.metadata = dict(type(self).metadata)
        self.num_envs = int(num_envs)
        self.render_mode = None
        gx, p = self.gymnax_env, self.env_params
        self.single_action_space = gymnasium_space(gx.action_space(p))
        self.single_observation_space = gymnasium_space(gx.observation_space(p))
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._programs = _programs(gx)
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
                self._words[i], fresh[i] = _seed_words(rng), True
        self._seeded[:] = True
        previous = jnp.zeros(B, jnp.int32) if self._episode is None else self._episode + 1
        episode = jnp.where(jnp.asarray(fresh), 0, previous)
        goal = _goal_option(options, (B, 3))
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
        a = _check_actions(actions, self.action_space.shape, self.gymnax_env.spec.n_actions)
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


register_envs()
