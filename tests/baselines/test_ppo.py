"""The PPO baseline: GAE, the factored policy's log-probabilities and
entropy, and the learner's reward against NumPy computed by hand; the
episode order and the scores; its config's checks; one tiny run (shapes,
determinism, a seed alone and in a batch); and that it learns."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmarl_jax
from dmarl_jax.baselines import ppo, scoring
from dmarl_jax.baselines.ppo import network
from dmarl_jax.report import metrics


def test_gae_against_a_numpy_loop():
    rng = np.random.default_rng(0)
    S, N, gamma, lam = 7, 3, 0.9, 0.8
    reward, value = rng.normal(size=(S, N)), rng.normal(size=(S, N))
    done = (rng.random((S, N)) < 0.3).astype(np.float32)
    last = rng.normal(size=N)
    traj = ppo.Transition(
        obs=None,
        action=None,
        log_prob=None,
        value=jnp.asarray(value, jnp.float32),
        reward=jnp.asarray(reward, jnp.float32),
        done=jnp.asarray(done),
        success=None,
        length=None,
    )
    adv, target = ppo.gae(traj, jnp.asarray(last, jnp.float32), gamma, lam)
    want = np.zeros((S, N))
    running, next_value = np.zeros(N), last
    for t in reversed(range(S)):
        delta = reward[t] + gamma * next_value * (1 - done[t]) - value[t]
        running = delta + gamma * lam * (1 - done[t]) * running
        want[t], next_value = running, value[t]
    np.testing.assert_allclose(np.asarray(adv), want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(target), want + value, rtol=1e-5, atol=1e-5)


def test_the_factored_policy_sums_its_heads():
    rng = np.random.default_rng(1)
    logits = rng.normal(size=(4, 3, 5)).astype(np.float32)  # batch 4, 3 joints, 5 increments
    actions = rng.integers(0, 5, size=(4, 3))
    p = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
    want_logp = np.log(p[np.arange(4)[:, None], np.arange(3)[None], actions]).sum(-1)
    want_ent = -(p * np.log(p)).sum(-1).sum(-1)
    np.testing.assert_allclose(
        np.asarray(network.log_prob(jnp.asarray(logits), jnp.asarray(actions))), want_logp, rtol=1e-5
    )
    np.testing.assert_allclose(np.asarray(network.entropy(jnp.asarray(logits))), want_ent, rtol=1e-5)


def test_the_initializer_is_flaxs_one_matrix_at_a_time():
    # Bit for bit flax's orthogonal weights under vmap over candidates and
    # seeds, and no QR of a batch in the program (jaxlib's batched CPU QR
    # can deadlock a small thread pool: see network.orthogonal).
    import flax.linen as nn

    keys = jax.random.split(jax.random.key(3), 6).reshape(2, 3)
    for shape in [(9, 64), (64, 64), (64, 15), (64, 1)]:
        ours = jax.vmap(jax.vmap(lambda k: network.orthogonal(2.0)(k, shape)))
        flax = jax.vmap(jax.vmap(lambda k: nn.initializers.orthogonal(2.0)(k, shape)))
        np.testing.assert_array_equal(np.asarray(jax.jit(ours)(keys)), np.asarray(jax.jit(flax)(keys)))
        text = str(jax.make_jaxpr(ours)(keys))
        qr_outputs = [line.split("=")[0] for line in text.splitlines() if "= qr[" in line]
        assert qr_outputs and all(f"f32[{max(shape)},{min(shape)}] " in out for out in qr_outputs), qr_outputs
    net = network.ActorCritic(n_joints=3, n_actions=5)
    text = str(jax.make_jaxpr(jax.vmap(jax.vmap(lambda k: net.init(k, jnp.zeros(9)))))(keys))
    qr_outputs = [line.split("=")[0] for line in text.splitlines() if "= qr[" in line]
    shapes = [shape for out in qr_outputs for shape in re.findall(r"f32\[([0-9,]+)\]", out)]
    assert shapes and all(shape.count(",") == 1 for shape in shapes), qr_outputs  # [m, n]: one matrix


def test_the_learned_reward_scales_symlogs_and_bootstraps_truncations():
    h = ppo.PPOConfig(reward_scale=0.5, gamma=0.9, symlog=True).hyper()
    r = jnp.asarray([-100.0, 3.0, 0.0])
    got = ppo.learned_reward(r, jnp.asarray([False, True, False]), jnp.asarray([7.0, 2.0, 5.0]), h)
    want = [0.5 * -np.log(101.0), 0.5 * np.log(4.0) + 0.9 * 2.0, 0.0]
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-6)
    h = h._replace(symlog=jnp.float32(0.0))
    got = ppo.learned_reward(r, jnp.asarray([False, False, True]), jnp.asarray([7.0, 2.0, 5.0]), h)
    np.testing.assert_allclose(np.asarray(got), [-50.0, 1.5, 4.5], rtol=1e-6)


def test_episodes_are_ordered_by_the_step_they_ended_then_by_env():
    cfg = ppo.PPOConfig(num_envs=2, num_steps=3, total_steps=6, num_minibatches=1)
    # One seed, one update, 3 steps x 2 envs: env 1 ends at step 0, both at step 2.
    done = np.array([[[[False, True], [False, False], [True, True]]]])
    success = np.array([[[[False, True], [False, False], [False, True]]]])
    length = np.array([[[[0, 5], [0, 0], [9, 2]]]])
    ((s, lengths, e),) = ppo.episodes({"done": done, "success": success, "length": length}, cfg)
    np.testing.assert_array_equal(s, [True, False, True])
    np.testing.assert_array_equal(lengths, [5, 9, 2])
    np.testing.assert_array_equal(e, [2, 6, 6])


def test_scores_of_hand_made_runs():
    rng = np.random.default_rng(2)
    never = (np.zeros(30, bool), np.full(30, 40), np.cumsum(np.full(30, 40)))
    late = np.r_[np.zeros(12, bool), np.ones(18, bool)]
    steps = rng.integers(5, 40, size=30)
    runs = [never, (late, steps, np.cumsum(steps)), (np.ones(5, bool), np.ones(5, int), np.arange(1, 6))]
    got = scoring.score(runs, "sustained_success", last=10, n_boot=50)
    e = int(metrics.episodes_to_convergence(late[None], steps[None])[0])
    assert e == 12
    assert got["runs"] == 3 and got["converged"] == pytest.approx(1 / 3)  # the 5-episode run is too short
    assert got["episodes_median"] == 12 and got["env_steps_median"] == np.cumsum(steps)[12]
    assert got["final_success_rate"] == pytest.approx((0 + 1 + 1) / 3)
    tab = scoring.tabular_runs(np.stack([late, late]), np.stack([steps, steps]))
    np.testing.assert_array_equal(tab[1][2], np.cumsum(steps))


@pytest.mark.parametrize(
    "change, field",
    [
        ({"lr": -1.0}, "lr"),
        ({"gamma": 1.5}, "gamma"),
        ({"num_envs": 0}, "num_envs"),
        ({"num_minibatches": 3}, "num_minibatches"),
        ({"total_steps": 10}, "total_steps"),
        ({"symlog": 1}, "symlog"),
    ],
)
def test_bad_hyperparameters_name_their_field(change, field):
    with pytest.raises(ValueError, match=f"PPOConfig.{field}"):
        ppo.PPOConfig().replace(**change)
    with pytest.raises(ValueError, match="no field 'lrr'"):
        ppo.PPOConfig().replace(lrr=1.0)


def test_the_indices_observation_is_refused():
    env, p = dmarl_jax.make("paper_planar")
    with pytest.raises(ValueError, match="continuous observation"):
        ppo.make_train(env, p, ppo.PPOConfig())


TINY = ppo.PPOConfig(num_envs=4, num_steps=8, total_steps=4 * 8 * 6, num_minibatches=2, update_epochs=2, hidden=16)


@pytest.fixture(scope="module")
def tiny():
    env, p = dmarl_jax.make("paper_planar", observation={"kind": "continuous"}, env={"max_steps": 10, "tolerance": 4.0})
    train = jax.jit(jax.vmap(ppo.make_train(env, p, TINY)))
    keys = jnp.stack([jax.random.key(s) for s in (0, 1, 0)])
    return env, p, train, jax.tree.map(np.asarray, train(keys))


def test_a_tiny_run(tiny):
    _env, _p, _, out = tiny
    U, S, N = TINY.num_updates, TINY.num_steps, TINY.num_envs
    assert out["done"].shape == (3, U, S, N) and out["loss"].shape == (3, U)
    assert np.isfinite(out["loss"]).all() and np.isfinite(out["value_loss"]).all()
    length, done = out["length"], out["done"]
    np.testing.assert_array_equal(length > 0, done)
    assert length.max() <= 10 and done.sum() > 10
    assert not (out["success"] & ~done).any()
    # The same seed twice gives the same run; another seed another.
    for k in out:
        np.testing.assert_array_equal(out[k][0], out[k][2])
    assert not np.array_equal(out["loss"][0], out["loss"][1])
    runs = ppo.episodes(out, TINY)
    assert all(len(r[0]) == done[i].sum() for i, r in enumerate(runs))
    assert all(np.all(np.diff(r[2]) >= 0) for r in runs)


def test_a_seed_alone_runs_as_in_the_batch(tiny):
    env, p, _, out = tiny
    alone = jax.tree.map(np.asarray, jax.jit(ppo.make_train(env, p, TINY))(jax.random.key(1)))
    for k in ("done", "success", "length"):
        np.testing.assert_array_equal(alone[k], out[k][1])
    np.testing.assert_allclose(alone["loss"], out["loss"][1], rtol=1e-4, atol=1e-5)


@pytest.mark.slow
def test_ppo_learns_to_reach_a_wide_goal():
    """With a 4-unit tolerance and 40 steps, the success rate of the last
    quarter of each seed's episodes beats the first quarter's."""
    env, p = dmarl_jax.make("paper_planar", observation={"kind": "continuous"}, env={"max_steps": 40, "tolerance": 4.0})
    cfg = ppo.PPOConfig(total_steps=30_000, lr=1e-3, ent_coef=0.01, gamma=0.95, reward_scale=0.02, symlog=True)
    out = jax.jit(jax.vmap(ppo.make_train(env, p, cfg)))(jnp.stack([jax.random.key(s) for s in range(2)]))
    for success, _, _ in ppo.episodes(jax.tree.map(np.asarray, out), cfg):
        q = len(success) // 4
        assert success[-q:].mean() > success[:q].mean() + 0.2, (success[:q].mean(), success[-q:].mean())
