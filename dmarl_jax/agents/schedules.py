"""Per-episode schedules whose parameters are traced values.

``optax.exponential_decay`` branches in Python on its ``decay_rate`` and
``transition_steps`` (``if decay_rate == 0``), so it cannot take a traced decay
rate from a sweep. :func:`exponential` computes the same values as
``optax.exponential_decay(init, 1, decay, end_value=floor)`` (checked in the
tests) with every argument traced; it is what configs use. Through the
Python API any fixed optax schedule (a callable ``count -> value``) can
replace it: ``TrainSpec(alpha_schedule=optax.linear_schedule(...))``.
"""

from __future__ import annotations

import jax.numpy as jnp


def exponential(init, decay, floor):
    r"""``count -> max(init * decay**count, floor)`` for decay <= 1.

    .. math:: v_e = \max(v_0 \, \rho^e, v_{\min})

    With decay = 1 the value is constant (floor then has no effect when
    floor <= init). Used for epsilon (authors' code: 0.01, decayed by 0.99
    per episode) and alpha.
    """

    def schedule(count):
        value = init * jnp.power(decay, jnp.asarray(count, jnp.float32))
        return jnp.maximum(value, floor)

    return schedule
