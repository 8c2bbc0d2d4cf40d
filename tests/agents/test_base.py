"""The records the agents layer is made of."""

import jax.numpy as jnp
import pytest

from dmarl_jax.agents import base


def test_plain_update_and_tie_breaks():
    inc, extra = base.plain_update(jnp.float32(-3.0), jnp.float32(0.25), "kept", None, None)
    assert float(inc) == pytest.approx(-0.75) and extra == "kept"  # alpha * delta; the extra passes through
    assert base.TIE_BREAKS == ("random", "first")
    assert base.Learner("x", None, None).rate_keys == ("alpha",)
    assert base.Learner("x", None, None).params == ()
