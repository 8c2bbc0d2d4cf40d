"""Expected SARSA: the target is the expectation of Q(s', .) under the
epsilon-greedy policy the agent acts with."""

import jax.numpy as jnp
import pytest

from dmarl_jax.agents import learners, td

L = learners.get("expected_sarsa")


def test_target_hand_computed():
    q_t = jnp.asarray([4.0, 7.0, 6.0])
    # epsilon 0.3: pi = (0.1, 0.8, 0.1); 0.4 + 5.6 + 0.6 = 6.6, whatever a' is.
    assert {round(float(L.target(q_t, jnp.int32(a), jnp.float32(0.3), "random")), 5) for a in range(3)} == {6.6}
    # epsilon 0: the greedy value, as Q-learning; epsilon 1: the mean 17/3.
    assert float(L.target(q_t, jnp.int32(0), jnp.float32(0.0), "random")) == pytest.approx(7.0)
    assert float(L.target(q_t, jnp.int32(0), jnp.float32(1.0), "random")) == pytest.approx(17 / 3, rel=1e-6)
    # Without an epsilon the policy is greedy (td.expected_target's default).
    assert float(td.expected_target(q_t)) == pytest.approx(7.0)
    # How the greedy mass is split among tied maxima does not change the
    # expectation: (0.8 + 0.1) * 5 + 0.1 * 2 = 4.7 with ties first or random.
    tied = jnp.asarray([5.0, 5.0, 2.0])
    assert {round(float(L.target(tied, jnp.int32(2), jnp.float32(0.3), tb)), 5) for tb in ("first", "random")} == {4.7}
    inc, _ = L.update(jnp.float32(1.5), jnp.float32(0.2), None, None, None)
    assert float(inc) == pytest.approx(0.3)
