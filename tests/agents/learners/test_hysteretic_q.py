"""Hysteretic Q-learning: the max target with the hysteretic rates."""

import jax.numpy as jnp
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.agents import learners

L = learners.get("hysteretic_q")


def test_target_and_update_hand_computed():
    p = C.params(tiny({"agent.alpha_neg": 0.01})).agent
    assert float(L.target(jnp.asarray([1.0, 9.0]), jnp.int32(0), 0.0, "random")) == 9.0
    assert float(L.update(jnp.float32(-2.0), jnp.float32(0.3), None, None, p)[0]) == pytest.approx(-0.02)
    assert float(L.update(jnp.float32(2.0), jnp.float32(0.3), None, None, p)[0]) == pytest.approx(0.6)
