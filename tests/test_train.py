"""Training loop: bootstrapping at termination vs truncation, batch
invariance, jit vs no-jit, determinism, early stop."""

import numpy as np
import pytest
import jax
import jax.numpy as jnp

from dmarl_jax import config as C, rewards
from dmarl_jax.train import make_train, make_train_batch


def tiny(**sections):
    raw = {"experiment": {"episodes": 4, "restarts": 2},
           "robot": {"name": "planar_3link"},
           "env": {"max_steps": 25, "tolerance": 3.0},
           "observation": {"joint_bins": 4, "angle": "absolute"},
           "actions": {"step": 0.15},
           "agent": {"epsilon": 0.2}}
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return C.validate(raw)


def build(cfg, **kw):
    return C.train_spec(cfg, **kw), C.params(cfg)


def assert_same(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_termination_does_not_bootstrap():
    # Tolerance larger than the workspace: the first step reaches the goal.
    cfg = tiny(experiment={"episodes": 1}, env={"tolerance": 100.0},
               agent={"q_init": 5.0, "alpha": 0.5, "gamma": 0.9})
    spec, p = build(cfg, return_q=True)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [1] and out.success.tolist() == [True]
    r = float(out.returns[0])
    d = float(out.final_distance[0])
    np.testing.assert_allclose(r, float(rewards.goal_reward(jnp.float32(d), p.env.reward)), rtol=1e-6)
    q = np.asarray(out.q_tables)
    changed = q != 5.0
    assert changed.sum() == 3  # one entry per agent
    # Q <- Q + alpha (r - Q): no gamma * Q(s', a') term.
    np.testing.assert_allclose(q[changed], 5.0 + 0.5 * (r - 5.0), rtol=1e-6)


def test_truncation_bootstraps():
    cfg = tiny(experiment={"episodes": 1}, env={"tolerance": 1e-3, "max_steps": 1},
               agent={"q_init": 5.0, "alpha": 0.5, "gamma": 0.9})
    spec, p = build(cfg, return_q=True)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [1] and out.success.tolist() == [False]
    r = float(out.returns[0])
    q = np.asarray(out.q_tables)
    changed = q != 5.0
    assert changed.sum() == 3
    # Q <- Q + alpha (r + gamma Q(s', a') - Q) with Q(s', a') = 5 untouched.
    np.testing.assert_allclose(q[changed], 5.0 + 0.5 * (r + 0.9 * 5.0 - 5.0), rtol=1e-6)


def test_run_in_batch_of_64_equals_run_alone_bitwise():
    cfg = tiny(experiment={"episodes": 5})
    spec, p = build(cfg, return_q=True, trace_episodes=(0, 3))
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(7), i))(jnp.arange(64))
    # Settings vary inside the batch too: a different alpha per run.
    alphas = jnp.linspace(0.05, 0.9, 64)
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (64,) + x.shape), p)
    pb = pb._replace(agent=pb.agent._replace(alpha=alphas))
    batch = jax.jit(make_train_batch(spec))(keys, pb)
    assert len(set(np.asarray(batch.total_steps).tolist())) > 1  # runs end at different steps
    train = jax.jit(make_train(spec))
    for i in (0, 17, 63):
        alone = train(keys[i], jax.tree.map(lambda x: x[i], pb))
        assert_same(alone, jax.tree.map(lambda x: x[i], batch))
    # jax.vmap of the one-run function agrees with the lockstep batch.
    assert_same(jax.jit(jax.vmap(make_train(spec)))(keys[:8], jax.tree.map(lambda x: x[:8], pb)),
                jax.tree.map(lambda x: x[:8], batch))


def test_jit_equals_no_jit_and_seed_repeats():
    cfg = tiny(experiment={"episodes": 2}, env={"max_steps": 6})
    spec, p = build(cfg, return_q=True)
    train = make_train(spec)
    a = jax.jit(train)(jax.random.key(3), p)
    b = jax.jit(train)(jax.random.key(3), p)
    assert_same(a, b)
    with jax.disable_jit():
        c = train(jax.random.key(3), p)
    for name in ("steps", "success"):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(c, name)))
    np.testing.assert_allclose(np.asarray(a.q_tables), np.asarray(c.q_tables), rtol=1e-5, atol=1e-5)
    d = jax.jit(train)(jax.random.key(4), p)
    assert not np.array_equal(np.asarray(a.q_tables), np.asarray(d.q_tables))


