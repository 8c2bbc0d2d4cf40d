"""The gaussian reward kind, r = beta exp(-d^2 / sigma^2) at every step, at
hand-computed points (the expected values are numbers written here, with
their arithmetic), and its success rule, config keys and bound."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.config import numerics
from dmarl_jax.core import rewards
from dmarl_jax.train import make_train

G = rewards.get("gaussian")


def r(d, reached=False, truncated=False, beta=2.0, sigma=1.5):
    p = rewards.RewardParams(gaussian_beta=jnp.float32(beta), gaussian_sigma=jnp.float32(sigma))
    return float(rewards.reward("gaussian", jnp.float32(d), reached, truncated, jnp.float32(-1.0), p))


def test_hand_computed_values():
    # d = 0: 2 exp(0) = 2.
    assert r(0.0) == pytest.approx(2.0, rel=1e-6)
    # d = sigma = 1.5: 2 exp(-1) = 2 * 0.36787944 = 0.73575888.
    assert r(1.5) == pytest.approx(0.73575888, rel=1e-6)
    # d = 3 = 2 sigma: 2 exp(-4) = 2 * 0.01831564 = 0.03663128.
    assert r(3.0) == pytest.approx(0.03663128, rel=1e-5)
    # beta 1, sigma 2, d = 1: exp(-1/4) = 0.77880078.
    assert r(1.0, beta=1.0, sigma=2.0) == pytest.approx(0.77880078, rel=1e-6)


def test_the_same_formula_at_the_goal_and_on_a_truncated_step():
    assert r(1.5, reached=True) == r(1.5) == r(1.5, truncated=True)


def test_far_away_the_reward_is_zero_not_nan():
    # (1e18 / 1e-30)^2 overflows float32 to inf; exp2(-inf) = 0.
    assert r(1e18, sigma=1e-30) == 0.0
    assert r(0.0, sigma=1e-30) == pytest.approx(2.0, rel=1e-6)


def test_success_is_the_distance_rule_whatever_the_elbow():
    assert bool(rewards.success("gaussian", jnp.float32(0.5), jnp.float32(0.5), jnp.float32(-3.0)))
    assert not bool(rewards.success("gaussian", jnp.float32(0.6), jnp.float32(0.5), jnp.float32(3.0)))
    assert not G.elbow and G.saturation is None


def test_config_keys_reach_its_fields_and_bound_it():
    cfg = tiny({"reward.kind": "gaussian", "reward.gaussian_beta": 3.0, "reward.gaussian_sigma": 0.25})
    rp = C.params(cfg).env.reward
    assert float(rp.gaussian_beta) == 3.0 and float(rp.gaussian_sigma) == 0.25
    assert numerics.max_abs_reward(cfg) == 3.0  # |beta exp(-x)| <= beta
    # The defaults are the declared ones: beta 1, sigma 1.
    d = C.validate({"reward": {"kind": "gaussian"}})["reward"]
    assert (d["gaussian_beta"], d["gaussian_sigma"]) == (1.0, 1.0)
    with pytest.raises(C.ConfigError, match=r"reward.gaussian_sigma: 0.0 is out of range; allowed: \(0, inf\]"):
        tiny({"reward.kind": "gaussian", "reward.gaussian_sigma": 0.0})


def test_a_run_pays_it_every_step():
    cfg = tiny(
        {
            "reward.kind": "gaussian",
            "reward.gaussian_sigma": 40.0,
            "experiment.episodes": 2,
            "env.max_steps": 5,
            "env.tolerance": 0.01,
        }
    )
    out = make_train(C.train_spec(cfg))(jax.random.key(0), C.params(cfg))
    steps, returns = np.asarray(out.steps), np.asarray(out.returns)
    # Every reward lies in (0, 1]: the return of n steps is in (0, n].
    assert (returns > 0).all() and (returns <= steps + 1e-6).all()
    assert math.isfinite(float(returns.sum()))
