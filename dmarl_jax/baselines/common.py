"""PPO's update, shared by the single-agent and the multi-agent baselines:
the optimizer (global-norm clipping, Adam, a linearly annealed learning
rate), the clipped surrogate with its clipped value loss, and the epochs of
shuffled minibatch steps over one rollout."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

try:
    import optax
except ImportError as err:  # pragma: no cover - exercised without the extra only
    raise ImportError("the PPO baseline needs flax and optax: pip install 'dmarl_jax[baselines]'") from err


def optimizer(config, h):
    """Global-norm clipping at ``h.max_grad_norm``, Adam (eps 1e-5), and the
    learning rate ``h.lr``, annealed linearly to 0 over the run's updates
    where ``config.anneal_lr``.

    Args:
      config: a :class:`~dmarl_jax.baselines.ppo.PPOConfig`.
      h: its traced :class:`~dmarl_jax.baselines.ppo.Hyper`.
    """
    per_update = config.num_minibatches * config.update_epochs

    def lr_at(count):
        frac = 1.0 - (count // per_update) / config.num_updates
        return h.lr * frac if config.anneal_lr else h.lr

    return optax.chain(
        optax.clip_by_global_norm(h.max_grad_norm),
        optax.scale_by_adam(eps=1e-5),
        optax.scale_by_schedule(lambda count: -lr_at(count)),
    )


def clipped_loss(new_log_prob, old_log_prob, adv, value, old_value, target, ent, h):
    """PPO's loss, (total, (value loss, entropy)): the clipped surrogate
    with the advantages normalized over the minibatch, the value loss
    clipped around the rollout's values, and the entropy bonus (every term a
    mean over all its entries)."""
    ratio = jnp.exp(new_log_prob - old_log_prob)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    surrogate = jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - h.clip_eps, 1 + h.clip_eps) * adv)
    clipped = old_value + jnp.clip(value - old_value, -h.clip_eps, h.clip_eps)
    v_loss = 0.5 * jnp.maximum(jnp.square(value - target), jnp.square(clipped - target)).mean()
    ent = ent.mean()
    total = -surrogate.mean() + h.vf_coef * v_loss - h.ent_coef * ent
    return total, (v_loss, ent)


def update_epochs(loss_fn: Callable, tx, params, opt_state, key, data, config, h):
    """``config.update_epochs`` passes over a rollout, each a fresh shuffle
    of its ``num_envs x num_steps`` samples into ``num_minibatches``
    minibatches, one optimizer step each.

    Args:
      loss_fn: ``(params, *minibatch, h) -> (loss, (value loss, entropy))``.
      tx: the optimizer (:func:`optimizer`).
      data: a pytree of [num_steps, num_envs, ...] arrays (the rollout, its
        advantages and targets); ``loss_fn`` gets its minibatches.

    Returns:
      ``(params, opt_state, key)`` and the loss, value loss and entropy of
      every step, [update_epochs, num_minibatches].
    """
    batch = config.num_envs * config.num_steps
    minibatch = batch // config.num_minibatches

    def epoch(c, _):
        params, opt_state, key = c
        key, k_perm = jax.random.split(key)
        perm = jax.random.permutation(k_perm, batch)
        flat = jax.tree.map(lambda x: x.reshape(batch, *x.shape[2:])[perm], data)
        mbs = jax.tree.map(lambda x: x.reshape(config.num_minibatches, minibatch, *x.shape[1:]), flat)

        def minibatch_step(c, mb):
            params, opt_state = c
            (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, *mb, h)
            updates, opt_state = tx.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), (loss, *aux)

        (params, opt_state), stats = jax.lax.scan(minibatch_step, (params, opt_state), mbs)
        return (params, opt_state, key), stats

    return jax.lax.scan(epoch, (params, opt_state, key), None, config.update_epochs)