def test_loop_stops_when_every_run_is_done():
    cfg = tiny(experiment={"episodes": 6}, env={"tolerance": 100.0})
    spec, p = build(cfg)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    # Every episode ends at its first step, so the run takes K steps in all.
    assert out.steps.tolist() == [1] * 6
    assert int(out.total_steps) == 6
    cfg = tiny(experiment={"episodes": 3}, env={"tolerance": 1e-4, "max_steps": 7})
    spec, p = build(cfg)
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    assert out.steps.tolist() == [7, 7, 7] and not out.success.any()
    assert int(out.total_steps) == 21


def test_traces_record_each_traced_episode():
    cfg = tiny(experiment={"episodes": 4}, env={"max_steps": 10})
    spec, p = build(cfg, trace_episodes=(1, 2))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    for slot, ep in enumerate((1, 2)):
        n = int(out.steps[ep])
        tq = np.asarray(out.trace_q[slot])
        assert np.isfinite(tq[: n + 1]).all() and np.isnan(tq[n + 1:]).all()
        assert np.isfinite(np.asarray(out.trace_goal[slot])).all()


def test_start_continue_starts_where_the_last_episode_ended():
    cfg = tiny(experiment={"episodes": 3}, env={"max_steps": 5, "start": "continue"})
    spec, p = build(cfg, trace_episodes=(0, 1))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    end0 = np.asarray(out.trace_q[0, int(out.steps[0])])
    np.testing.assert_array_equal(np.asarray(out.trace_q[1, 0]), end0)
    cfg = tiny(experiment={"episodes": 3}, env={"max_steps": 5, "start": "home"})
    spec, p = build(cfg, trace_episodes=(1,))
    out = jax.jit(make_train(spec))(jax.random.key(0), p)
    np.testing.assert_array_equal(np.asarray(out.trace_q[0, 0]), np.asarray(p.env.robot.home))


@pytest.mark.parametrize("lanes", [2, 5])
def test_fewer_lanes_than_runs_gives_the_same_runs_bitwise(lanes):
    """A lane that finishes its run starts the next waiting one; every run's
    numbers stay those of the one-lane-per-run program."""
    cfg = tiny(experiment={"episodes": 4})
    spec, p = build(cfg, return_q=True, trace_episodes=(0, 2))
    N = 11
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(5), i))(jnp.arange(N))
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (N,) + x.shape), p)
    pb = pb._replace(agent=pb.agent._replace(alpha=jnp.linspace(0.05, 0.9, N)))
    ref = jax.jit(make_train_batch(spec))(keys, pb)
    got = jax.jit(make_train_batch(spec, lanes=lanes))(keys, pb)
    assert len(set(np.asarray(ref.total_steps).tolist())) > 1
    assert_same(got, ref)


def test_td_targets_read_from_the_selection_row_equal_the_gathers():
    """The SARSA target Q(s', a') and the max target are taken from the row
    gathered for the selection (select chain, chain of maxima for short rows;
    gather and reduction for long ones); they must equal a direct gather and
    jnp.max, ties, infinities and NaN included."""
    from dmarl_jax import agents  # noqa: PLC0415

    rng = np.random.default_rng(3)
    for n_actions in (5, 40):  # the unrolled chains, and the generic path
        rows = rng.integers(-2, 3, size=(64, n_actions)).astype(np.float32)  # many ties
        rows[0, 2], rows[1, 0], rows[2, 4] = np.inf, -np.inf, np.nan
        act = rng.integers(0, n_actions, size=64).astype(np.int32)
        picked = np.asarray(jax.jit(agents.action_value)(jnp.asarray(rows), jnp.asarray(act)))
        np.testing.assert_array_equal(picked, rows[np.arange(64), act])
        np.testing.assert_array_equal(np.asarray(jax.jit(agents.row_max)(jnp.asarray(rows))),
                                      np.asarray(jnp.max(jnp.asarray(rows), axis=-1)))
