"""Reading a row of action values: epsilon-greedy selection from one random
word (ties at random or to the first action), and the row maximum and the
value at an action that TD targets use.

Rows are short (five actions per joint in the paper), and on a CPU XLA's
reductions, ``cumsum`` and ``argmax`` over a short minor axis cost several
times more than the rest of a training step; so short rows are read with
chains of elementwise operations over the actions, long rows (a
centralized table's joint actions) with the generic reductions. Both give
the same values, ties, infinities and NaN included.
"""

from __future__ import annotations

import jax.numpy as jnp

from dmarl_jax.agents.base import TIE_BREAKS

_UNROLL_MAX_ACTIONS = 32


def _max_columns(cols):
    m = cols[0]
    for c in cols[1:]:
        m = jnp.maximum(m, c)
    return m


def row_max(q: jnp.ndarray) -> jnp.ndarray:
    """max over the last axis (actions) of q [..., A]."""
    if q.shape[-1] <= _UNROLL_MAX_ACTIONS:
        return _max_columns([q[..., a] for a in range(q.shape[-1])])
    return jnp.max(q, axis=-1)


def action_value(q: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
    """q[..., action] for rows q [..., A] and int actions [...].

    The training loop reads the SARSA target from the row it selected from
    with this, rather than gathering from the table again with indices that
    depend on the selection (which XLA fuses with a copy of the whole
    selection chain).
    """
    if q.shape[-1] <= _UNROLL_MAX_ACTIONS:
        out = q[..., 0]
        for a in range(1, q.shape[-1]):
            out = jnp.where(action == a, q[..., a], out)
        return out
    return jnp.take_along_axis(q, action[..., None], axis=-1)[..., 0]


def kth_true(mask: jnp.ndarray, k) -> jnp.ndarray:
    """int32 index of the k-th (0-based) True entry of a 1-D mask (0 if
    there is none): the tie-break among maximal Q values."""
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1
    return jnp.argmax(mask & (rank == k)).astype(jnp.int32)


def _kth_tied_max_unrolled(q, lo):
    """Index of the k-th maximal entry of q [A], k = (lo * n_ties) >> 16
    (k = 0, the first maximal entry, for ``lo = 0``). A NaN row has no
    maximal entry and gives action 0."""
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


def _first_max_unrolled(q):
    """Index of the first maximal entry of q [A] (0 for a NaN row)."""
    cols = [q[..., a] for a in range(q.shape[-1])]
    m = _max_columns(cols)
    greedy = jnp.zeros(jnp.shape(m), jnp.int32)
    for a in range(len(cols) - 1, -1, -1):
        greedy = jnp.where(cols[a] == m, jnp.int32(a), greedy)
    return greedy


def greedy(q: jnp.ndarray, lo, tie_break: str = "random") -> jnp.ndarray:
    """The greedy action of a row q [A]: among the maximal entries, the one
    that ``lo`` (16 random bits, int32) picks uniformly, or the first one
    (``tie_break="first"``, ``lo`` unused). A fresh table ties everywhere,
    so a random tie-break explores while a first one always moves by
    action 0."""
    if tie_break not in TIE_BREAKS:
        raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")
    n_actions = q.shape[-1]
    if n_actions <= _UNROLL_MAX_ACTIONS:
        return _first_max_unrolled(q) if tie_break == "first" else _kth_tied_max_unrolled(q, lo)
    ties = q == jnp.max(q)
    if tie_break == "first":
        return kth_true(ties, 0)
    return kth_true(ties, (lo * jnp.sum(ties.astype(jnp.int32))) >> 16)


def epsilon_greedy(q: jnp.ndarray, epsilon, word: jnp.ndarray, tie_break: str = "random") -> jnp.ndarray:
    """Epsilon-greedy choice from one uint32 random word.

    The high 16 bits decide exploration (u = hi / 65536 < epsilon); the low
    16 bits pick uniformly, by multiply-shift, either a random action or
    (random tie-break) one of the tied greedy actions.

    Args:
      q: [A] action values.
      epsilon: probability of a uniformly random action (0: greedy).
      word: uint32 scalar.
      tie_break: one of :data:`dmarl_jax.agents.base.TIE_BREAKS` (static).

    Returns:
      int32 action index.
    """
    n_actions = q.shape[-1]
    hi = (word >> 16).astype(jnp.float32) * jnp.float32(1.0 / 65536.0)
    lo = (word & jnp.uint32(0xFFFF)).astype(jnp.int32)
    explore = hi < epsilon
    random_action = (lo * n_actions) >> 16
    return jnp.where(explore, random_action, greedy(q, lo, tie_break)).astype(jnp.int32)


def greedy_probabilities(q: jnp.ndarray, epsilon, tie_break: str = "random") -> jnp.ndarray:
    r"""[A] probabilities with which :func:`epsilon_greedy` picks each action
    of a row q [A]:

    .. math:: \pi(a) = \epsilon / A + (1 - \epsilon)\, g(a)

    with g uniform over the maximal entries (random tie-break) or all on
    the first of them. A NaN row puts the greedy mass on action 0, as the
    selection does.
    """
    n_actions = q.shape[-1]
    if tie_break == "first":
        g = (jnp.arange(n_actions) == greedy(q, 0, "first")).astype(jnp.float32)
    else:
        ties = (q == row_max(q)).astype(jnp.float32)
        n = jnp.sum(ties)
        g = jnp.where(n > 0, ties / jnp.maximum(n, 1.0), (jnp.arange(n_actions) == 0).astype(jnp.float32))
    return epsilon / n_actions + (1.0 - epsilon) * g
