"""One run's loop: bootstrapping at termination vs truncation (and the
authors' bootstrap at the goal), the learners and shaping inside the loop,
tie-breaks, schedules, traces, start modes, early stop, jit vs no-jit."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from builders import assert_same, build, tiny

from dmarl_jax.core import rewards
from dmarl_jax.train import TrainSpec, make_train


def one_terminal_step(over=None, **kw):
    """One episode whose first step reaches the goal (tolerance > reach),
    Q initialised to 5."""
    cfg = tiny(
        {
            "experiment.episodes": 1,
            "env.tolerance": 100.0,
            "agent.q_init": 5.0,
            "agent.alpha": 0.5,
            "agent.gamma": 0.9,
            **(over or {}),
        }
    )
    spec, p = build(cfg, return_q=True, **kw)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [1] and out.success.tolist() == [True]
    return out, p


def changed(out, q_init=5.0):
    q = np.asarray(out.q_tables)
    return q[q != q_init]


def test_termination_does_not_bootstrap():
    out, p = one_terminal_step()
    r = float(out.returns[0])
    np.testing.assert_allclose(r, float(rewards.goal_reward(out.final_distance[0], p.env.reward)), rtol=1e-6)
    # One entry per agent; Q <- Q + alpha (r - Q): no gamma * Q(s', a') term.
    np.testing.assert_allclose(changed(out), [5.0 + 0.5 * (r - 5.0)] * 3, rtol=1e-6)


def test_bootstrap_terminal_adds_gamma_q_at_the_goal():
    out, _ = one_terminal_step({"agent.bootstrap_terminal": True})
    r = float(out.returns[0])
    # The authors' update: Q <- Q + alpha (r + gamma Q(s', a') - Q), Q(s', a') = 5 untouched.
    np.testing.assert_allclose(changed(out), [5.0 + 0.5 * (r + 0.9 * 5.0 - 5.0)] * 3, rtol=1e-6)


def test_truncation_bootstraps():
    cfg = tiny(
        {
            "experiment.episodes": 1,
            "env.tolerance": 1e-3,
            "env.max_steps": 1,
            "agent.q_init": 5.0,
            "agent.alpha": 0.5,
            "agent.gamma": 0.9,
        }
    )
    spec, p = build(cfg, return_q=True)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [1] and out.success.tolist() == [False]
    r = float(out.returns[0])
    np.testing.assert_allclose(changed(out), [5.0 + 0.5 * (r + 0.9 * 5.0 - 5.0)] * 3, rtol=1e-6)


@pytest.mark.parametrize("learner", ["hysteretic", "hysteretic_q"])
def test_hysteretic_in_the_loop_uses_alpha_neg_for_negative_errors(learner):
    # Goal reward <= beta = 1 < q_init = 5: the one TD error is negative.
    out, _ = one_terminal_step({"agent.learner": learner, "agent.alpha_neg": 0.1})
    np.testing.assert_allclose(changed(out), [5.0 + 0.1 * (float(out.returns[0]) - 5.0)] * 3, rtol=1e-6)


def test_lenient_in_the_loop_forgives_hot_and_applies_cold_entries():
    # k T = 100: leniency 1 in float32, the negative error is forgiven.
    out, _ = one_terminal_step({"agent.learner": "lenient", "agent.lenient_t0": 50.0})
    assert (np.asarray(out.q_tables) == 5.0).all()
    # T = 0: leniency 0, the update is Q-learning's alpha * (r - Q).
    out, _ = one_terminal_step({"agent.learner": "lenient", "agent.lenient_t0": 0.0})
    np.testing.assert_allclose(changed(out), [5.0 + 0.5 * (float(out.returns[0]) - 5.0)] * 3, rtol=1e-6)


def test_the_learners_draws_follow_the_selections():
    base = build(tiny())[0]
    assert base.words_per_step == 3 and base.select_words == 3
    spec = build(tiny({"agent.learner": "lenient"}))[0]
    assert spec.select_words == 3 and spec.words_per_step == 6
    central = build(tiny({"agent.learner": "lenient", "agent.architecture": "centralized"}))[0]
    assert central.select_words == 4 and central.words_per_step == 5


def test_shaping_in_the_loop_adds_the_potential_difference():
    out, p = one_terminal_step({"reward.shaping": True, "reward.shaping_beta": 0.5, "reward.shaping_n": 1.0})
    d0, d1 = float(out.start_distance[0]), float(out.final_distance[0])
    want = float(rewards.goal_reward(jnp.float32(d1), p.env.reward)) + 0.5 * d0  # + 0.9 * 0 - (-0.5 d0)
    np.testing.assert_allclose(float(out.returns[0]), want, rtol=1e-5)
    # The default shaping_gamma is the agent's gamma (Ng et al.'s invariance).
    assert float(p.env.reward.shaping_gamma) == pytest.approx(0.9)


def test_centralized_table_shape_and_one_update():
    out, _ = one_terminal_step({"agent.architecture": "centralized", "observation.joint_bins": 2})
    assert out.q_tables.shape == (1, 27 * 2**3, 5**3)
    # One agent, one (state, joint action).
    np.testing.assert_allclose(changed(out), [5.0 + 0.5 * (float(out.returns[0]) - 5.0)], rtol=1e-6)


def test_first_tie_break_walks_through_the_actions_of_a_fresh_table():
    """Goal index only, epsilon 0, Q = 0, first-action tie-break: in a state
    every entry of which is 0, each agent takes action 0 (increment -2). A
    dead zone wider than the workspace keeps every agent in one state s.
    SARSA selects a' at s' = s before it updates Q(s, a), and every reward
    is negative, so: reset picks 0; step 1 takes 0, picks 0 again (Q still
    0), then lowers Q(s, 0); step 2 takes 0, picks 1; step 3 takes 1, picks
    1 (Q(s, 1) is lowered after the pick); step 4 takes 1. Each joint moves
    by -2, -2, -1, -1 units of 0.15."""
    over = {
        "experiment.episodes": 1,
        "env.max_steps": 4,
        "env.tolerance": 1e-3,
        "agent.epsilon": 0.0,
        "agent.tie_break": "first",
        "observation.joint_bins": 0,
        "observation.dead_zone": 1000.0,
    }
    spec, p = build(tiny(over), trace_episodes=(0,))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    moves = np.diff(np.asarray(out.trace_q[0, :5]), axis=0)
    np.testing.assert_allclose(moves, np.repeat([[-0.3], [-0.3], [-0.15], [-0.15]], 3, axis=1), atol=1e-6)
    # The random tie-break explores among the tied actions instead.
    spec, p = build(tiny({**over, "agent.tie_break": "random"}), trace_episodes=(0,))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert not np.allclose(np.diff(np.asarray(out.trace_q[0, :5]), axis=0), moves)


@pytest.mark.slow
def test_optax_schedules_replace_the_traced_ones():
    cfg = tiny({"experiment.episodes": 3, "env.max_steps": 5})
    spec, p = build(cfg, return_q=True)
    sched = optax.linear_schedule(0.5, 0.1, transition_steps=2)
    fixed = dataclasses.replace(spec, alpha_schedule=sched, epsilon_schedule=optax.constant_schedule(0.0))
    from dmarl_jax.train import run

    goals, eps, alpha, _ = run.episode_tables(fixed, jax.random.key(0), p)
    np.testing.assert_allclose(np.asarray(alpha), [0.5, 0.3, 0.1], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(eps), [0.0, 0.0, 0.0])
    # The same run with the config's own (traced) schedule differs.
    a = jax.jit(make_train(fixed))(jax.random.key(0), p)
    b = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert not np.array_equal(np.asarray(a.q_tables), np.asarray(b.q_tables))
    with pytest.raises(TypeError, match="alpha_schedule"):
        TrainSpec(env=spec.env, alpha_schedule=0.5)


@pytest.mark.slow
def test_jit_equals_no_jit_and_seed_repeats():
    cfg = tiny({"experiment.episodes": 2, "env.max_steps": 6})
    spec, p = build(cfg, return_q=True)
    train = make_train(spec)
    a = jax.jit(train)(jax.random.key(3), p)
    assert_same(a, jax.jit(train)(jax.random.key(3), p))
    with jax.disable_jit():
        c = train(jax.random.key(3), p)
    for name in ("steps", "success"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(c, name)))
    np.testing.assert_allclose(np.asarray(a.q_tables), np.asarray(c.q_tables), rtol=1e-5, atol=1e-5)
    d = jax.jit(train)(jax.random.key(4), p)
    assert not np.array_equal(np.asarray(a.q_tables), np.asarray(d.q_tables))


def test_loop_stops_when_every_run_is_done():
    spec, p = build(tiny({"experiment.episodes": 6, "env.tolerance": 100.0}))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    # Every episode ends at its first step, so the run takes K steps in all.
    assert out.steps.tolist() == [1] * 6 and int(out.total_steps) == 6
    spec, p = build(tiny({"experiment.episodes": 3, "env.tolerance": 1e-4, "env.max_steps": 7}))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [7, 7, 7] and not out.success.any() and int(out.total_steps) == 21


def test_traces_record_each_traced_episode():
    spec, p = build(tiny({"experiment.episodes": 4, "env.max_steps": 10}), trace_episodes=(1, 2))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    for slot, ep in enumerate((1, 2)):
        n = int(out.steps[ep])
        tq = np.asarray(out.trace_q[slot])
        assert np.isfinite(tq[: n + 1]).all() and np.isnan(tq[n + 1 :]).all()
        assert np.isfinite(np.asarray(out.trace_goal[slot])).all()


def test_start_continue_starts_where_the_last_episode_ended():
    spec, p = build(
        tiny({"experiment.episodes": 3, "env.max_steps": 5, "env.start": "continue"}), trace_episodes=(0, 1)
    )
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    end0 = np.asarray(out.trace_q[0, int(out.steps[0])])
    np.testing.assert_array_equal(np.asarray(out.trace_q[1, 0]), end0)
    spec, p = build(tiny({"experiment.episodes": 3, "env.max_steps": 5, "env.start": "home"}), trace_episodes=(1,))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    np.testing.assert_array_equal(np.asarray(out.trace_q[0, 0]), np.asarray(p.env.robot.home))


def test_spec_refuses_strings_and_bad_values():
    spec, _ = build(tiny())
    with pytest.raises(TypeError, match="Learner"):
        TrainSpec(env=spec.env, learner="sarsa")
    with pytest.raises(ValueError, match="tie_break"):
        TrainSpec(env=spec.env, tie_break="last")
    with pytest.raises(ValueError, match="trace_episodes"):
        TrainSpec(env=spec.env, episodes=3, trace_episodes=(3,))
