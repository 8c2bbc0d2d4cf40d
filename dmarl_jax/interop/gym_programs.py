"""What :class:`~dmarl_jax.interop.reach_gym_env.ReachGymEnv` and
:class:`~dmarl_jax.interop.reach_vector_env.ReachVectorEnv` share: the env
and params from a config (:func:`build_env`), the Gymnasium spaces
(:func:`gymnasium_space`), the compiled reset and step programs
(:func:`programs`), the episode chain's keys (:func:`seed_words`,
:func:`episode_key`) and the checks and conversions between numpy and JAX.
The seeding scheme is described in :mod:`dmarl_jax.interop.gymnasium_env`.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces as gym_spaces

from dmarl_jax.config.schema import short
from dmarl_jax.core import goals, robots
from dmarl_jax.core.env import EnvParams, EnvSpec, EnvState, ReachEnv
from dmarl_jax.interop.make import make

__all__ = [
    "Programs",
    "build_env",
    "check_actions",
    "episode_key",
    "goal_option",
    "gymnasium_space",
    "host_info",
    "programs",
    "seed_words",
]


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


def build_env(
    name_or_path,
    gymnax_env: ReachEnv | None,
    env_params: EnvParams | None,
    max_episode_steps: int | None,
    overrides: dict,
) -> tuple[ReachEnv, EnvParams]:
    """The env and params of an env's constructor arguments: ``gymnax_env``
    and ``env_params`` (default its ``default_params``) as given, or built
    from the config ``name_or_path`` with ``overrides`` (and
    ``max_episode_steps`` as ``env.max_steps``) by
    :func:`dmarl_jax.interop.make.make`."""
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


def seed_words(rng: np.random.Generator) -> np.ndarray:
    """[2] uint32 words of an episode chain's base key."""
    return rng.integers(0, 2**32, size=2, dtype=np.uint32)


def episode_key(words: jnp.ndarray, k: jnp.ndarray) -> jax.Array:
    """The key the k-th episode of a chain is reset with by
    :meth:`ReachEnv.step` (which draws the goal from ``split(key)[1]``)."""
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(words[0]), words[1]), k)


class Programs(NamedTuple):
    """An env's compiled programs: ``reset`` and ``step`` of one arm,
    ``vreset`` and ``vstep`` of a batch of arms."""

    reset: Any
    step: Any
    vreset: Any
    vstep: Any


def programs(env: ReachEnv) -> Programs:
    """The compiled reset and step of ``env``: a plain ReachEnv's are shared
    by every env and vector env of its structure (params are arguments, so
    a config's overrides of values reuse them), a subclass's are its own."""
    return _programs_of_spec(env.spec) if type(env) is ReachEnv else _compile(env)


@functools.cache
def _programs_of_spec(spec: EnvSpec) -> Programs:
    return _compile(ReachEnv(spec))


def _compile(env: ReachEnv) -> Programs:
    spec = env.spec

    def describe(state: EnvState, params: EnvParams):
        ev = env.evaluate(state, params)
        return ev.obs, {"distance": ev.distance, "pos": ev.pos, "is_success": ev.terminated}

    def reset(words, k, params, goal, last, fresh):
        """The k-th episode's first state, obs and info: towards ``goal``, or
        one drawn from the chain's key; from the home pose, or in
        ``continue`` mode from ``last`` unless ``fresh``."""
        if goal is None:
            _, drawn = env.reset_env(jax.random.split(episode_key(words, k))[1], params)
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
        keys = jax.vmap(episode_key)(words, k + 1)
        obs, new, reward, terminated, truncated, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            keys, states, actions, params
        )
        _, now = jax.vmap(describe, in_axes=(0, None))(new, params)
        final = {"distance": info["distance"], "pos": info["pos"], "is_success": terminated}
        k = k + (terminated | truncated).astype(k.dtype)
        return new, k, obs, reward, terminated, truncated, now, info["final_observation"], final

    vreset = jax.vmap(reset, in_axes=(0, 0, None, 0, 0, 0))
    return Programs(reset=jax.jit(reset), step=jax.jit(step), vreset=jax.jit(vreset), vstep=jax.jit(vstep))


def check_actions(actions, shape: tuple, n_actions: int) -> np.ndarray:
    """``actions`` as int32, checked to be integers in 0 .. n_actions - 1 of
    shape ``shape``."""
    a = np.asarray(actions)
    if a.shape != shape or not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() >= n_actions:
        raise ValueError(f"actions must be integers in 0 .. {n_actions - 1} of shape {shape}, got {short(actions)}")
    return a.astype(np.int32)


