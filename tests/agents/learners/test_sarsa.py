"""SARSA: the target is Q(s', a') of the action selected next; the
increment alpha * delta."""

import jax.numpy as jnp
import pytest

from dmarl_jax.agents import learners

L = learners.get("sarsa")


def test_target_and_update_hand_computed():
    q_t = jnp.asarray([4.0, 5.0, 6.0])
    assert [float(L.target(q_t, jnp.int32(a), 0.1, "random")) for a in range(3)] == [4.0, 5.0, 6.0]
    # alpha 0.3 * delta 2 = 0.6; no extra table.
    inc, extra = L.update(jnp.float32(2.0), jnp.float32(0.3), None, None, None)
    assert float(inc) == pytest.approx(0.6) and extra is None
    assert L.init_extra is None and L.uniforms == 0 and L.rate_keys == ("alpha",)
