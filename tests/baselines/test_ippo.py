"""IPPO, the joints as agents: the per-agent advantages and the bootstrap of
truncated (not terminated) steps against a hand computation; one parameter
set for every joint; a tiny run (shapes, finite losses, determinism, the
episodes PPO's scoring reads); and that it learns. Its command line is
tested with MAPPO's (tests/baselines/test_mappo.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax.baselines import ippo, multi_agent, ppo
from dmarl_jax.interop.multi_agent import make_multi_agent


def test_advantages_bootstrap_truncated_steps_and_not_terminated_ones():
    # Env 0: step 1 is truncated by the step limit, step 3 reaches the goal;
    # env 1 runs on. Two agents with their own values; one shared reward.
    gamma, lam, scale = 0.9, 0.8, 0.5
    h = ppo.PPOConfig(gamma=gamma, gae_lambda=lam, reward_scale=scale, symlog=False).hyper()
    r = np.array([[1.0, 2.0], [-2.0, 0.5], [3.0, -1.0], [4.0, 1.5]])  # [S=4, N=2]
    done = np.array([[0, 0], [1, 0], [0, 0], [1, 0]], bool)
    success = np.array([[0, 0], [0, 0], [0, 0], [1, 0]], bool)
    rng = np.random.default_rng(0)
    V = rng.normal(size=(4, 2, 2))  # [S, N, J]
    F = rng.normal(size=(4, 2, 2))  # values of each step's final observation
    L = rng.normal(size=(2, 2))  # values after the last step
    traj = ppo.Transition(
        obs=jnp.zeros((4, 2, 2, 1)),
        action=jnp.zeros((4, 2, 2), jnp.int32),
        log_prob=jnp.zeros((4, 2, 2)),
        value=jnp.asarray(V, jnp.float32),
        reward=jnp.asarray(r, jnp.float32),
        done=jnp.asarray(done),
        success=jnp.asarray(success),
        length=jnp.zeros((4, 2), jnp.int32),
    )
    adv, target = multi_agent.advantages(traj, jnp.asarray(F, jnp.float32), jnp.asarray(L, jnp.float32), h)
    adv = np.asarray(adv)
    for j in range(2):
        # Env 0, by hand: the goal (step 3) ends without a bootstrap; the
        # truncation (step 1) bootstraps from its final observation, not
        # from step 2's, which starts the next episode.
        a3 = scale * r[3, 0] - V[3, 0, j]
        a2 = scale * r[2, 0] + gamma * V[3, 0, j] - V[2, 0, j] + gamma * lam * a3
        a1 = scale * r[1, 0] + gamma * F[1, 0, j] - V[1, 0, j]
        a0 = scale * r[0, 0] + gamma * V[1, 0, j] - V[0, 0, j] + gamma * lam * a1
        np.testing.assert_allclose(adv[:, 0, j], [a0, a1, a2, a3], rtol=1e-5, atol=1e-6)
        # Env 1: no episode ends; the last step bootstraps from L.
        want, running, nxt = [], 0.0, L[1, j]
        for t in reversed(range(4)):
            running = scale * r[t, 1] + gamma * nxt - V[t, 1, j] + gamma * lam * running
            want.append(running)
            nxt = V[t, 1, j]
        np.testing.assert_allclose(adv[:, 1, j], want[::-1], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(target), adv + V, rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def env():
    return make_multi_agent("paper_planar", observation={"kind": "continuous"}, env={"max_steps": 10, "tolerance": 4.0})


def test_one_parameter_set_serves_every_joint(env):
    J, A, hidden = env.num_agents, env.action_space(env.agents[0]).n, 16
    D = env.observation_space(env.agents[0]).shape[0]
    actor, critic, init = multi_agent.networks(env, ppo.PPOConfig(hidden=hidden), centralized=False)
    params = init(jax.random.key(0))
    one_mlp = lambda d_in, d_out: d_in * hidden + hidden + hidden * hidden + hidden + hidden * d_out + d_out
    count = lambda tree: sum(x.size for x in jax.tree.leaves(tree))
    assert count(params["actor"]) == one_mlp(D, A) and count(params["critic"]) == one_mlp(D, 1)
    # Applied to all agents at once, each agent's row is the network on its own observation.
    obs, _ = env.reset(jax.random.key(1))
    stacked = multi_agent.stack_agents(env, obs)
    act, judge = jax.jit(actor.apply), jax.jit(critic.apply)
    logits, values = act(params["actor"], stacked), judge(params["critic"], stacked)
    assert logits.shape == (J, A) and values.shape == (J,)
    for j, agent in enumerate(env.agents):
        np.testing.assert_allclose(logits[j], act(params["actor"], obs[agent]), rtol=1e-6, atol=1e-7)
    # The joints share everything but the id: they are told apart, so their values differ.
    assert len(set(np.round(np.asarray(values), 6))) == J


def test_the_indices_observation_is_refused():
    with pytest.raises(ValueError, match="continuous observation"):
        ippo.make_train(make_multi_agent("paper_planar"), ppo.PPOConfig())


TINY = ppo.PPOConfig(num_envs=4, num_steps=8, total_steps=4 * 8 * 3, num_minibatches=2, update_epochs=2, hidden=16)


@pytest.mark.slow
def test_a_tiny_run(env):
    train = jax.jit(jax.vmap(ippo.make_train(env, TINY)))
    out = jax.tree.map(np.asarray, train(jnp.stack([jax.random.key(s) for s in (0, 1, 0)])))
    U, S, N = TINY.num_updates, TINY.num_steps, TINY.num_envs
    assert out["done"].shape == (3, U, S, N) and out["loss"].shape == (3, U)
    assert np.isfinite(out["loss"]).all() and np.isfinite(out["value_loss"]).all()
    assert (out["entropy"] > 0).all() and (out["entropy"] <= np.log(env.action_space("joint_0").n) + 1e-5).all()
    length, done = out["length"], out["done"]
    np.testing.assert_array_equal(length > 0, done)
    assert length.max() <= 10 and done.sum() > 10 and not (out["success"] & ~done).any()
    for k in out:  # the same seed twice gives the same run
        np.testing.assert_array_equal(out[k][0], out[k][2])
    assert not np.array_equal(out["loss"][0], out["loss"][1])
    runs = ippo.episodes(out, TINY)
    assert all(len(r[0]) == done[i].sum() and np.all(np.diff(r[2]) >= 0) for i, r in enumerate(runs))


@pytest.mark.slow
def test_ippo_learns_to_reach_a_wide_goal():
    """With a 4-unit tolerance and 40 steps, the success rate of the last
    quarter of each seed's episodes beats the first quarter's."""
    env = make_multi_agent("paper_planar", observation={"kind": "continuous"}, env={"max_steps": 40, "tolerance": 4.0})
    cfg = ppo.PPOConfig(total_steps=30_000, lr=1e-3, ent_coef=0.01, gamma=0.95, reward_scale=0.02, symlog=True)
    out = jax.jit(jax.vmap(ippo.make_train(env, cfg)))(jnp.stack([jax.random.key(s) for s in range(2)]))
    for success, _, _ in ippo.episodes(jax.tree.map(np.asarray, out), cfg):
        q = len(success) // 4
        assert success[-q:].mean() > success[:q].mean() + 0.2, (success[:q].mean(), success[-q:].mean())
