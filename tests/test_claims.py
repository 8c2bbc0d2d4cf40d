"""The options of bench/claims.py: the further learners against
hand-computed updates, the centralized encodings, the table-size guard,
progress shaping, and every option on a tiny config."""

import itertools
import tracemalloc

import numpy as np
import pytest
import jax
import jax.numpy as jnp

from dmarl_jax import agents, centralized, config as C, rewards
from dmarl_jax.train import make_train, make_train_batch


def tiny(**over):
    raw = {"experiment": {"episodes": 3, "restarts": 2},
           "robot": {"name": "planar_3link"},
           "env": {"max_steps": 20, "tolerance": 3.0},
           "observation": {"joint_bins": 2, "angle": "absolute"},
           "actions": {"step": 0.15},
           "agent": {"epsilon": 0.2}}
    for dotted, v in over.items():
        section, key = dotted.split(".")
        raw.setdefault(section, {})[key] = v
    return C.validate(raw)


# -- learners ----------------------------------------------------------------

def test_hysteretic_q_step_hand_computed():
    # alpha for delta >= 0, alpha_neg otherwise: 0.3 * 2 = 0.6; 0.01 * -2 = -0.02.
    np.testing.assert_allclose(float(agents.learning_step("hysteretic_q", 2.0, 0.3, 0.01)), 0.6, rtol=1e-6)
    np.testing.assert_allclose(float(agents.learning_step("hysteretic_q", -2.0, 0.3, 0.01)), -0.02, rtol=1e-6)
    assert "hysteretic_q" in agents.MAX_TARGET_LEARNERS and "hysteretic" not in agents.MAX_TARGET_LEARNERS


def test_lenient_step_hand_computed():
    # l = 1 - exp(-k T) = 1 - exp(-2 * 0.5) = 0.63212.
    np.testing.assert_allclose(float(agents.leniency(jnp.float32(0.5), jnp.float32(2.0))),
                               1 - np.exp(-1.0), rtol=1e-6)
    step = lambda delta, u: float(agents.lenient_step(jnp.float32(delta), jnp.float32(0.3),
                                                      jnp.float32(0.5), jnp.float32(2.0), jnp.float32(u)))
    assert step(2.0, 0.0) == pytest.approx(0.6)  # positive: always applied
    assert step(-2.0, 0.62) == 0.0  # u < l: forgiven
    assert step(-2.0, 0.64) == pytest.approx(-0.6)  # u >= l: applied
    # A cold entry (T = 0) is never forgiven: an ordinary Q-learner.
    assert float(agents.lenient_step(-1.0, 0.5, 0.0, 2.0, 0.0)) == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="lenient_step"):
        agents.learning_step("lenient", 1.0, 0.1, 0.1)


def _one_terminal_step(**over):
    """One episode whose first step reaches the goal (tolerance > reach)."""
    cfg = tiny(**{"experiment.episodes": 1, "env.tolerance": 100.0, "agent.q_init": 5.0,
                  "agent.alpha": 0.5, "agent.gamma": 0.9, **over})
    spec, p = C.train_spec(cfg, return_q=True), C.params(cfg)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [1] and out.success.tolist() == [True]
    return out, p


@pytest.mark.parametrize("learner", ["hysteretic", "hysteretic_q"])
def test_hysteretic_in_the_loop_uses_alpha_neg_for_negative_errors(learner):
    # Goal reward <= beta = 1 < q_init = 5: the one TD error is negative.
    out, p = _one_terminal_step(**{"agent.learner": learner, "agent.alpha_neg": 0.1})
    q = np.asarray(out.q_tables)
    r = float(out.returns[0])
    np.testing.assert_allclose(q[q != 5.0], 5.0 + 0.1 * (r - 5.0), rtol=1e-6)
    assert (q != 5.0).sum() == 3


