"""Action and observation spaces in gymnax's protocol: ``sample(key)``,
``contains(x)``, ``shape`` and ``dtype``, with ``n`` (Discrete), ``nvec``
(MultiDiscrete) or ``low`` and ``high`` (Box).

:func:`box` and :func:`discrete` return gymnax's own classes when gymnax is
installed (its wrappers test ``isinstance`` on them; it is imported on the
first call, never by ``import dmarl_jax``), and the same-named classes here
otherwise. gymnax has no space for one choice per joint: :class:`MultiDiscrete`
is this module's either way, with gymnasium's attribute name ``nvec``.

The arm's action is one choice per joint (``[actions] space =
"multidiscrete"``), or one index among the A**J joint actions
(``"discrete"``, for single-agent code): :func:`decode_joint_action` turns
it into the joints' choices, joint j's being digit j of the index in base A
(joint 0 the least significant digit, as the centralized architecture's
joint action), and :func:`encode_joint_action` back.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

#: The env's action spaces: one choice per joint, or one among the joint actions.
ACTION_SPACES = ("multidiscrete", "discrete")
#: The most joint actions A**J a ``discrete`` action space enumerates.
MAX_DISCRETE_ACTIONS = 2**20


def discrete_size_problem(n_actions: int, n_joints: int) -> str | None:
    """Why a ``discrete`` action space of ``n_actions`` choices for each of
    ``n_joints`` joints is refused (A**J above
    :data:`MAX_DISCRETE_ACTIONS`), or None where it is not."""
    size = int(n_actions) ** int(n_joints)
    if size <= MAX_DISCRETE_ACTIONS:
        return None
    return (
        f"'discrete' enumerates {n_actions}**{n_joints} = {size:,} joint actions; allowed: at most "
        f"2**20 = {MAX_DISCRETE_ACTIONS:,} (fewer actions.increments, or 'multidiscrete')"
    )


def check_action_space(space: str, n_actions: int, n_joints: int, name: str):
    """Raises ValueError, naming ``name``, where ``space`` is ``discrete``
    and :func:`discrete_size_problem` refuses its size."""
    problem = discrete_size_problem(n_actions, n_joints) if space == "discrete" else None
    if problem:
        raise ValueError(f"{name} {problem}")


def decode_joint_action(index, n_actions: int, n_joints: int) -> jax.Array:
    """[...] joint action indices in 0 .. A**J - 1 -> [..., J] int32 per-joint
    choices: joint j's is digit j of the index in base A, (index // A**j) % A
    (joint 0 the least significant digit)."""
    index = jnp.asarray(index, jnp.int32)[..., None]
    powers = jnp.asarray([n_actions**j for j in range(n_joints)], jnp.int32)
    powers = powers.reshape((1,) * (index.ndim - 1) + (n_joints,))
    return (index // powers) % jnp.int32(n_actions)


def encode_joint_action(actions, n_actions: int) -> jax.Array:
    """[..., J] per-joint choices -> [...] int32 joint action index
    sum_j a_j A**j (the inverse of :func:`decode_joint_action`)."""
    a = jnp.asarray(actions, jnp.int32)
    powers = jnp.asarray([n_actions**j for j in range(a.shape[-1])], jnp.int32)
    return jnp.sum(a * powers.reshape((1,) * (a.ndim - 1) + powers.shape), axis=-1)


class Discrete:
    """The integers 0 .. n - 1."""

    def __init__(self, n: int, dtype=jnp.int32):
        self.n, self.shape, self.dtype = int(n), (), jnp.dtype(dtype)

    def __repr__(self) -> str:
        return f"Discrete({self.n})"

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, (), 0, self.n, self.dtype)

    def contains(self, x) -> jax.Array:
        x = jnp.asarray(x)
        return (x >= 0) & (x < self.n)


class MultiDiscrete:
    """One integer per entry: entry i in 0 .. nvec[i] - 1 (one choice per
    joint for the arm's actions).

    Attributes:
      nvec: [J] int numpy array of the choices per entry.
    """

    def __init__(self, nvec, dtype=jnp.int32):
        self.nvec = np.asarray(nvec, np.int64)
        if self.nvec.ndim != 1 or np.any(self.nvec < 1):
            raise ValueError(f"MultiDiscrete.nvec must be a 1-D list of counts >= 1, got {nvec!r}")
        self.shape, self.dtype = self.nvec.shape, jnp.dtype(dtype)

    def __repr__(self) -> str:
        return f"MultiDiscrete({self.nvec.tolist()})"

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, self.shape, 0, jnp.asarray(self.nvec, self.dtype), self.dtype)

    def contains(self, x) -> jax.Array:
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.bool_(False)
        return jnp.all((x >= 0) & (x < jnp.asarray(self.nvec)))


class Box:
    """Arrays of ``shape`` with low <= x <= high elementwise."""

    def __init__(self, low, high, shape: tuple, dtype=jnp.float32):
        self.low, self.high, self.shape, self.dtype = low, high, tuple(shape), jnp.dtype(dtype)

    def __repr__(self) -> str:
        return f"Box(shape={self.shape}, dtype={self.dtype.name})"

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.uniform(key, self.shape, jnp.float32, self.low, self.high).astype(self.dtype)

    def contains(self, x) -> jax.Array:
        x = jnp.asarray(x)
        if x.shape != self.shape:
            return jnp.bool_(False)
        return jnp.all((x >= self.low) & (x <= self.high))


@functools.cache
def _gymnax_spaces():
    try:
        from gymnax.environments import spaces  # noqa: PLC0415 (optional; imported on the first space)
    except ImportError:
        return None
    return spaces


def box(low, high, shape: tuple, dtype=jnp.float32):
    """A Box: gymnax's where installed, else :class:`Box`."""
    gx = _gymnax_spaces()
    return (Box if gx is None else gx.Box)(low, high, tuple(shape), dtype)


def discrete(n: int):
    """A Discrete space: gymnax's where installed, else :class:`Discrete`."""
    gx = _gymnax_spaces()
    return Discrete(n) if gx is None else gx.Discrete(n)
