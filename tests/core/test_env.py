"""The env's reset, step and autostep, and the training loop's trajectory
replayed through the public reset and step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import build, tiny

from dmarl_jax.core import rewards
from dmarl_jax.core.env import EnvState, ReachEnv
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.train import lanes as lanes_mod, run as run_mod


def env_of(cfg):
    spec, p = build(cfg)
    return ReachEnv(spec.env), p.env, spec


def plain_step(env, st, act, p):
    """step_env as (obs, state, reward, terminated, truncated, info): a step
    without the automatic reset."""
    obs, new, r, term, info = env.step_env(None, st, act, p)
    return obs, new, r, term, info["truncated"], {"pos": info["pos"], "distance": info["distance"]}


def test_reset_draws_a_goal_and_starts_at_home():
    env, p, _ = env_of(tiny())
    obs, st = env.reset(jax.random.key(0), p)
    np.testing.assert_array_equal(np.asarray(st.q), np.asarray(p.robot.home))
    assert int(st.t) == 0 and obs.shape == (3,) and obs.dtype == jnp.int32
    _, st2 = env.reset(jax.random.key(1), p)
    assert not np.array_equal(np.asarray(st.goal), np.asarray(st2.goal))
    # The goal is reachable: the goal box is the joint limits, mapped by FK.
    assert float(jnp.linalg.norm(st.goal)) <= 23.375 + 1e-4


def test_reset_in_continue_mode_starts_where_the_last_episode_ended():
    env, p, _ = env_of(tiny(env={"start": "continue"}))
    last = EnvState(q=jnp.asarray([0.5, -0.2, 0.1]), goal=jnp.zeros(3), t=jnp.int32(7))
    _, st = env.reset(jax.random.key(0), p, last)
    np.testing.assert_array_equal(np.asarray(st.q), np.float32([0.5, -0.2, 0.1]))
    assert int(st.t) == 0


def test_step_moves_each_joint_by_its_increment_and_rewards_eq5():
    env, p, _ = env_of(tiny())
    st = EnvState(q=jnp.zeros(3), goal=jnp.asarray([0.0, 20.0, 0.0]), t=jnp.int32(0))
    # increments (-2, -1, 0, 1, 2) x step 0.15: actions 4, 0, 2 -> +0.3, -0.3, 0.
    obs, new, r, term, trunc, info = plain_step(env, st, jnp.asarray([4, 0, 2]), p)
    np.testing.assert_allclose(np.asarray(new.q), [0.3, -0.3, 0.0], atol=1e-7)
    assert int(new.t) == 1 and not bool(term) and not bool(trunc)
    d = float(info["distance"])
    assert float(r) == pytest.approx(-(d**2), rel=1e-6)  # beta 1, n 2, epsilon 0
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(env.evaluate(new, p).obs))


def test_step_terminates_at_the_goal_and_truncates_at_the_limit():
    env, p, _ = env_of(tiny(env={"tolerance": 100.0}))
    st = EnvState(q=jnp.zeros(3), goal=jnp.asarray([0.0, 20.0, 0.0]), t=jnp.int32(0))
    _, _, r, term, trunc, info = plain_step(env, st, jnp.asarray([2, 2, 2]), p)
    assert bool(term) and not bool(trunc)
    assert float(r) == pytest.approx(float(rewards.goal_reward(info["distance"], p.reward)), rel=1e-6)
    env, p, _ = env_of(tiny(env={"tolerance": 1e-3, "max_steps": 3}))
    st = st._replace(t=jnp.int32(2))
    _, new, _, term, trunc, _ = plain_step(env, st, jnp.asarray([2, 2, 2]), p)
    assert int(new.t) == 3 and bool(trunc) and not bool(term)


def test_autostep_resets_where_asked_and_steps_elsewhere():
    env, p, _ = env_of(tiny())
    st = EnvState(q=jnp.asarray([0.2, 0.2, 0.2]), goal=jnp.asarray([5.0, 5.0, 0.0]), t=jnp.int32(4))
    act = jnp.asarray([4, 4, 4])
    goal = jnp.asarray([1.0, 10.0, 0.0])
    obs, new, r, term, trunc, info = env.autostep(st, act, p, jnp.bool_(True), goal)
    np.testing.assert_array_equal(np.asarray(new.q), np.asarray(p.robot.home))
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(goal))
    assert int(new.t) == 0 and float(r) == 0.0 and not bool(term) and not bool(trunc)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(env.evaluate(env.start(goal, p), p).obs))
    stepped = plain_step(env, st, act, p)
    got = env.autostep(st, act, p, jnp.bool_(False), goal)
    for a, b in zip(jax.tree.leaves(stepped), jax.tree.leaves(got)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _loop_iterations(cfg, n_runs=6):
    """Every iteration of the training loop's own step function
    (train.lanes.make_lane_step, the loop body of make_train_batch) on
    n_runs runs: the env state, the actions and the flags, per iteration."""
    spec, p = build(cfg)
    keys = jax.random.split(jax.random.key(2), n_runs)
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (n_runs,) + x.shape), p)
    st = lanes_mod.lanes_layout(jax.vmap(run_mod.make_init(spec))(keys, pb))
    step = jax.jit(lanes_mod.make_lane_step(spec))
    pt = lanes_mod.params_layout(pb)
    log = []
    while bool(jnp.any(st.ep < spec.episodes)):
        before = st
        st = step(st, pt)
        log.append(
            jax.tree.map(
                np.asarray,
                (before.act, before.fresh, before.ep < spec.episodes, st.env, st.obs, st.ret, before.episodes[..., :3]),
            )
        )
    return spec, p, log


@pytest.mark.parametrize(
    "over",
    [
        {},
        pytest.param({"env.start": "continue", "robot.joints": "clipped"}, marks=pytest.mark.slow),
        pytest.param(
            {"robot.name": "scara", "observation.joint_bins": 2, "reward.kind": "authors", "env.tolerance": 6.0},
            marks=pytest.mark.slow,
        ),
        {"env.kinematics": "rotated", "env.start": "continue", "robot.joints": "clipped"},
    ],
    ids=["planar", "continue_clipped", "scara", "rotated_continue_clipped"],
)
def test_the_loop_is_reset_and_step_rolled_forward(over):
    """Replaying the loop's actions through ReachEnv.reset's pieces (start,
    evaluate) and ReachEnv.step gives the loop's trajectory bit for bit:
    joints, goals, step counts, observations and the rewards it summed."""
    cfg = tiny(over, experiment={"episodes": 3}, env={"max_steps": 15})
    spec, p, log = _loop_iterations(cfg)
    env = ReachEnv(spec.env)
    n_runs = log[0][0].shape[-1]
    start = jax.jit(jax.vmap(lambda g, last: env.start(g, p.env, last), in_axes=(0, 0)))
    evaluate = jax.jit(jax.vmap(lambda s: env.evaluate(s, p.env)))
    step = jax.jit(jax.vmap(lambda s, a: plain_step(env, s, a, p.env)))
    ep = np.zeros(n_runs, int)
    state = None
    ret = np.zeros(n_runs, np.float32)
    steps_seen = resets_seen = 0
    for act, fresh, active, loop_env, loop_obs, loop_ret, goals in log:
        # Lanes-last fields: [J, runs]; goals [runs, K, 3].
        if state is None:
            trig = jnp.asarray(np.moveaxis(loop_env.trig, -1, 0)) if loop_env.trig is not None else None
            state = EnvState(
                q=jnp.asarray(loop_env.q.T), goal=jnp.zeros((n_runs, 3)), t=jnp.zeros(n_runs, jnp.int32), trig=trig
            )
        goal = goals[np.arange(n_runs), np.minimum(ep, spec.episodes - 1)]
        started = start(jnp.asarray(goal), state)
        obs_s = evaluate(started).obs
        obs_t, stepped, r, term, trunc, _ = step(state, jnp.asarray(act.T))
        pick = lambda a, b: jnp.where(jnp.asarray(fresh)[(...,) + (None,) * (a.ndim - 1)], a, b)
        new = jax.tree.map(pick, started, stepped)
        obs = pick(obs_s, obs_t)
        keep = lambda a, b: jnp.where(jnp.asarray(active)[(...,) + (None,) * (a.ndim - 1)], a, b)
        state = jax.tree.map(keep, new, state)
        np.testing.assert_array_equal(np.asarray(state.q), loop_env.q.T)
        if spec.env.kinematics == "rotated":  # the carried pairs too
            np.testing.assert_array_equal(np.asarray(state.trig), np.moveaxis(loop_env.trig, -1, 0))
        np.testing.assert_array_equal(np.asarray(state.goal), loop_env.goal.T)
        np.testing.assert_array_equal(np.asarray(state.t), loop_env.t)
        np.testing.assert_array_equal(np.asarray(keep(obs, jnp.asarray(loop_obs.T))), loop_obs.T)
        is_step = active & ~fresh
        ret = np.where(is_step, ret + np.asarray(r), ret)
        ended = is_step & (np.asarray(term) | np.asarray(trunc))
        np.testing.assert_array_equal(np.where(ended, loop_ret, 0), 0)  # the loop zeroes a finished return
        if spec.env.kinematics == "rotated":
            # The loop's program and this one may contract the position's
            # products into fused multiply-adds differently: the rewards
            # agree to the last bits (the joints, pairs and decisions exactly).
            np.testing.assert_allclose(np.where(is_step & ~ended, ret, loop_ret), loop_ret, rtol=1e-6)
        else:
            np.testing.assert_array_equal(np.where(is_step & ~ended, ret, loop_ret), loop_ret)
        ret = np.where(ended, np.float32(0), ret)
        ep = ep + ended
        steps_seen += int(is_step.sum())
        resets_seen += int((active & fresh).sum())
    assert (ep == spec.episodes).all() and steps_seen > 3 * n_runs and resets_seen == 3 * n_runs


@pytest.mark.parametrize(
    "over, bound",
    [({}, 1e-3), ({"robot.joints": "clipped"}, 2e-4), ({"robot.name": "scara", "observation.joint_bins": 0}, 5e-4)],
    ids=["planar_continuous", "planar_clipped", "scara"],
)
def test_rotated_kinematics_stay_within_rounding_of_the_exact_ones(over, bound):
    """4,000 random steps without a home start (the pairs' worst case): the
    carried pairs stay within 1e-4 of cos and sin of the joints, positions
    within ``bound`` length units of the exact ones (the arms reach 23 and
    40); a joint at a limit holds the limit's exact pair; a prismatic
    joint's pair never moves."""
    cfg = tiny({"env.kinematics": "rotated", "env.start": "continue", **over})
    env, p, spec = env_of(cfg)
    tables = env.trig_tables(p)
    acts = jax.random.randint(jax.random.key(1), (4000, spec.env.n_joints), 0, spec.env.n_actions)
    _, st0 = env.reset(jax.random.key(0), p)

    def body(st, a):
        new = env.advance(st, a, p, tables)
        return new, (new.q, new.trig, env.evaluate(new, p).pos, position_single(p.robot, new.q))

    _, (q, trig, pos, exact) = jax.jit(lambda s: jax.lax.scan(body, s, acts))(st0)
    q, trig = np.asarray(q), np.asarray(trig)
    theta = np.asarray(p.robot.theta) + np.where(np.asarray(p.robot.prismatic), 0.0, q)
    np.testing.assert_allclose(trig, np.stack([np.cos(theta), np.sin(theta)], -1), rtol=0, atol=1e-4)
    err = np.abs(np.asarray(pos) - np.asarray(exact)).max()
    assert err < bound, err
    robot = p.robot
    clipped = ~np.asarray(robot.wrap) & ~np.asarray(robot.prismatic)
    q_before = np.concatenate([np.asarray(st0.q)[None], q[:-1]])
    pushed = np.asarray(p.increments)[np.asarray(acts)] * np.asarray(p.step_size)
    to_lower = clipped & (q_before + pushed < np.asarray(robot.lower))
    assert to_lower.any() or not clipped.any()
    np.testing.assert_array_equal(trig[to_lower], np.broadcast_to(np.asarray(tables.lower), trig.shape)[to_lower])
    prismatic = np.broadcast_to(np.asarray(robot.prismatic), q.shape)
    np.testing.assert_array_equal(trig[prismatic], np.broadcast_to(np.asarray(tables.home), trig.shape)[prismatic])