def test_lenient_in_the_loop_forgives_hot_and_applies_cold_entries():
    # k T = 100: leniency 1 in float32, the negative error is forgiven.
    out, _ = _one_terminal_step(**{"agent.learner": "lenient", "agent.lenient_t0": 50.0})
    assert (np.asarray(out.q_tables) == 5.0).all()
    # T = 0: leniency 0, the update is Q-learning's alpha * (r - Q).
    out, _ = _one_terminal_step(**{"agent.learner": "lenient", "agent.lenient_t0": 0.0})
    q = np.asarray(out.q_tables)
    np.testing.assert_allclose(q[q != 5.0], 5.0 + 0.5 * (float(out.returns[0]) - 5.0), rtol=1e-6)


def test_lenient_keeps_the_other_learners_draws():
    base = C.train_spec(tiny())
    assert base.words_per_step == 3 and base.select_words == 3
    spec = C.train_spec(tiny(**{"agent.learner": "lenient"}))
    assert spec.select_words == 3 and spec.words_per_step == 6
    central = C.train_spec(tiny(**{"agent.learner": "lenient", "agent.architecture": "centralized"}))
    assert central.select_words == 4 and central.words_per_step == 5


# -- shaping -----------------------------------------------------------------

def test_shaping_hand_computed():
    p = rewards.RewardParams(*[jnp.float32(0.0)] * 10, shaping_beta=jnp.float32(2.0),
                             shaping_n=jnp.float32(1.0), shaping_gamma=jnp.float32(0.9))
    # F = 0.9 * (-2 * 3) - (-2 * 4) = 2.6; at a reached goal Phi(d') = 0: F = 8.
    np.testing.assert_allclose(float(rewards.shaping(4.0, 3.0, False, p)), 2.6, rtol=1e-6)
    np.testing.assert_allclose(float(rewards.shaping(4.0, 0.5, True, p)), 8.0, rtol=1e-6)


def test_shaping_in_the_loop_adds_the_potential_difference():
    over = {"reward.shaping": True, "reward.shaping_beta": 0.5, "reward.shaping_n": 1.0}
    out, p = _one_terminal_step(**over)
    d0, d1 = float(out.start_distance[0]), float(out.final_distance[0])
    want = float(rewards.goal_reward(jnp.float32(d1), p.env.reward)) + 0.5 * d0  # + 0.9 * 0 - (-0.5 d0)
    np.testing.assert_allclose(float(out.returns[0]), want, rtol=1e-5)
    # The default shaping_gamma is the agent's gamma (Ng et al.'s invariance).
    assert float(p.env.reward.shaping_gamma) == pytest.approx(0.9)


# -- centralized -------------------------------------------------------------

@pytest.mark.parametrize("J,nb,A", [(1, 0, 5), (3, 0, 5), (3, 2, 3), (4, 3, 2)])
def test_centralized_encodings_round_trip(J, nb, A):
    nbe = max(nb, 1)
    obs = np.asarray([[g * nbe + b for b in bins] for g in range(27)
                      for bins in itertools.product(range(nbe), repeat=J)], np.int32)
    s = jax.vmap(lambda o: centralized.encode_state(o, nb))(jnp.asarray(obs))[:, 0]
    # A bijection onto [0, 27 nb**J), and decode inverts it.
    assert sorted(np.asarray(s).tolist()) == list(range(centralized.n_states(J, nb)))
    back = jax.vmap(lambda x: centralized.decode_state(x[None], J, nb))(s)
    np.testing.assert_array_equal(np.asarray(back), obs)
    acts = np.asarray(list(itertools.product(range(A), repeat=J)), np.int32)
    a = jax.vmap(lambda x: centralized.encode_action(x, A))(jnp.asarray(acts))
    assert sorted(np.asarray(a)[:, 0].tolist()) == list(range(A ** J))
    np.testing.assert_array_equal(np.asarray(jax.vmap(lambda x: centralized.decode_action(x, J, A))(a)), acts)


