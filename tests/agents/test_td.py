"""TD errors of one transition against hand-computed values, through the
learners' targets; the shape checks fire at trace time."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax.agents import learners, td

WRAPS = [pytest.param(lambda f: f, id="nojit"), pytest.param(jax.jit, id="jit")]


def delta(name, q_sa, r, discount, q_t, a_t, epsilon=0.0, tie_break="random", wrap=lambda f: f):
    fn = wrap(lambda *a: td.td_error(learners.get(name), *a, tie_break=tie_break))
    return float(
        fn(
            jnp.float32(q_sa),
            jnp.float32(r),
            jnp.float32(discount),
            jnp.asarray(q_t, jnp.float32),
            jnp.int32(a_t),
            jnp.float32(epsilon),
        )
    )


@pytest.mark.parametrize("wrap", WRAPS)
def test_sarsa_td_error_hand_computed(wrap):
    # r + gamma Q(s', a') - Q(s, a) = -1 + 0.9 * 6 - 2 = 2.4
    assert delta("sarsa", 2.0, -1.0, 0.9, [4.0, 5.0, 6.0], 2, wrap=wrap) == pytest.approx(2.4, rel=1e-6)
    # Terminal: discount 0, so delta = r - Q(s, a) = 10 - 3 = 7.
    assert delta("sarsa", 3.0, 10.0, 0.0, [4.0, 5.0, 6.0], 0, wrap=wrap) == pytest.approx(7.0, rel=1e-6)


@pytest.mark.parametrize("wrap", WRAPS)
def test_q_learning_td_error_hand_computed(wrap):
    # -1 + 0.5 * max(4, 7, 6) - 1 = 1.5, whatever a' is.
    for a in (0, 1, 2):
        assert delta("q_learning", 1.0, -1.0, 0.5, [4.0, 7.0, 6.0], a, wrap=wrap) == pytest.approx(1.5)


@pytest.mark.parametrize("wrap", WRAPS)
def test_expected_sarsa_td_error_hand_computed(wrap):
    # epsilon 0.3 over 3 actions, one maximum (7): pi = (0.1, 0.8, 0.1);
    # E Q = 0.1 * 4 + 0.8 * 7 + 0.1 * 6 = 6.6; delta = -1 + 0.5 * 6.6 - 1 = 1.3.
    got = delta("expected_sarsa", 1.0, -1.0, 0.5, [4.0, 7.0, 6.0], 0, epsilon=0.3, wrap=wrap)
    assert got == pytest.approx(1.3, rel=1e-6)
    # Two tied maxima share the greedy mass: pi = (0.4, 0.4, 0.2) at epsilon
    # 0.6 -> E Q = 0.4 * 7 + 0.4 * 7 + 0.2 * 1 = 5.8; delta = 0 + 1 * 5.8 - 2 = 3.8.
    assert delta("expected_sarsa", 2.0, 0.0, 1.0, [7.0, 7.0, 1.0], 2, epsilon=0.6) == pytest.approx(3.8, rel=1e-6)
    # Tied maxima: the expectation does not depend on how the tie is broken.
    # (5, 9, 9, 1) at epsilon 0.4: random ties pi = (0.1, 0.4, 0.4, 0.1),
    # first ties pi = (0.1, 0.7, 0.1, 0.1); both give
    # 0.1 * 5 + 0.8 * 9 + 0.1 * 1 = 7.8.
    row = [5.0, 9.0, 9.0, 1.0]
    assert delta("expected_sarsa", 0.0, 0.0, 1.0, row, 0, epsilon=0.4) == pytest.approx(7.8, rel=1e-6)
    assert delta("expected_sarsa", 0.0, 0.0, 1.0, row, 0, epsilon=0.4, tie_break="first") == pytest.approx(7.8)
    # Epsilon 1 gives the plain mean: (5 + 9 + 9 + 1) / 4 = 6.
    assert delta("expected_sarsa", 0.0, 0.0, 1.0, row, 3, epsilon=1.0) == pytest.approx(6.0, rel=1e-6)


def test_one_update_of_one_table_hand_computed():
    """Q(s,a) += alpha [r + gamma Q(s',a') - Q(s,a)] on a 2-state table."""
    table = jnp.asarray([[0.0, 1.0], [2.0, -1.0]])
    sarsa = learners.get("sarsa")
    d = td.td_error(
        sarsa, table[0, 1], jnp.float32(0.5), jnp.float32(0.9), table[1], jnp.int32(0), jnp.float32(0.0)
    )  # 0.5 + 0.9 * 2 - 1 = 1.3
    inc, _ = sarsa.update(d, jnp.float32(0.1), None, None, None)
    new = table.at[0, 1].add(inc)
    np.testing.assert_allclose(np.asarray(new), [[0.0, 1.13], [2.0, -1.0]], rtol=1e-6)


def test_shapes_are_checked_at_trace_time():
    sarsa = learners.get("sarsa")
    with pytest.raises(AssertionError):  # q_t must be a row [A], not a scalar
        td.td_error(sarsa, jnp.float32(0), jnp.float32(0), jnp.float32(1), jnp.float32(0), jnp.int32(0), jnp.float32(0))
    with pytest.raises(AssertionError):  # the taken action's value must be a scalar
        td.td_error(sarsa, jnp.zeros(3), jnp.float32(0), jnp.float32(1), jnp.zeros(3), jnp.int32(0), jnp.float32(0))
