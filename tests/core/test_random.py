"""The loop's Threefry-2x32 against jax's, bit for bit."""

import jax
import jax.extend.random as jex_random
import jax.numpy as jnp
import numpy as np

from dmarl_jax.core import random as drandom
from dmarl_jax.train import draw_words


def test_threefry_matches_jax_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(5):
        k = rng.integers(0, 2**32, size=2, dtype=np.uint32)
        x = rng.integers(0, 2**32, size=(2, 64), dtype=np.uint32)
        ours = jax.jit(drandom.threefry2x32)(jnp.uint32(k[0]), jnp.uint32(k[1]), x[0], x[1])
        ref = jex_random.threefry_2x32(jnp.asarray(k), jnp.asarray(x.reshape(-1)))
        ref = np.asarray(ref).reshape(2, 64)
        np.testing.assert_array_equal(np.asarray(ours[0]), ref[0])
        np.testing.assert_array_equal(np.asarray(ours[1]), ref[1])


def test_draw_words_layout_and_independence():
    key = jax.random.key(3)
    w = np.asarray(draw_words(key, 5, 5))
    data = jax.random.key_data(key)
    y0, y1 = drandom.threefry2x32(data[0], data[1], jnp.full(3, 5, jnp.uint32), jnp.arange(3, dtype=jnp.uint32))
    np.testing.assert_array_equal(w, np.concatenate([np.asarray(y0), np.asarray(y1)])[:5])
    # Different draws and different keys give different words.
    assert not np.array_equal(w, np.asarray(draw_words(key, 6, 5)))
    assert not np.array_equal(w, np.asarray(draw_words(jax.random.key(4), 5, 5)))
    # Roughly uniform bits.
    many = np.asarray(jax.vmap(lambda i: draw_words(key, i, 4))(jnp.arange(4096, dtype=jnp.uint32)))
    bits = np.unpackbits(many.view(np.uint8))
    assert abs(bits.mean() - 0.5) < 0.01
