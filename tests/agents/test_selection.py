"""Epsilon-greedy from one random word: the bit recipe, uniform ties, the
first-action tie-break; the row readers; the policy's probabilities."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax.agents import selection as sel


def word(hi, lo):
    return jnp.uint32((hi << 16) | lo)


def test_epsilon_greedy_bits():
    q = jnp.asarray([0.0, 5.0, 5.0, 1.0, 5.0])
    # hi/65536 = 0.5 >= eps 0.1: greedy among the ties {1, 2, 4}; lo picks the k-th.
    assert int(sel.epsilon_greedy(q, 0.1, word(32768, 0))) == 1
    assert int(sel.epsilon_greedy(q, 0.1, word(32768, 30000))) == 2  # k = 30000*3>>16 = 1
    assert int(sel.epsilon_greedy(q, 0.1, word(32768, 65535))) == 4
    # hi/65536 < eps: uniform action (lo * 5) >> 16.
    assert int(sel.epsilon_greedy(q, 0.1, word(100, 0))) == 0
    assert int(sel.epsilon_greedy(q, 0.1, word(100, 40000))) == 3
    # epsilon 0 never explores, epsilon 1 always does.
    assert int(sel.epsilon_greedy(q, 0.0, word(0, 0))) == 1
    assert int(sel.epsilon_greedy(q, 1.0, word(65535, 0))) == 0


def test_first_tie_break_takes_the_lowest_maximal_action():
    q = jnp.asarray([0.0, 5.0, 5.0, 1.0, 5.0])
    for lo in (0, 30000, 65535):
        assert int(sel.epsilon_greedy(q, 0.1, word(32768, lo), "first")) == 1
    # A fresh table ties everywhere: action 0, whatever the word.
    words = jax.random.bits(jax.random.key(0), (500,), jnp.uint32)
    fresh = jax.vmap(lambda w: sel.epsilon_greedy(jnp.zeros(5), 0.0, w, "first"))(words)
    assert (np.asarray(fresh) == 0).all()
    # Exploration is unchanged by the tie-break.
    assert int(sel.epsilon_greedy(q, 0.1, word(100, 40000), "first")) == 3
    # Long rows (the generic path) agree.
    long = jnp.zeros(40).at[7].set(2.0).at[30].set(2.0)
    assert int(sel.epsilon_greedy(long, 0.0, word(0, 65535), "first")) == 7
    assert int(sel.epsilon_greedy(long, 0.0, word(0, 65535), "random")) == 30
    with pytest.raises(ValueError, match="tie_break"):
        sel.greedy(q, 0, "last")


def test_epsilon_greedy_ties_are_uniform():
    q = jnp.zeros(5)
    words = jax.random.bits(jax.random.key(0), (20000,), jnp.uint32)
    acts = np.asarray(jax.vmap(lambda w: sel.epsilon_greedy(q, 0.0, w))(words))
    counts = np.bincount(acts, minlength=5) / acts.size
    np.testing.assert_allclose(counts, 0.2, atol=0.015)


@pytest.mark.parametrize("tie_break", ["random", "first"])
def test_greedy_probabilities_are_the_selections_frequencies(tie_break):
    q = jnp.asarray([1.0, 3.0, 3.0, -2.0, 0.5])
    pi = np.asarray(sel.greedy_probabilities(q, 0.3, tie_break))
    assert pi.sum() == pytest.approx(1.0, rel=1e-6)
    words = jax.random.bits(jax.random.key(1), (40000,), jnp.uint32)
    acts = np.asarray(jax.vmap(lambda w: sel.epsilon_greedy(q, 0.3, w, tie_break))(words))
    np.testing.assert_allclose(np.bincount(acts, minlength=5) / acts.size, pi, atol=0.01)
    # Hand-computed: 0.3 / 5 = 0.06 each, plus 0.7 on the maxima.
    want = [0.06, 0.41, 0.41, 0.06, 0.06] if tie_break == "random" else [0.06, 0.76, 0.06, 0.06, 0.06]
    np.testing.assert_allclose(pi, want, rtol=1e-5)


def test_row_readers_equal_gathers_and_reductions():
    """The SARSA target Q(s', a') and the max target are read from the row
    gathered for the selection (select chain, chain of maxima for short rows;
    gather and reduction for long ones); they must equal a direct gather and
    jnp.max, ties, infinities and NaN included."""
    rng = np.random.default_rng(3)
    for n_actions in (5, 40):  # the unrolled chains, and the generic path
        rows = rng.integers(-2, 3, size=(64, n_actions)).astype(np.float32)  # many ties
        rows[0, 2], rows[1, 0], rows[2, 4] = np.inf, -np.inf, np.nan
        act = rng.integers(0, n_actions, size=64).astype(np.int32)
        picked = np.asarray(jax.jit(sel.action_value)(jnp.asarray(rows), jnp.asarray(act)))
        np.testing.assert_array_equal(picked, rows[np.arange(64), act])
        np.testing.assert_array_equal(
            np.asarray(jax.jit(sel.row_max)(jnp.asarray(rows))), np.asarray(jnp.max(jnp.asarray(rows), axis=-1))
        )


def test_kth_true():
    mask = jnp.asarray([False, True, False, True, True])
    assert [int(sel.kth_true(mask, k)) for k in range(3)] == [1, 3, 4]
    assert int(sel.kth_true(jnp.zeros(4, bool), 0)) == 0
