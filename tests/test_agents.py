"""TD updates against hand-computed values; epsilon-greedy bit recipe;
schedules against optax."""

import numpy as np
import optax
import pytest
import jax
import jax.numpy as jnp

from dmarl_jax import agents, schedules

WRAPS = [pytest.param(lambda f: f, id="nojit"), pytest.param(jax.jit, id="jit")]


@pytest.mark.parametrize("wrap", WRAPS)
def test_sarsa_td_error_hand_computed(wrap):
    q_tm1 = jnp.asarray([1.0, 2.0, 3.0])
    q_t = jnp.asarray([4.0, 5.0, 6.0])
    # r + gamma Q(s', a') - Q(s, a) = -1 + 0.9 * 6 - 2 = 2.4
    got = wrap(agents.sarsa_td_error)(q_tm1, 1, -1.0, 0.9, q_t, 2)
    np.testing.assert_allclose(float(got), 2.4, rtol=1e-6)
    # Terminal: discount 0, so delta = r - Q(s, a) = 10 - 3 = 7.
    got = wrap(agents.sarsa_td_error)(q_tm1, 2, 10.0, 0.0, q_t, 0)
    np.testing.assert_allclose(float(got), 7.0, rtol=1e-6)


@pytest.mark.parametrize("wrap", WRAPS)
def test_q_learning_td_error_hand_computed(wrap):
    q_tm1 = jnp.asarray([1.0, 2.0, 3.0])
    q_t = jnp.asarray([4.0, 7.0, 6.0])
    # -1 + 0.5 * max(4, 7, 6) - 1 = 1.5
    np.testing.assert_allclose(float(wrap(agents.q_learning_td_error)(q_tm1, 0, -1.0, 0.5, q_t)), 1.5)


def test_learning_steps():
    np.testing.assert_allclose(float(agents.learning_step("sarsa", 2.0, 0.3, 0.01)), 0.6, rtol=1e-6)
    np.testing.assert_allclose(float(agents.learning_step("hysteretic", 2.0, 0.3, 0.01)), 0.6, rtol=1e-6)
    np.testing.assert_allclose(float(agents.learning_step("hysteretic", -2.0, 0.3, 0.01)), -0.02, rtol=1e-6)
    with pytest.raises(ValueError, match="learner must be one of"):
        agents.learning_step("bogus", 1.0, 0.1, 0.1)


def test_one_update_of_one_table_hand_computed():
    """Q(s,a) += alpha [r + gamma Q(s',a') - Q(s,a)] on a 2-state table."""
    table = jnp.asarray([[0.0, 1.0], [2.0, -1.0]])
    delta = agents.sarsa_td_error(table[0], 1, 0.5, 0.9, table[1], 0)  # 0.5 + 1.8 - 1 = 1.3
    new = table.at[0, 1].add(agents.learning_step("sarsa", delta, 0.1, 0.1))
    np.testing.assert_allclose(np.asarray(new), [[0.0, 1.13], [2.0, -1.0]], rtol=1e-6)


def word(hi, lo):
    return jnp.uint32((hi << 16) | lo)


def test_epsilon_greedy_bits():
    q = jnp.asarray([0.0, 5.0, 5.0, 1.0, 5.0])
    # hi/65536 = 0.5 >= eps 0.1: greedy among the ties {1, 2, 4}; lo picks the k-th.
    assert int(agents.epsilon_greedy(q, 0.1, word(32768, 0))) == 1
    assert int(agents.epsilon_greedy(q, 0.1, word(32768, 30000))) == 2  # k = 30000*3>>16 = 1
    assert int(agents.epsilon_greedy(q, 0.1, word(32768, 65535))) == 4
    # hi/65536 < eps: uniform action (lo * 5) >> 16.
    assert int(agents.epsilon_greedy(q, 0.1, word(100, 0))) == 0
    assert int(agents.epsilon_greedy(q, 0.1, word(100, 40000))) == 3
    # epsilon 0 never explores, epsilon 1 always does.
    assert int(agents.epsilon_greedy(q, 0.0, word(0, 0))) == 1
    assert int(agents.epsilon_greedy(q, 1.0, word(65535, 0))) == 0


def test_epsilon_greedy_ties_are_uniform():
    q = jnp.zeros(5)
    words = jax.random.bits(jax.random.key(0), (20000,), jnp.uint32)
    acts = np.asarray(jax.vmap(lambda w: agents.epsilon_greedy(q, 0.0, w))(words))
    counts = np.bincount(acts, minlength=5) / acts.size
    np.testing.assert_allclose(counts, 0.2, atol=0.015)


def test_exponential_schedule_matches_optax():
    ours = schedules.exponential(jnp.float32(0.01), jnp.float32(0.99), jnp.float32(0.001))
    ref = optax.exponential_decay(0.01, transition_steps=1, decay_rate=0.99, end_value=0.001)
    for e in [0, 1, 7, 100, 500]:
        np.testing.assert_allclose(float(ours(e)), float(ref(e)), rtol=1e-5)


def test_schedule_is_traceable_in_its_decay():
    f = jax.jit(lambda d: schedules.exponential(0.5, d, 0.0)(3))
    np.testing.assert_allclose(float(f(0.5)), 0.0625, rtol=1e-6)
