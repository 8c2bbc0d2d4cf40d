"""Hysteretic SARSA: the SARSA target, alpha for TD errors >= 0 and
alpha_neg below."""

import jax.numpy as jnp
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.agents import learners

L = learners.get("hysteretic")


def test_update_hand_computed():
    p = C.params(tiny({"agent.alpha_neg": 0.01})).agent
    # alpha 0.3 for delta >= 0: 0.3 * 2 = 0.6; alpha_neg 0.01 below: 0.01 * -2 = -0.02.
    assert float(L.update(jnp.float32(2.0), jnp.float32(0.3), None, None, p)[0]) == pytest.approx(0.6)
    assert float(L.update(jnp.float32(-2.0), jnp.float32(0.3), None, None, p)[0]) == pytest.approx(-0.02)
    assert float(L.update(jnp.float32(0.0), jnp.float32(0.3), None, None, p)[0]) == 0.0
    # SARSA's target: the selected action's value.
    assert float(L.target(jnp.asarray([1.0, 9.0]), jnp.int32(0), 0.0, "random")) == 1.0
    assert L.rate_keys == ("alpha", "alpha_neg")
