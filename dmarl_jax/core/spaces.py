"""Action and observation spaces in gymnax's protocol: ``sample(key)``,
``contains(x)``, ``shape`` and ``dtype``, with ``n`` (Discrete), ``nvec``
(MultiDiscrete) or ``low`` and ``high`` (Box).

:func:`box` and :func:`discrete` return gymnax's own classes when gymnax is
installed (its wrappers test ``isinstance`` on them; it is imported on the
first call, never by ``import dmarl_jax``), and the same-named classes here
otherwise. gymnax has no space for one choice per joint: :class:`MultiDiscrete`
is this module's either way, with gymnasium's attribute name ``nvec``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np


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
