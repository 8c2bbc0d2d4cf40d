"""Tabular agents: TD errors for one transition of one agent, and
epsilon-greedy action selection with random tie-breaking."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

LEARNERS = ("sarsa", "q_learning", "hysteretic", "hysteretic_q", "lenient")
#: Learners whose TD target bootstraps on max_a Q(s', a) (the others on the
#: SARSA target Q(s', a') of the action actually selected next).
MAX_TARGET_LEARNERS = ("q_learning", "hysteretic_q", "lenient")


class AgentParams(NamedTuple):
    """Traced learning parameters, float32 scalars.

    alpha_neg is the learning rate for negative TD errors of the
    ``hysteretic`` and ``hysteretic_q`` learners (Matignon et al., 2007);
    lenient_k, lenient_decay and lenient_t0 are the ``lenient`` learner's
    (:func:`lenient_step`); other learners ignore them.
    """

    alpha: jnp.ndarray
    alpha_decay: jnp.ndarray
    alpha_min: jnp.ndarray
    alpha_neg: jnp.ndarray
    gamma: jnp.ndarray
    epsilon: jnp.ndarray
    epsilon_decay: jnp.ndarray
    epsilon_min: jnp.ndarray
    q_init: jnp.ndarray
    lenient_k: jnp.ndarray
    lenient_decay: jnp.ndarray
    lenient_t0: jnp.ndarray


def sarsa_td_error(q_tm1, a_tm1, r_t, discount_t, q_t, a_t):
    r"""SARSA TD error of one transition (paper Fig. 2 and 4).

    .. math:: \delta = r_t + \gamma_t Q(s_t, a_t) - Q(s_{t-1}, a_{t-1})

    Args:
      q_tm1: [A] Q values at s_{t-1}.
      a_tm1: action taken at s_{t-1}.
      r_t: reward.
      discount_t: gamma, or 0 where s_t is terminal (never at truncation).
      q_t: [A] Q values at s_t.
      a_t: action selected at s_t.
    """
    return r_t + discount_t * q_t[a_t] - q_tm1[a_tm1]


def q_learning_td_error(q_tm1, a_tm1, r_t, discount_t, q_t):
    r"""Q-learning TD error, eq. (1): :math:`r + \gamma \max_a Q(s_t, a) - Q(s_{t-1}, a_{t-1})`."""
    return r_t + discount_t * jnp.max(q_t) - q_tm1[a_tm1]


def learning_step(learner: str, delta, alpha, alpha_neg):
    """The increment added to Q(s, a) for TD error ``delta``.

    ``sarsa`` and ``q_learning``: alpha * delta. ``hysteretic`` (SARSA
    target) and ``hysteretic_q`` (Q-learning target, as Matignon et al.
    2007): alpha for delta >= 0, alpha_neg (smaller) for delta < 0: an agent
    is slow to unlearn what a teammate's exploration made look bad.
    ``lenient`` needs its temperature: see :func:`lenient_step`.
    """
    if learner in ("hysteretic", "hysteretic_q"):
        return jnp.where(delta >= 0, alpha, alpha_neg) * delta
    if learner in ("sarsa", "q_learning"):
        return alpha * delta
    if learner == "lenient":
        raise ValueError("learner 'lenient' needs a temperature and a uniform: use lenient_step")
    raise ValueError(f"learner must be one of {LEARNERS}, got {learner!r}")


_LOG2_E = 1.4426950408889634


def leniency(temperature, k):
    r"""Leniency :math:`l = 1 - e^{-k T(s, a)}` of a (state, action).

    Computed with exp2 (XLA's CPU exp may round differently in vectorised
    and scalar code, which would make a run depend on its batch size).
    """
    return 1.0 - jnp.exp2(-k * temperature * jnp.float32(_LOG2_E))


def lenient_step(delta, alpha, temperature, k, u):
    r"""Increment of a lenient learner (after Wei and Luke, JMLR 2016).

    A positive TD error is always applied; a negative one only with
    probability :math:`1 - l`, :math:`l = 1 - e^{-k T(s,a)}`: while
    (s, a) is young (hot), a low return is blamed on the teammates'
    exploration and forgiven; as T decays with visits the agent becomes an
    ordinary Q-learner. Simplified from Wei and Luke's LMRL2: one
    temperature per (agent, state, action), decayed geometrically on each
    update of that entry (by the caller), no temperature diffusion to the
    previous state and no leniency-dependent action selection.

    Args:
      delta: TD error (``lenient`` uses the Q-learning target).
      alpha: learning rate.
      temperature: T(s, a) before this visit.
      k: leniency moderation factor.
      u: a uniform in [0, 1).

    Returns:
      the increment: alpha * delta, or 0 for a forgiven negative error.
    """
    apply = (delta >= 0) | (u >= leniency(temperature, k))
    return jnp.where(apply, alpha * delta, 0.0)


_UNROLL_MAX_ACTIONS = 32


def epsilon_greedy(q: jnp.ndarray, epsilon, word: jnp.ndarray) -> jnp.ndarray:
    """Epsilon-greedy choice from one uint32 random word.

    The high 16 bits decide exploration (u = hi / 65536 < epsilon); the low
    16 bits pick uniformly, by multiply-shift, either a random action or one
    of the tied greedy actions, so a fresh table (all ties) explores.

    Args:
      q: [A] action values.
      epsilon: probability of a uniformly random action.
      word: uint32 scalar.

    Returns:
      int32 action index.
    """
    n_actions = q.shape[-1]
    hi = (word >> 16).astype(jnp.float32) * jnp.float32(1.0 / 65536.0)
    lo = (word & jnp.uint32(0xFFFF)).astype(jnp.int32)
    explore = hi < epsilon
    random_action = (lo * n_actions) >> 16
    if n_actions <= _UNROLL_MAX_ACTIONS:
        greedy = _kth_tied_max_unrolled(q, lo)
    else:
        ties = q == jnp.max(q)
        greedy = kth_true(ties, (lo * jnp.sum(ties.astype(jnp.int32))) >> 16)
    return jnp.where(explore, random_action, greedy).astype(jnp.int32)


def row_max(q: jnp.ndarray) -> jnp.ndarray:
    """max over the last axis (actions) of q [..., A]: a chain of maxima for
    a short row (XLA's CPU reductions over a short minor axis are slow), a
    reduction otherwise; the same value either way, NaN included."""
    if q.shape[-1] <= _UNROLL_MAX_ACTIONS:
        return _max_columns([q[..., a] for a in range(q.shape[-1])])
    return jnp.max(q, axis=-1)


def action_value(q: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
    """q[..., action] for rows q [..., A] and int actions [...]: a select
    chain over the actions for a short row, a gather otherwise. The training
    loop reads the TD target from the row it selected from with this, rather
    than gathering from the table again with indices that depend on the
    selection (which XLA fuses with a copy of the whole selection chain)."""
    if q.shape[-1] <= _UNROLL_MAX_ACTIONS:
        out = q[..., 0]
        for a in range(1, q.shape[-1]):
            out = jnp.where(action == a, q[..., a], out)
        return out
    return jnp.take_along_axis(q, action[..., None], axis=-1)[..., 0]


def _max_columns(cols):
    m = cols[0]
    for c in cols[1:]:
        m = jnp.maximum(m, c)
    return m


def kth_true(mask: jnp.ndarray, k) -> jnp.ndarray:
    """int32 index of the k-th (0-based) True entry of a 1-D mask (0 if
    there is none): the tie-break among maximal Q values."""
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1
    return jnp.argmax(mask & (rank == k)).astype(jnp.int32)


def _kth_tied_max_unrolled(q, lo):
    """Index of the k-th maximal entry of q, k = (lo * n_ties) >> 16.

    Written as a chain of elementwise ops over the (few) actions: XLA's CPU
    reductions, cumsum and argmax over a short minor axis cost several times
    more than the whole rest of a training step (bench/throughput.py).
    A NaN row has no maximal entry and gives action 0.
    """
    cols = [q[..., a] for a in range(q.shape[-1])]
    m = _max_columns(cols)
    ties = [c == m for c in cols]
    n_ties = ties[0].astype(jnp.int32)
    for t in ties[1:]:
        n_ties = n_ties + t.astype(jnp.int32)
    k = (lo * n_ties) >> 16
    greedy = jnp.zeros(jnp.shape(k), jnp.int32)
    seen = jnp.zeros(jnp.shape(k), jnp.int32)
    for a, t in enumerate(ties):
        greedy = jnp.where(t & (seen == k), jnp.int32(a), greedy)
        seen = seen + t.astype(jnp.int32)
    return greedy
