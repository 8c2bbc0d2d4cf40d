"""What the reward kinds (:mod:`dmarl_jax.core.rewards`) are made of: the
:class:`Reward` record each kind's module holds, the default success rule,
and the saturating power of the paper's rewards with its float32 bound."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

# 2**this (about 4.2e34) stays finite in float32 (max ~3.4e38) with room for
# sums over an episode; magnitudes are clipped here rather than overflowing.
# config.check_numerics bounds Q values with it.
LOG2_MAX_MAGNITUDE = 115.0
_F32_TINY = float(jnp.finfo(jnp.float32).tiny)
#: log2(e), for exponentials computed with exp2 (see :func:`safe_power`).
LOG2_E = 1.4426950408889634


def safe_power(d: jnp.ndarray, n: jnp.ndarray, scale: jnp.ndarray) -> jnp.ndarray:
    r"""``scale * d**n`` for d >= 0, n >= 0, scale > 0, computed in log space.

    .. math:: \mathrm{scale}\, d^n = 2^{\log_2 \mathrm{scale} + n \log_2 d}

    The log-magnitude is clipped at 2**115 (about 4.2e34), so a large exponent
    saturates instead of overflowing float32 to inf (config.check_numerics
    bounds what such rewards can add up to); ``0**0`` is 1 and ``0**n`` is 0.
    A tiny d underflows to 0 gracefully: d is floored at float32's smallest
    normal number (below it XLA on CPU flushes to zero and log2 would give
    -inf, whose product with n = 0 is NaN).
    Base 2 on purpose: XLA's CPU ``exp``/``log`` can round differently in
    vectorised and scalar code paths, which would make a run's numbers depend
    on its batch size; ``exp2``/``log2`` do not (tests/test_reproducibility.py).
    """
    log_d = jnp.log2(jnp.maximum(d, _F32_TINY))
    n_log_d = jnp.where(n == 0, 0.0, n * log_d)
    mag = jnp.exp2(jnp.minimum(jnp.log2(scale) + n_log_d, LOG2_MAX_MAGNITUDE))
    # The floor would turn scale * 0**n into scale * tiny**n, which a large
    # scale lifts far above 0.
    return jnp.where((d == 0) & (n != 0), 0.0, mag)


def power_bound(scale, n, d):
    """An upper bound on :func:`safe_power` (scale d'^n) for every d' <= d,
    d >= 1, with its saturation: NumPy, for the config checks (``scale``,
    ``n`` and ``d`` may be arrays, one entry per setting of a sweep)."""
    return 2.0 ** np.minimum(np.log2(scale) + n * np.log2(d), LOG2_MAX_MAGNITUDE)


def within_tolerance(d, tolerance, q_elbow):
    """The default success rule: the end effector is within ``tolerance``
    of the goal."""
    del q_elbow
    return d <= tolerance


class Reward(NamedTuple):
    """A reward kind: its formula, its success rule, its config keys and
    their traced parameters, and its float32 bound.

    Attributes:
      name: the config's ``reward.kind`` value (and its module's name).
      reward: ``reward(d, reached, truncated, q_elbow, p) -> float32``, the
        reward of arriving at distance ``d`` from the goal (``reached``: the
        step ends the episode at the goal; ``truncated``: the step limit
        ends it first; ``q_elbow``: the angle of joint ``reward.elbow_joint``;
        ``p``: the :class:`~dmarl_jax.core.rewards.RewardParams`).
      params: the ``[reward]`` config keys it declares
        (:class:`~dmarl_jax.core.registry.Param`); two kinds may declare
        one key alike.
      traced: ``traced(rw) -> {field: number}``, its fields of
        :class:`~dmarl_jax.core.rewards.RewardParams` from the config's
        ``[reward]`` section (a field two kinds share must come out
        alike). Called with the declared defaults, it gives the fields'
        defaults.
      max_abs: ``max_abs(rw, d) -> bound``: an upper bound on |reward| at
        any distance up to ``d`` (>= 1), in NumPy arithmetic; ``rw``'s
        numbers and ``d`` may be arrays with one entry per setting of a
        sweep (:func:`dmarl_jax.config.numerics.max_abs_reward`).
      magnitude_keys: the keys that set that bound, for messages.
      success: ``success(d, tolerance, q_elbow) -> bool``, whether the
        state is the goal (the episode terminates there); default
        :func:`within_tolerance`.
      elbow: the kind reads ``q_elbow`` (``reward.elbow_joint`` must name a
        joint of the robot).
      saturation: ``saturation(rw) -> (key, value, formula)`` or None: a
        scale of :func:`safe_power` (``key`` the dotted config key that set
        it), which must stay below 2**:data:`LOG2_MAX_MAGNITUDE`, where the
        formula would saturate at every distance.
    """

    name: str
    reward: Callable[..., Any]
    params: tuple
    traced: Callable[[dict], dict]
    max_abs: Callable[..., Any]
    magnitude_keys: str
    success: Callable[..., Any] = within_tolerance
    elbow: bool = False
    saturation: Callable[[dict], tuple] | None = None
