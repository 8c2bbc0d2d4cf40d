"""Counter-based random words for the training loop: Threefry-2x32.

``jax.random`` on the CPU lowers Threefry as a rolled loop (to keep compile
times short), and a step that folds in its index and then draws bits runs
two such loops per step; in the training loop that costs more than the rest
of a step together. This module evaluates the same Threefry-2x32 function
(Salmon et al., SC 2011; 20 rounds, as ``jax.random``'s default) unrolled,
once per step, on the counters ``(index, 0), (index, 1), ...`` under the
run's key. tests/core/test_random.py checks it against
``jax.extend.random.threefry_2x32`` bit for bit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


def _rotl(x, r: int):
    return (x << jnp.uint32(r)) | (x >> jnp.uint32(32 - r))


def threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32 with 20 rounds on uint32 arrays (broadcast together).

    Args:
      k0, k1: the two key words.
      x0, x1: the two counter words of each block.

    Returns:
      (y0, y1), the two output words of each block.
    """
    ks = (k0, k1, k0 ^ k1 ^ _PARITY)
    x0 = x0 + ks[0]
    x1 = x1 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = _rotl(x1, r) ^ x0
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + jnp.uint32(i + 1)
    return x0, x1


def draw_words(key, index, n_words: int) -> jnp.ndarray:
    """[n_words] uint32 words of draw ``index`` under ``key``.

    Block b of draw ``index`` is Threefry-2x32 of the counter (index, b); its
    two outputs are words b and n_blocks + b. Distinct (key, index) pairs
    give independent words, so a run's stream depends on nothing but its own
    key and its step count.
    """
    data = jax.random.key_data(key).astype(jnp.uint32)
    n_blocks = (n_words + 1) // 2
    x0 = jnp.full((n_blocks,), index, jnp.uint32)
    x1 = jnp.arange(n_blocks, dtype=jnp.uint32)
    y0, y1 = threefry2x32(data[0], data[1], x0, x1)
    return jnp.concatenate([y0, y1])[:n_words]