def test_centralized_epsilon_greedy_explores_every_joint_action_and_breaks_ties():
    J, A = 3, 5
    words = jax.random.bits(jax.random.key(0), (4000, J + 1), jnp.uint32)
    fresh = jnp.zeros((A ** J,))
    picks = jax.vmap(lambda w: centralized.epsilon_greedy(fresh, 0.0, w, J, A))(words)
    assert len(set(np.asarray(picks).tolist())) > 0.95 * A ** J  # all tied: uniform among 125
    q = fresh.at[37].set(1.0)
    greedy = jax.vmap(lambda w: centralized.epsilon_greedy(q, 0.0, w, J, A))(words)
    assert (np.asarray(greedy) == 37).all()
    explore = jax.vmap(lambda w: centralized.epsilon_greedy(q, 1.0, w, J, A))(words)
    digits = (np.asarray(words[:, :J]) & 0xFFFF).astype(np.int64) * A >> 16
    np.testing.assert_array_equal(np.asarray(explore), digits @ (A ** np.arange(J)))


def test_centralized_table_shape_and_one_update():
    cfg_over = {"agent.architecture": "centralized"}
    out, p = _one_terminal_step(**cfg_over)
    q = np.asarray(out.q_tables)
    assert q.shape == (1, 27 * 2 ** 3, 5 ** 3)
    changed = q != 5.0
    assert changed.sum() == 1  # one agent, one (state, joint action)
    np.testing.assert_allclose(q[changed], 5.0 + 0.5 * (float(out.returns[0]) - 5.0), rtol=1e-6)
    assert C.table_entries(tiny(**cfg_over)) == 27 * 8 * 125
    assert C.table_entries(tiny()) == 3 * 54 * 5


def test_too_large_centralized_table_is_refused_before_any_allocation():
    over = {"robot.name": "planar_chain", "robot.n_links": 12, "agent.architecture": "centralized",
            "observation.joint_bins": 0}
    tracemalloc.start()
    try:
        with pytest.raises(C.ConfigError) as err:
            tiny(**over)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(err.value)
    assert "agent.architecture" in msg and "244,140,625 joint actions" in msg
    assert f"{27 * 5 ** 12 * 4:.4g} bytes" in msg and "GiB per run" in msg
    assert peak < 16 * 2**20  # nothing near the table's 26 GB was allocated
    # The same chain per joint is small and accepted.
    assert C.table_entries(tiny(**{**over, "agent.architecture": "per_joint"})) == 12 * 27 * 5


# -- every option on a tiny config -------------------------------------------

OPTIONS = [
    {"agent.learner": "q_learning"},
    {"agent.learner": "hysteretic"},
    {"agent.learner": "hysteretic_q"},
    {"agent.learner": "lenient"},
    {"reward.shaping": True},
    {"reward.kind": "discrete"},
    {"reward.kind": "discrete", "reward.shaping": True},
    {"agent.architecture": "centralized"},
    {"agent.architecture": "centralized", "agent.learner": "lenient", "reward.shaping": True},
    {"robot.name": "scara", "agent.architecture": "centralized", "observation.joint_bins": 0,
     "reward.kind": "authors"},
]


@pytest.mark.parametrize("over", OPTIONS, ids=lambda o: ",".join(f"{k.split('.')[1]}={v}" for k, v in o.items()))
def test_option_runs_and_a_batch_of_runs_equals_each_run_alone(over):
    cfg = tiny(**over)
    spec, p = C.train_spec(cfg, return_q=True), C.params(cfg)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(3), i))(jnp.arange(3))
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,) + x.shape), p)
    batch = jax.jit(make_train_batch(spec))(keys, pb)
    assert batch.q_tables.shape == (3,) + spec.table_shape
    assert np.isfinite(np.asarray(batch.q_tables)).all() and np.isfinite(np.asarray(batch.returns)).all()
    alone = jax.jit(make_train(spec))(keys[1], p)
    for x, y in zip(jax.tree.leaves(alone), jax.tree.leaves(jax.tree.map(lambda x: x[1], batch))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_lenient_and_shaping_survive_the_lane_refill():
    cfg = tiny(**{"agent.learner": "lenient", "reward.shaping": True})
    spec, p = C.train_spec(cfg, return_q=True), C.params(cfg)
    N = 5
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(5), i))(jnp.arange(N))
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (N,) + x.shape), p)
    ref = jax.jit(make_train_batch(spec))(keys, pb)
    got = jax.jit(make_train_batch(spec, lanes=2))(keys, pb)
    for x, y in zip(jax.tree.leaves(ref), jax.tree.leaves(got)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