def host_info(info: dict) -> dict:
    """One arm's info as Python and numpy values."""
    return {
        "distance": float(info["distance"]),
        "pos": np.array(info["pos"], np.float32),
        "is_success": bool(info["is_success"]),
    }


#: How far a pose goal's rotation part may be from a rotation, entry by
#: entry of R R^T - I and in det R - 1: float32 rotations and ones written
#: to four decimals (0.7071 for sqrt(1/2)) pass, anything else is refused.
ROTATION_TOLERANCE = 1e-3


def _first_lane(bad: np.ndarray, goal: np.ndarray) -> tuple[int, str]:
    """The first row ``bad`` flags, and how a message names it (its lane
    where ``goal`` holds one per lane of the vector env)."""
    i = int(np.flatnonzero(bad)[0])
    return i, "" if goal.ndim == 1 else f" (lane {i})"


def goal_option(options: dict | None, spec: EnvSpec, params: EnvParams, batch: int | None = None):
    """The goal of a reset's ``options`` (``{"goal": g}``) as float32, checked,
    or None (no options, or no ``"goal"`` in them).

    g holds :attr:`EnvSpec.goal_size <dmarl_jax.core.env.EnvSpec.goal_size>`
    numbers G (a position x, y, z; a pose goal's position, then its
    rotation row by row), or for a vector env of ``batch`` lanes either G
    (every lane) or [batch, G]; every number finite, every position within
    the arm's reach plus ``params.tolerance``, every rotation a rotation.

    Raises:
      ValueError: one line naming ``options["goal"]`` (or an unknown key of
        ``options``) and what is allowed.
    """
    if options is not None and (not isinstance(options, dict) or set(options) - {"goal"}):
        given = sorted(map(str, set(options) - {"goal"})) if isinstance(options, dict) else type(options).__name__
        raise ValueError(f"options must be None or a dict with the key 'goal', got {short(given)}")
    goal = None if options is None else options.get("goal")
    if goal is None:
        return None
    G = spec.goal_size
    what = "x, y, z" if G == goals.POSITION_SIZE else "x, y, z, then the 3 x 3 rotation row by row"
    allowed = f"({G},)" if batch is None else f"({G},) or ({batch}, {G})"
    try:
        g = np.asarray(goal, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f'options["goal"] must be numbers of shape {allowed} ({what}), got {short(goal)}') from None
    if g.shape not in ((G,), (batch, G)):
        raise ValueError(f'options["goal"] has shape {g.shape}; allowed: shape {allowed} ({what}) of numbers')
    rows = g.reshape(-1, G)
    if not np.isfinite(rows).all():
        raise ValueError(f'options["goal"] must be finite, got {short(goal)}')
    reach = robots.reach_bound(jax.tree.map(np.asarray, params.robot))
    tolerance = float(params.tolerance)
    norm = np.sqrt(np.sum(np.square(rows[:, : goals.POSITION_SIZE]), axis=1))
    far = norm - reach > tolerance + 1e-5 * (norm + reach)
    if far.any():
        i, lane = _first_lane(far, g)
        raise ValueError(
            f'options["goal"]{lane} lies {norm[i]:.6g} from the base, beyond the arm\'s reach of '
            f"{reach:.6g} plus env.tolerance = {tolerance:g}: never reached; allowed: a position within "
            f"{reach + tolerance:.6g} of the base"
        )
    if G == goals.POSE_SIZE:
        rot = rows[:, goals.POSITION_SIZE :].reshape(-1, 3, 3)
        gram = np.abs(rot @ np.swapaxes(rot, 1, 2) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(rot)
        bad = (gram > ROTATION_TOLERANCE) | (np.abs(det - 1.0) > ROTATION_TOLERANCE)
        if bad.any():
            i, lane = _first_lane(bad, g)
            raise ValueError(
                f'options["goal"]{lane}: its last 9 numbers are no rotation (|R R^T - I| up to '
                f"{gram[i]:.3g}, det R = {det[i]:.6g}); "
                f"allowed: an orthonormal matrix with det 1, row by row, within {ROTATION_TOLERANCE:g}"
            )
    shape = (G,) if batch is None else (batch, G)
    return jnp.asarray(np.broadcast_to(g.astype(np.float32), shape))
