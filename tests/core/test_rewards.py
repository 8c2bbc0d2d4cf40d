"""Every reward kind and the shaping term at hand-computed points (the
expected values are numbers written here, with their arithmetic)."""

import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax.core import rewards


def params(**kw):
    base = dict(
        goal_beta=2.0,
        goal_n=2.0,
        step_beta=2.0,
        step_n=2.0,
        step_eps=0.5,
        elbow_offset=10.0,
        elbow_gain=0.1,
        goal_value=1.0,
        step_value=-0.1,
        fail_value=-1.0,
        shaping_beta=2.0,
        shaping_n=1.0,
        shaping_gamma=0.9,
    )
    base.update(kw)
    return rewards.RewardParams(**{k: jnp.float32(v) for k, v in base.items()})


def r(kind, d, reached=False, truncated=False, q_elbow=0.0, **kw):
    return float(rewards.reward(kind, jnp.float32(d), reached, truncated, jnp.float32(q_elbow), params(**kw)))


def test_continuous_eq4_eq5():
    # Eq. (4) at the goal: 2 / (1 + 0.5^2) = 2 / 1.25 = 1.6.
    assert r("continuous", 0.5, reached=True) == pytest.approx(1.6, rel=1e-6)
    # Eq. (5) elsewhere: -2 * 3^2 - 0.5 = -18.5, truncated or not.
    assert r("continuous", 3.0) == pytest.approx(-18.5, rel=1e-6)
    assert r("continuous", 3.0, truncated=True) == pytest.approx(-18.5, rel=1e-6)
    # The authors' constants: 1e8 / (1 + 1^2) = 5e7; -(1e-4 * 10^5) = -10.
    kw = dict(goal_beta=1e8, goal_n=2.0, step_beta=1e-4, step_n=5.0, step_eps=0.0)
    assert r("continuous", 1.0, reached=True, **kw) == pytest.approx(5e7, rel=1e-6)
    assert r("continuous", 10.0, **kw) == pytest.approx(-10.0, rel=1e-5)


def test_authors_elbow_penalty():
    kw = dict(step_beta=1e-4, step_n=5.0, step_eps=0.0)
    # Elbow >= 0: pen = 1, r = -(1e-4 * 10^5) = -10.
    assert r("authors", 10.0, q_elbow=0.3, **kw) == pytest.approx(-10.0, rel=1e-5)
    # Elbow -0.5 rad = -28.6479 deg: pen = 10 + 0.1 * 28.6479 = 12.86479; r = -128.6479.
    assert r("authors", 10.0, q_elbow=-0.5, **kw) == pytest.approx(-128.6479, rel=1e-5)
    # At the goal the penalty does not apply: 2 / (1 + 0.25) = 1.6.
    assert r("authors", 0.5, reached=True, q_elbow=-0.5) == pytest.approx(1.6, rel=1e-6)


def test_discrete_values():
    assert r("discrete", 0.3, reached=True) == 1.0
    assert r("discrete", 7.0, truncated=True) == -1.0
    assert r("discrete", 7.0) == pytest.approx(-0.1)


def test_unknown_kind():
    with pytest.raises(ValueError, match="reward kind must be one of"):
        r("bogus", 1.0)


def test_shaping_hand_computed():
    p = params()
    # Phi(d) = -2 d: F = 0.9 * (-2 * 3) - (-2 * 4) = -5.4 + 8 = 2.6.
    assert float(rewards.shaping(4.0, 3.0, False, p)) == pytest.approx(2.6, rel=1e-6)
    # Moving away: 0.9 * (-2 * 5) - (-2 * 4) = -9 + 8 = -1.
    assert float(rewards.shaping(4.0, 5.0, False, p)) == pytest.approx(-1.0, rel=1e-6)
    # A reached goal is absorbing, Phi = 0 there: F = 0 - (-8) = 8.
    assert float(rewards.shaping(4.0, 0.5, True, p)) == pytest.approx(8.0, rel=1e-6)
    # Phi = -0.5 d^2, gamma_s = 1: F = -0.5 * 1 - (-0.5 * 4) = 1.5.
    p2 = params(shaping_beta=0.5, shaping_n=2.0, shaping_gamma=1.0)
    assert float(rewards.shaping(2.0, 1.0, False, p2)) == pytest.approx(1.5, rel=1e-6)


def test_potential_and_safe_power_points():
    p = params(shaping_beta=3.0, shaping_n=2.0)
    # Phi(2) = -3 * 2^2 = -12.
    assert float(rewards.potential(jnp.float32(2.0), p)) == pytest.approx(-12.0, rel=1e-6)
    # scale d^n: 0.5 * 4^1.5 = 0.5 * 8 = 4; 0^0 = 1; 0^2 = 0.
    sp = lambda d, n, s: float(rewards.safe_power(jnp.float32(d), jnp.float32(n), jnp.float32(s)))
    assert sp(4.0, 1.5, 0.5) == pytest.approx(4.0, rel=1e-6)
    assert sp(0.0, 0.0, 7.0) == pytest.approx(7.0, rel=1e-6)
    assert sp(0.0, 2.0, 7.0) == 0.0
    np.testing.assert_allclose(sp(1e3, 64.0, 1.0), 2.0**115, rtol=1e-5)  # saturates
