"""The PPO baseline's network: a factored categorical actor (one head per
joint) and a separate critic, tanh MLPs with orthogonal weights as in
PureJaxRL, and the policy's log-probability and entropy summed over the
heads."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

try:
    import flax.linen as nn
except ImportError as err:  # pragma: no cover - exercised without the extra only
    raise ImportError("the PPO baseline needs flax and optax: pip install 'dmarl_jax[baselines]'") from err


def orthogonal(scale: float):
    """Flax's orthogonal initializer, with the QR factorization of a batch
    of seeds done one matrix at a time.

    Under ``vmap`` (seeds, candidates) flax's initializer issues one batched
    LAPACK QR; jaxlib's CPU kernel splits a batch over XLA's intra-op thread
    pool and blocks a pool thread until the pieces finish, so two such QRs
    running at once can hold every thread of a small pool (two on a 2-core
    machine) and wait forever. ``sequential_vmap`` turns the batch into a
    loop of single-matrix QRs, which run inline; each matrix is factorized
    by the same LAPACK routine, so the weights are bit for bit flax's
    (tests/baselines/test_ppo.py).
    """
    base = nn.initializers.orthogonal(scale)

    def init(key, shape, dtype=jnp.float32):
        return jax.custom_batching.sequential_vmap(lambda k: base(k, shape, dtype))(key)

    return init


class ActorCritic(nn.Module):
    """A tanh MLP torso to one categorical head per joint ([..., J, A]
    logits), and a separate tanh MLP critic."""

    n_joints: int
    n_actions: int
    hidden: int = 64

    @nn.compact
    def __call__(self, x):
        ortho = orthogonal
        zeros = nn.initializers.zeros
        a = x
        for _ in range(2):
            a = nn.tanh(nn.Dense(self.hidden, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(a))
        logits = nn.Dense(self.n_joints * self.n_actions, kernel_init=ortho(0.01), bias_init=zeros)(a)
        c = x
        for _ in range(2):
            c = nn.tanh(nn.Dense(self.hidden, kernel_init=ortho(math.sqrt(2)), bias_init=zeros)(c))
        value = nn.Dense(1, kernel_init=ortho(1.0), bias_init=zeros)(c)[..., 0]
        return logits.reshape(*x.shape[:-1], self.n_joints, self.n_actions), value


def log_prob(logits, actions):
    """Sum over joints of each head's log-probability: [..., J, A], [..., J] -> [...]."""
    logp = jax.nn.log_softmax(logits, axis=-1)
    return jnp.take_along_axis(logp, actions[..., None], axis=-1)[..., 0].sum(-1)


def entropy(logits):
    """Sum over joints of each head's entropy: [..., J, A] -> [...]."""
    logp = jax.nn.log_softmax(logits, axis=-1)
    return -(jnp.exp(logp) * logp).sum(-1).sum(-1)
