"""Lenient Q-learning: negative TD errors forgiven with probability
1 - exp(-k T(s, a)); every update cools T(s, a)."""

import jax.numpy as jnp
import numpy as np
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.agents import learners
from dmarl_jax.agents.learners import lenient

L = learners.get("lenient")


def test_leniency_and_update_hand_computed():
    # l = 1 - exp(-k T) = 1 - exp(-2 * 0.5) = 0.63212.
    np.testing.assert_allclose(float(lenient.leniency(jnp.float32(0.5), jnp.float32(2.0))), 1 - np.exp(-1.0), rtol=1e-6)
    p = C.params(tiny({"agent.lenient_k": 2.0, "agent.lenient_decay": 0.9})).agent

    def step(delta, u, temp=0.5):
        inc, t = L.update(jnp.float32(delta), jnp.float32(0.3), jnp.float32(temp), jnp.float32(u), p)
        return float(inc), float(t)

    assert step(2.0, 0.0) == pytest.approx((0.6, 0.45))  # positive: always applied; T cools 0.5 * 0.9
    assert step(0.5, 0.0) == pytest.approx((0.15, 0.45))  # however small, with u < l: applied
    assert step(-2.0, 0.62) == pytest.approx((0.0, 0.45))  # u < l: forgiven, still cooled
    assert step(-2.0, 0.64) == pytest.approx((-0.6, 0.45))  # u >= l: applied
    # A cold entry (T = 0) is never forgiven: an ordinary Q-learner.
    assert step(-1.0, 0.0, temp=0.0) == pytest.approx((-0.3, 0.0))
    # Max target; one uniform per agent per step; a temperature table from t0.
    assert float(L.target(jnp.asarray([1.0, 9.0]), jnp.int32(0), 0.0, "random")) == 9.0
    assert L.uniforms == 1
    t0 = C.params(tiny({"agent.lenient_t0": 3.0})).agent
    np.testing.assert_array_equal(np.asarray(L.init_extra((2, 3, 4), t0)), np.full((2, 3, 4), 3.0, np.float32))
