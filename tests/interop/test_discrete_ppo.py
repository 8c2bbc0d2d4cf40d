"""A PureJaxRL-style PPO with one flat categorical head over the discrete
joint action (``actions={"space": "discrete"}``): the rollout, the GAE and a
clipped update run under one jit on ``dmarl_jax.make``'s env, with the
shapes the Discrete space implies."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmarl_jax

flax_linen = pytest.importorskip("flax.linen")
optax = pytest.importorskip("optax")

N_ENVS, N_STEPS, N_UPDATES, GAMMA, LAMBDA, CLIP = 4, 16, 2, 0.99, 0.95, 0.2


class ActorCritic(flax_linen.Module):
    n: int

    @flax_linen.compact
    def __call__(self, x):
        a = flax_linen.tanh(flax_linen.Dense(32)(flax_linen.tanh(flax_linen.Dense(32)(x))))
        v = flax_linen.tanh(flax_linen.Dense(32)(flax_linen.tanh(flax_linen.Dense(32)(x))))
        return flax_linen.Dense(self.n)(a), flax_linen.Dense(1)(v)[..., 0]


def _make_train(env, params):
    n = env.action_space(params).n
    net, opt = ActorCritic(n), optax.adam(3e-4)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def rollout(carry, _):
        weights, state, obs, key = carry
        key, k_act, k_step = jax.random.split(key, 3)
        logits, value = net.apply(weights, obs)
        action = jax.random.categorical(k_act, logits)
        logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], axis=-1)[:, 0]
        obs2, state, reward, terminated, truncated, _ = step(jax.random.split(k_step, N_ENVS), state, action, params)
        out = (obs, action, logp, value, reward.astype(jnp.float32), terminated, terminated | truncated, logits)
        return (weights, state, obs2, key), out

    def gae(values, rewards, terminated, done, last):
        def back(carry, x):
            adv, nxt = carry
            v, r, term, d = x
            delta = r + GAMMA * nxt * (1.0 - term) - v
            adv = delta + GAMMA * LAMBDA * (1.0 - d) * adv
            return (adv, v), adv

        xs = (values, rewards, terminated.astype(jnp.float32), done.astype(jnp.float32))
        _, adv = jax.lax.scan(back, (jnp.zeros_like(last), last), xs, reverse=True)
        return adv

    def loss(weights, obs, action, logp_old, adv, target):
        logits, value = net.apply(weights, obs)
        logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[..., None], axis=-1)[..., 0]
        ratio = jnp.exp(logp - logp_old)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        actor = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - CLIP, 1 + CLIP) * adv).mean()
        return actor + 0.5 * jnp.square(value - target).mean()

    def update(carry, _):
        weights, opt_state, state, obs, key = carry
        (weights, state, obs, key), traj = jax.lax.scan(rollout, (weights, state, obs, key), None, N_STEPS)
        o, a, logp, v, r, term, done, logits = traj
        adv = gae(v, r, term, done, net.apply(weights, obs)[1])
        value, grads = jax.value_and_grad(loss)(weights, o, a, logp, adv, adv + v)
        updates, opt_state = opt.update(grads, opt_state)
        return (optax.apply_updates(weights, updates), opt_state, state, obs, key), (value, a, logits, o)

    def train(key):
        k_net, k_reset, k_run = jax.random.split(key, 3)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, N_ENVS), params)
        weights = net.init(k_net, obs)
        carry = (weights, opt.init(weights), state, obs, k_run)
        (final, *_), out = jax.lax.scan(update, carry, None, N_UPDATES)
        return weights, final, out

    return train


@pytest.mark.slow
def test_ppo_with_a_flat_categorical_head_runs_on_the_discrete_joint_action():
    env, params = dmarl_jax.make("paper_planar", actions={"space": "discrete"}, observation={"kind": "continuous"})
    n, n_obs = env.action_space(params).n, env.observation_space(params).shape[0]
    assert n == 5**3 and n_obs == 2 * 3 + 9
    start, final, (losses, actions, logits, obs) = jax.jit(_make_train(env, params))(jax.random.key(0))
    assert losses.shape == (N_UPDATES,) and bool(jnp.all(jnp.isfinite(losses)))
    assert actions.shape == (N_UPDATES, N_STEPS, N_ENVS) and actions.dtype == jnp.int32
    assert bool(jnp.all((actions >= 0) & (actions < n)))
    assert logits.shape == (N_UPDATES, N_STEPS, N_ENVS, n) and obs.shape == (N_UPDATES, N_STEPS, N_ENVS, n_obs)
    assert len(np.unique(np.asarray(actions))) > 10  # the head samples across the joint actions
    moved = jax.tree.map(lambda a, b: bool(jnp.any(a != b)), start, final)
    assert any(jax.tree.leaves(moved))
