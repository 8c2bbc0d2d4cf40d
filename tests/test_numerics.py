"""Numerics: eq. (4)/(5) stay finite for any exponent and distance, and tiny
runs of every reward kind, at the edge of what validation accepts, put no
NaN or inf anywhere (jax_debug_nans and jax_debug_infs on)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.core import rewards
from dmarl_jax.train import make_train_batch

F32 = np.finfo(np.float32)
D = np.array([0.0, 1e-45, F32.tiny, 1e-30, 1e-6, 0.5, 1.0, 2.0, 80.0, 1e6, 1e18, 1e19], np.float32)
N = np.array([0.0, 1e-3, 0.5, 1.0, 2.0, 5.0, 30.0, 64.0], np.float32)
SCALE = np.array([F32.tiny, 1e-4, 1.0, 1e8, 2.0**115, 1e38], np.float32)


@pytest.fixture
def loud_floats():
    """jax_debug_nans and jax_debug_infs on for one test, restored after it
    even when it fails (a leaked flag would slow every later test)."""
    before = jax.config.jax_debug_nans, jax.config.jax_debug_infs
    jax.config.update("jax_debug_nans", True)
    jax.config.update("jax_debug_infs", True)
    try:
        yield
    finally:
        jax.config.update("jax_debug_nans", before[0])
        jax.config.update("jax_debug_infs", before[1])


def grid3():
    d, n, s = np.meshgrid(D, N, SCALE, indexing="ij")
    return jnp.asarray(d), jnp.asarray(n), jnp.asarray(s)


def test_safe_power_is_finite_saturates_and_matches_float64():
    d, n, s = grid3()
    out = np.asarray(jax.jit(rewards.safe_power)(d, n, s))
    assert np.isfinite(out).all() and (out >= 0).all()
    assert out.max() <= 2.0**115 * (1 + 1e-5)  # XLA's exp2 is within a few ulp
    d64, n64, s64 = (np.asarray(x, np.float64) for x in (d, n, s))
    with np.errstate(divide="ignore", over="ignore"):
        ref = s64 * np.where(n64 == 0, 1.0, d64**n64)
    ref = np.minimum(ref, 2.0**115)
    # Exact where float32 holds the value as a normal number. A subnormal d
    # counts as its floor, the smallest normal (or as 0 where the CPU
    # flushes it).
    normal_d = (d64 == 0) | (d64 >= F32.tiny)
    np.testing.assert_allclose(out[normal_d], ref[normal_d], rtol=2e-5, atol=1e-30)
    floor = np.asarray(rewards.safe_power(jnp.full(d.shape, F32.tiny), n, s))
    assert (out[~normal_d] <= floor[~normal_d]).all()
    one = lambda d, n: float(rewards.safe_power(jnp.float32(d), jnp.float32(n), jnp.float32(1e30)))
    assert one(0, 0) == pytest.approx(1e30, rel=1e-5)  # 0**0 = 1
    assert one(0, 1) == 0.0 and one(0, 1e-3) == 0.0  # 0**n = 0, however large the scale


def test_safe_power_is_monotone_in_distance():
    d, n, s = grid3()
    out = np.asarray(rewards.safe_power(d, n, s))
    assert (np.diff(out, axis=0) >= 0).all()


def p_reward(**kw):
    base = dict(
        goal_beta=1.0,
        goal_n=2.0,
        step_beta=1.0,
        step_n=2.0,
        step_eps=0.0,
        elbow_offset=10.0,
        elbow_gain=0.1,
        goal_value=1.0,
        step_value=0.0,
        fail_value=-1.0,
    )
    base.update(kw)
    return rewards.RewardParams(**{k: jnp.float32(v) for k, v in base.items()})


@pytest.mark.parametrize("kind", rewards.REWARD_KINDS)
@pytest.mark.parametrize("n", [0.0, 2.0, 30.0, 64.0])
def test_every_reward_kind_is_finite_at_extreme_distances(kind, n, loud_floats):
    p = p_reward(goal_beta=1e8, goal_n=n, step_beta=1e-4, step_n=n, step_eps=0.5)
    d = jnp.asarray(D[D < 1e19])  # the config refuses distances above 1e18
    q_elbow = jnp.linspace(-jnp.pi, jnp.pi, d.shape[0])
    fn = jax.jit(jax.vmap(lambda d, r, t, q: rewards.reward(kind, d, r, t, q, p)))
    for reached in (False, True):
        flags = jnp.full(d.shape, reached)
        r = np.asarray(fn(d, flags, ~flags, q_elbow))
        assert np.isfinite(r).all()
        if kind != "discrete" and reached:
            assert ((r >= 0) & (r <= 1e8)).all()  # eq. (4): beta / (1 + d^n) in [0, beta]


def tiny(**sections):
    raw = {
        "experiment": {"episodes": 3, "restarts": 2},
        "env": {"max_steps": 20, "tolerance": 2.0},
        "actions": {"step": 0.1},
        "agent": {"epsilon": 0.2},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return C.validate(raw)


def run_batch(cfg, n=2):
    spec, p = C.train_spec(cfg, return_q=True), C.params(cfg)
    keys = jax.random.split(jax.random.key(0), n)
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), p)
    return jax.block_until_ready(jax.jit(make_train_batch(spec))(keys, pb))


def assert_all_finite(out):
    for name, x in out._asdict().items():
        if name not in ("trace_q", "trace_goal"):  # NaN after an episode's end, by design
            assert np.isfinite(np.asarray(x)).all(), name


def test_debug_flags_are_live(loud_floats):
    # The check below would prove nothing if the flags had no effect.
    with pytest.raises(FloatingPointError):
        jax.jit(lambda x: jnp.log(x))(jnp.float32(-1.0)).block_until_ready()


def test_debug_flags_are_restored():
    assert not jax.config.jax_debug_nans and not jax.config.jax_debug_infs


CASES = {
    # eq. (5) with n = 30 saturates at 2**115 far from the goal (d > 14).
    "continuous_n30": dict(reward={"n": 30.0}),
    "authors_n30": dict(
        robot={"name": "scara"},
        reward={"kind": "authors", "goal_beta": 1e8, "goal_n": 2.0, "step_beta": 1e-4, "step_n": 30.0},
    ),
    "discrete": dict(reward={"kind": "discrete"}),
    "q_learning_n64": dict(reward={"n": 64.0}, agent={"learner": "q_learning"}),
    "hysteretic_gamma0": dict(reward={"n": 5.0, "beta": 1e30}, agent={"learner": "hysteretic", "gamma": 0.0}),
    # Every distance tiny: the goal is the home pose, steps of 1e-6 rad,
    # tolerance 1e-9 (rarely reached), so d^30 underflows to 0 each step.
    "tiny_d": dict(
        env={"goal_q_low": [0.0, 0.0, 0.0], "goal_q_high": [0.0, 0.0, 0.0], "tolerance": 1e-9},
        actions={"step": 1e-6},
        reward={"n": 30.0, "epsilon": 1e-3},
    ),
}


@pytest.mark.parametrize("name", CASES)
def test_tiny_runs_put_no_nan_or_inf_anywhere(name, loud_floats):
    out = run_batch(tiny(**CASES[name]))
    assert_all_finite(out)
    if name == "tiny_d":
        assert float(np.max(np.asarray(out.final_distance))) < 1e-3


def test_largest_accepted_q_growth_stays_finite(loud_floats):
    # Saturated rewards (2**115 per step) with alpha = gamma = 1: the bound
    # R + 2 (alpha R T) < F32_MAX / 2 admits T of about 2000 updates. Run
    # right at that edge; one more episode of 400 steps would be refused.
    sections = dict(
        reward={"n": 64.0},
        agent={"alpha": 1.0, "gamma": 1.0, "epsilon": 0.5},
        env={"max_steps": 400, "tolerance": 1e-3},
        experiment={"episodes": 5},
    )
    cfg = tiny(**sections)
    out = run_batch(cfg)
    assert_all_finite(out)
    q = np.asarray(out.q_tables)
    assert q.min() < -1e36  # the tables did take the saturated rewards in
    sections["experiment"] = {"episodes": 6}
    with pytest.raises(C.ConfigError, match="Q values could reach"):
        tiny(**sections)
