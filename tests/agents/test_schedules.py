"""The traced exponential schedule against optax's."""

import jax
import jax.numpy as jnp
import numpy as np
import optax

from dmarl_jax.agents import schedules


def test_exponential_schedule_matches_optax():
    ours = schedules.exponential(jnp.float32(0.01), jnp.float32(0.99), jnp.float32(0.001))
    ref = optax.exponential_decay(0.01, transition_steps=1, decay_rate=0.99, end_value=0.001)
    for e in [0, 1, 7, 100, 500]:
        np.testing.assert_allclose(float(ours(e)), float(ref(e)), rtol=1e-5)


def test_schedule_is_traceable_in_its_decay():
    f = jax.jit(lambda d: schedules.exponential(0.5, d, 0.0)(3))
    np.testing.assert_allclose(float(f(0.5)), 0.0625, rtol=1e-6)
