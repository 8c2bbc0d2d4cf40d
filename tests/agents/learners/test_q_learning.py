"""Q-learning: the target is max_a Q(s', a), whatever is selected next."""

import jax.numpy as jnp
import pytest

from dmarl_jax.agents import learners

L = learners.get("q_learning")


def test_target_and_update_hand_computed():
    q_t = jnp.asarray([4.0, 7.0, 6.0])
    assert {float(L.target(q_t, jnp.int32(a), 0.1, "random")) for a in range(3)} == {7.0}
    inc, _ = L.update(jnp.float32(-2.0), jnp.float32(0.5), None, None, None)
    assert float(inc) == pytest.approx(-1.0)  # 0.5 * -2
