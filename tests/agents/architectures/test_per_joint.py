"""One table per joint: shapes, identity encodings, one word per agent."""

import jax
import jax.numpy as jnp
import numpy as np
from builders import build, tiny

from dmarl_jax.agents import architectures

A = architectures.get("per_joint")


def test_shapes_and_encodings():
    spec, _ = build(tiny())
    assert A.table_shape(spec.env) == (3, 27 * 4, 5) and A.select_words(spec.env) == 3
    obs = jnp.asarray([5, 17, 100])
    np.testing.assert_array_equal(np.asarray(A.states(obs, spec.env)), [5, 17, 100])
    np.testing.assert_array_equal(np.asarray(A.env_actions(jnp.asarray([0, 4, 2]), spec.env)), [0, 4, 2])


def test_each_agent_selects_from_its_own_row_and_word():
    spec, _ = build(tiny())
    rows = jnp.asarray([[0, 1, 0, 0, 0], [0, 0, 0, 0, 3], [2, 0, 0, 0, 0]], jnp.float32)
    words = jnp.asarray([0x80000000, 0x80000000, 0x80000000], jnp.uint32)  # hi = 0.5: greedy at eps 0.1
    np.testing.assert_array_equal(np.asarray(A.select(rows, 0.1, words, spec.env)), [1, 4, 0])
    # Exploring agents draw their own actions: lo = 0x8000 -> (32768 * 5) >> 16 = 2.
    words = jnp.asarray([0x00008000, 0x80000000, 0x00008000], jnp.uint32)
    np.testing.assert_array_equal(np.asarray(A.select(rows, 0.1, words, spec.env)), [2, 4, 2])
    fresh = jnp.zeros((3, 5))
    w = jax.random.bits(jax.random.key(0), (3,), jnp.uint32)
    np.testing.assert_array_equal(np.asarray(A.select(fresh, 0.0, w, spec.env, "first")), [0, 0, 0])
