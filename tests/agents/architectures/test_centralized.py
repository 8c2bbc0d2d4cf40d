"""The centralized architecture: one agent over the product state (the
goal index once, every joint's bin) and the joint action."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import build, tiny

from dmarl_jax.agents import architectures
from dmarl_jax.agents.architectures import centralized

ARCH = architectures.get("centralized")


@pytest.mark.parametrize("J,nb,A", [(1, 0, 5), (3, 0, 5), (3, 2, 3), (4, 3, 2)])
def test_centralized_encodings(J, nb, A):
    nbe = max(nb, 1)
    obs = np.asarray(
        [[g * nbe + b for b in bins] for g in range(27) for bins in itertools.product(range(nbe), repeat=J)], np.int32
    )
    s = jax.vmap(lambda o: centralized.encode_state(o, nb))(jnp.asarray(obs))[:, 0]
    # A bijection onto [0, 27 nb**J).
    assert sorted(np.asarray(s).tolist()) == list(range(centralized.n_states(J, nb)))
    # Hand-computed: state digits are the goal index, then joint j's bin times nb^j.
    pj = np.asarray([5 * nbe + (j % nbe) for j in range(J)], np.int32)
    want = 5 * nbe**J + sum((j % nbe) * nbe**j for j in range(J))
    assert int(centralized.encode_state(jnp.asarray(pj), nb)[0]) == want
    # Every joint action decodes to its base-A digits, each joint action once.
    acts = np.asarray(list(itertools.product(range(A), repeat=J)), np.int32)
    codes = (acts * A ** np.arange(J)).sum(axis=1)
    assert sorted(codes.tolist()) == list(range(A**J))
    back = jax.vmap(lambda c: centralized.decode_action(c[None], J, A))(jnp.asarray(codes))
    np.testing.assert_array_equal(np.asarray(back), acts)


def test_centralized_epsilon_greedy_explores_every_joint_action_and_breaks_ties():
    J, A = 3, 5
    words = jax.random.bits(jax.random.key(0), (4000, J + 1), jnp.uint32)
    fresh = jnp.zeros((A**J,))
    picks = jax.vmap(lambda w: centralized.epsilon_greedy(fresh, 0.0, w, J, A))(words)
    assert len(set(np.asarray(picks).tolist())) > 0.95 * A**J  # all tied: uniform among 125
    q = fresh.at[37].set(1.0)
    greedy = jax.vmap(lambda w: centralized.epsilon_greedy(q, 0.0, w, J, A))(words)
    assert (np.asarray(greedy) == 37).all()
    explore = jax.vmap(lambda w: centralized.epsilon_greedy(q, 1.0, w, J, A))(words)
    digits = (np.asarray(words[:, :J]) & 0xFFFF).astype(np.int64) * A >> 16
    np.testing.assert_array_equal(np.asarray(explore), digits @ (A ** np.arange(J)))


def test_first_tie_break_and_the_architecture_value():
    J, Aj = 3, 5
    words = jax.random.bits(jax.random.key(1), (200, J + 1), jnp.uint32)
    fresh = jnp.zeros((Aj**J,))
    picks = jax.vmap(lambda w: centralized.epsilon_greedy(fresh, 0.0, w, J, Aj, "first"))(words)
    assert (np.asarray(picks) == 0).all()  # a fresh table: joint action 0 = every joint's action 0
    spec, _ = build(tiny({"agent.architecture": "centralized", "observation.joint_bins": 2}))
    assert ARCH.table_shape(spec.env) == (1, 27 * 2**3, 5**3) and ARCH.select_words(spec.env) == 4
    obs = jnp.asarray([2 * 5 + 1, 2 * 5 + 0, 2 * 5 + 1])  # goal index 5, bins (1, 0, 1)
    assert ARCH.states(obs, spec.env).tolist() == [5 * 8 + 1 + 0 * 2 + 1 * 4]
    assert ARCH.env_actions(jnp.asarray([1 + 2 * 5 + 4 * 25]), spec.env).tolist() == [1, 2, 4]
    rows = jnp.zeros((1, 125)).at[0, 37].set(1.0)
    assert ARCH.select(rows, 0.0, words[0], spec.env).tolist() == [37]
