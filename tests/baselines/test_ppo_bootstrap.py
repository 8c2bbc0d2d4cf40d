"""What PPO's rollout hands GAE, checked against the rollout replayed by
hand: each step's value, the learned reward (a truncated step bootstraps
from the critic on ``info["final_observation"]``, the finished episode's
last observation, never on the next episode's first; a reached goal does
not bootstrap), ``done`` at both kinds of episode end, the last value, and
the advantages of GAE computed here in NumPy; and GAE itself on a tiny
trajectory computed by hand."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import tiny

from dmarl_jax.baselines import ppo
from dmarl_jax.core.env import EnvState
from dmarl_jax.interop import make as make_mod

M = 3  # the step limit: many short episodes in one rollout
#: A fixed goal (an annulus of one radius and one angle) near the tool after
#: one step of +0.15 rad on every joint from the home pose, with a tolerance
#: that some of the random first actions meet and others do not.
GOAL_R, GOAL_PHI = 23.2, 0.28


def _env():
    cfg = tiny(
        env={
            "max_steps": M,
            "tolerance": 4.0,
            "goal": "annulus",
            "goal_r_low": GOAL_R,
            "goal_r_high": GOAL_R,
            "goal_phi_low": GOAL_PHI,
            "goal_phi_high": GOAL_PHI,
            "goal_z": 0.0,
        },
        observation={"kind": "continuous", "joint_bins": 0},
    )
    return make_mod.env_of(cfg, "tiny")


#: The known critic: V(o) = o . W, whatever the parameters.
W = np.random.default_rng(0).normal(size=15).astype(np.float32)


def V(obs):
    return np.asarray(obs, np.float32) @ W


class KnownCritic(nn.Module):
    """ActorCritic's interface with a trainable actor and the fixed critic
    V(o) = o . W (plus 0 times a parameter, so that it has a gradient)."""

    n_joints: int
    n_actions: int
    hidden: int = 64

    @nn.compact
    def __call__(self, x):
        logits = nn.Dense(self.n_joints * self.n_actions)(x)
        bias = self.param("bias", nn.initializers.zeros, ())
        value = x @ jnp.asarray(W) + 0.0 * bias
        return logits.reshape(*x.shape[:-1], self.n_joints, self.n_actions), value


CFG = ppo.PPOConfig(
    num_envs=4,
    num_steps=12,
    total_steps=48,
    num_minibatches=1,
    update_epochs=1,
    hidden=8,
    gamma=0.9,
    gae_lambda=0.8,
    reward_scale=0.01,
)


@pytest.fixture(scope="module")
def rollout():
    """One update's rollout of the known critic: what train handed gae
    (traj, last_value) and what gae returned."""
    env, p = _env()
    seen = []
    real_gae = ppo.gae

    def gae(traj, last_value, gamma, lam):
        adv, target = real_gae(traj, last_value, gamma, lam)
        jax.debug.callback(lambda *a: seen.append(jax.tree.map(np.asarray, a)), traj, last_value, adv, target)
        return adv, target

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ppo, "gae", gae)
        mp.setattr(ppo, "ActorCritic", KnownCritic)
        jax.block_until_ready(jax.jit(ppo.make_train(env, p, CFG))(jax.random.key(4)))
        jax.effects_barrier()
    assert len(seen) == 1
    traj, last_value, adv, target = seen[0]
    return traj, last_value, adv, target, _replay(env, p, traj.action)


def _replay(env, p, actions):
    """The rollout stepped by hand from the actions it took: per step and
    env the observation, the raw reward, terminated, truncated, the final
    observation (after the step, before any reset) and the observation the
    next step starts from. Every episode starts at the home pose towards
    the fixed goal."""
    S, N = actions.shape[:2]
    step = jax.jit(lambda st, a: env.step_env(None, st, a, p))
    observe = jax.jit(lambda st: env.evaluate(st, p).obs)
    start = env.start(env.sample_goal(jnp.zeros(env.spec.n_goal_uniforms), p), p)
    rec = {k: [] for k in ("obs", "reward", "terminated", "truncated", "final", "next")}
    for n in range(N):
        st = start
        rows = {k: [] for k in rec}
        for t in range(S):
            rows["obs"].append(np.asarray(observe(st)))
            obs_raw, stepped, r, term, info = step(st, jnp.asarray(actions[t, n]))
            rows["reward"].append(float(r))
            rows["terminated"].append(bool(term))
            rows["truncated"].append(bool(info["truncated"]))
            rows["final"].append(np.asarray(obs_raw))
            st = start if bool(term) or bool(info["truncated"]) else stepped
            rows["next"].append(np.asarray(observe(st)))
        for k in rec:
            rec[k].append(rows[k])
    return {k: np.swapaxes(np.asarray(v), 0, 1) for k, v in rec.items()}  # [S, N, ...]


def test_a_truncated_step_bootstraps_from_the_final_observation_and_a_reached_goal_does_not(rollout):
    traj, last_value, adv, target, rec = rollout
    np.testing.assert_allclose(traj.obs, rec["obs"], atol=1e-5)
    term, trunc = rec["terminated"], rec["truncated"]
    # The rollout holds both kinds of episode end (else this test would not test them).
    assert term.any() and trunc.any() and not (term & trunc).any()
    np.testing.assert_array_equal(traj.done, (term | trunc).astype(np.float32))
    np.testing.assert_array_equal(traj.success, term)
    np.testing.assert_allclose(traj.value, V(rec["obs"]), rtol=1e-5, atol=1e-5)
    v_final, v_reset = V(rec["final"]), V(rec["next"])
    # r' = scale r + gamma V(final observation) where truncated; no bootstrap where terminated.
    want = CFG.reward_scale * rec["reward"] + CFG.gamma * v_final * trunc
    np.testing.assert_allclose(traj.reward, want, rtol=1e-5, atol=1e-5)
    # The next episode's first observation would give another value: the check tells them apart.
    assert np.all(np.abs(v_final - v_reset)[trunc] > 1e-2)
    assert np.all(rec["next"][trunc].std(-1) > 0) and not np.allclose(rec["final"][trunc], rec["next"][trunc])
    np.testing.assert_allclose(last_value, V(rec["next"][-1]), rtol=1e-5, atol=1e-5)
    # GAE over the replayed numbers: the cut at every episode end.
    g, lam, S = CFG.gamma, CFG.gae_lambda, CFG.num_steps
    done = (term | trunc).astype(np.float64)
    want_adv, running, next_v = np.zeros_like(want, np.float64), 0.0, V(rec["next"][-1])
    for t in reversed(range(S)):
        delta = want[t] + g * next_v * (1 - done[t]) - V(rec["obs"][t])
        running = delta + g * lam * (1 - done[t]) * running
        want_adv[t], next_v = running, V(rec["obs"][t])
    np.testing.assert_allclose(adv, want_adv, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(target, want_adv + V(rec["obs"]), rtol=1e-4, atol=1e-5)


def test_the_rollout_counts_each_episodes_length_at_its_end(rollout):
    traj, *_, rec = rollout
    done = rec["terminated"] | rec["truncated"]
    S, N = done.shape
    want = np.zeros((S, N), np.int64)
    for n in range(N):
        run = 0
        for t in range(S):
            run += 1
            if done[t, n]:
                want[t, n], run = run, 0
    np.testing.assert_array_equal(traj.length, want)
    assert want[rec["truncated"]].tolist() == [M] * int(rec["truncated"].sum())


def test_gae_on_a_tiny_trajectory_by_hand():
    """One env, 3 steps, gamma = lambda = 0.5, values 1, last value 2, the
    episode ending at step 1:
    t = 2: delta = 4 + 0.5 * 2 - 1 = 4, A = 4;
    t = 1: done: delta = 2 - 1 = 1, A = 1 (nothing from t = 2);
    t = 0: delta = 1 + 0.5 * 1 - 1 = 0.5, A = 0.5 + 0.25 * 1 = 0.75."""
    col = lambda *x: jnp.asarray(x, jnp.float32)[:, None]
    traj = ppo.Transition(
        obs=None,
        action=None,
        log_prob=None,
        value=col(1.0, 1.0, 1.0),
        reward=col(1.0, 2.0, 4.0),
        done=col(0.0, 1.0, 0.0),
        success=None,
        length=None,
    )
    adv, target = ppo.gae(traj, jnp.asarray([2.0], jnp.float32), 0.5, 0.5)
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [0.75, 1.0, 4.0], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(target)[:, 0], [1.75, 2.0, 5.0], rtol=1e-6)
    # The last step done: its own reward alone, no bootstrap from the last value.
    traj = traj._replace(done=col(0.0, 0.0, 1.0))
    adv, _ = ppo.gae(traj, jnp.asarray([2.0], jnp.float32), 0.5, 0.5)
    # t = 2: 4 - 1 = 3; t = 1: 2 + 0.5 - 1 = 1.5, A = 1.5 + 0.25 * 3 = 2.25; t = 0: 0.5 + 0.25 * 2.25 = 1.0625.
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [1.0625, 2.25, 3.0], rtol=1e-6)


def test_the_replay_starts_where_the_env_resets():
    """The replay's start is the env's own reset (the fixed goal, home pose)."""
    env, p = _env()
    obs, st = env.reset(jax.random.key(9), p)
    goal = np.asarray([GOAL_R * np.cos(GOAL_PHI), GOAL_R * np.sin(GOAL_PHI), 0.0], np.float32)
    np.testing.assert_allclose(np.asarray(st.goal), goal, rtol=1e-6)
    start = EnvState(q=p.robot.home, goal=jnp.asarray(goal), t=jnp.int32(0))
    np.testing.assert_allclose(np.asarray(obs), np.asarray(env.evaluate(start, p).obs), atol=1e-6)
