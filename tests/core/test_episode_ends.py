"""How an episode ends, on the step limit's own step above all: a goal
reached there terminates the episode and does not truncate it (never both),
in ReachEnv's evaluate, step_env, autostep and gymnax step (whose
final_observation is the finished episode's last observation, before the
reset), and in the training loop's episode log (a success on the last step
is a success of max_steps steps)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import batch, build, tiny

from dmarl_jax.core import rewards
from dmarl_jax.core.env import EnvState, ReachEnv
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.interop import make as make_mod
from dmarl_jax.train import lanes as lanes_mod, run as run_mod

M = 4  # the step limit of these tests
#: Actions 4 (increment +2 x step 0.15): every joint turns by +0.3 rad.
FORWARD = jnp.asarray([4, 4, 4], jnp.int32)


def env_of(over=None, **sections):
    cfg = tiny(over, env={"max_steps": M, "tolerance": 1e-3, **sections.pop("env", {})}, **sections)
    return make_mod.env_of(cfg, "tiny")


def after_forward(p, q):
    """The tool position after one FORWARD step from joints ``q``."""
    return position_single(p.robot, jnp.asarray(q, jnp.float32) + 0.3)


def state(q, goal, t):
    return EnvState(q=jnp.asarray(q, jnp.float32), goal=jnp.asarray(goal, jnp.float32), t=jnp.int32(t))


@pytest.mark.parametrize("kinematics", ["exact", "rotated"])
@pytest.mark.parametrize("kind", ["continuous", "discrete", "authors", "gaussian"])
def test_a_goal_reached_on_the_limits_own_step_terminates_and_does_not_truncate(kind, kinematics):
    env, p = env_of({"reward.kind": kind, "env.kinematics": kinematics})
    q0 = jnp.zeros(3)
    goal = after_forward(p, q0)
    obs, new, r, term, info = env.step_env(None, state(q0, goal, M - 1), FORWARD, p)
    assert int(new.t) == M and float(info["distance"]) <= 1e-3
    assert bool(term) and not bool(info["truncated"])
    ev = env.evaluate(new, p)
    assert bool(ev.terminated) and not bool(ev.truncated)
    assert bool(env.is_terminated(new, p)) and not bool(env.is_truncated(new, p))
    assert float(env.discount(new, p)) == 0.0
    # The reward is the goal's, never the step limit's (discrete: goal_value, not fail_value).
    want = rewards.reward(kind, ev.distance, jnp.bool_(True), jnp.bool_(False), new.q[1], p.reward)
    assert float(r) == float(want)
    if kind == "discrete":
        assert float(r) == float(p.reward.goal_value) != float(p.reward.fail_value)


@pytest.mark.parametrize("t", [0, M - 2, M - 1])
def test_terminated_and_truncated_are_exclusive_at_every_step_count(t):
    """Reached: terminated whatever the step count; not reached: truncated
    exactly on the limit's step, neither before."""
    env, p = env_of()
    q0 = jnp.asarray([0.1, -0.2, 0.3])
    for goal, reached in ((after_forward(p, q0), True), (jnp.asarray([0.0, -20.0, 0.0]), False)):
        _, new, _, term, info = env.step_env(None, state(q0, goal, t), FORWARD, p)
        trunc = bool(info["truncated"])
        assert int(new.t) == t + 1
        assert bool(term) == reached
        assert trunc == (not reached and t + 1 == M)
        assert not (bool(term) and trunc)


def test_autostep_on_the_limits_step_at_the_goal_terminates_only():
    env, p = env_of()
    q0 = jnp.zeros(3)
    goal = after_forward(p, q0)
    _, new, _, term, trunc, _ = env.autostep(state(q0, goal, M - 1), FORWARD, p, jnp.bool_(False), goal)
    assert int(new.t) == M and bool(term) and not bool(trunc)
    _, new, _, term, trunc, _ = env.autostep(state(q0, -goal, M - 1), FORWARD, p, jnp.bool_(False), goal)
    assert int(new.t) == M and bool(trunc) and not bool(term)


@pytest.mark.parametrize("reached", [True, False], ids=["at_the_goal", "short_of_it"])
def test_gymnax_step_on_the_limits_step_hands_back_the_pre_reset_observation(reached):
    env, p = env_of(observation={"kind": "continuous", "joint_bins": 0})
    q0 = jnp.zeros(3)
    goal = after_forward(p, q0) if reached else jnp.asarray([0.0, -20.0, 0.0])
    st = state(q0, goal, M - 1)
    key = jax.random.key(5)
    obs, new, r, term, trunc, info = env.step(key, st, FORWARD, p)
    obs_raw, stepped, r_raw, _, _ = env.step_env(None, st, FORWARD, p)
    assert bool(term) == reached and bool(trunc) == (not reached)
    assert bool(info["terminated"]) == reached and bool(info["truncated"]) == (not reached)
    assert float(r) == float(r_raw)
    # final_observation: the stepped state's, at the goal (or short of it) after M steps.
    np.testing.assert_array_equal(np.asarray(info["final_observation"]), np.asarray(obs_raw))
    np.testing.assert_array_equal(np.asarray(info["final_observation"]), np.asarray(env.evaluate(stepped, p).obs))
    # obs and state: the next episode's first, from the home pose towards a goal drawn from the key.
    obs_reset, fresh = env.reset_env(jax.random.split(key)[1], p)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(obs_reset))
    np.testing.assert_array_equal(np.asarray(new.q), np.asarray(p.robot.home))
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(fresh.goal))
    assert int(new.t) == 0 and not np.array_equal(np.asarray(obs), np.asarray(obs_raw))
    # info's pos and distance describe the finished episode's last state.
    np.testing.assert_allclose(np.asarray(info["pos"]), np.asarray(after_forward(p, q0)), atol=1e-5)
    assert (float(info["distance"]) <= 1e-3) == reached


def test_gymnax_step_before_the_limit_goes_on_with_obs_as_final_observation():
    env, p = env_of(observation={"kind": "continuous", "joint_bins": 0})
    q0 = jnp.zeros(3)
    st = state(q0, jnp.asarray([0.0, -20.0, 0.0]), M - 2)
    obs, new, _, term, trunc, info = env.step(jax.random.key(1), st, FORWARD, p)
    assert not bool(term) and not bool(trunc) and int(new.t) == M - 1
    np.testing.assert_array_equal(np.asarray(info["final_observation"]), np.asarray(obs))
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(st.goal))


def test_gymnax_step_in_continue_mode_starts_the_next_episode_where_this_one_ended():
    env, p = env_of(env={"start": "continue"}, observation={"kind": "continuous", "joint_bins": 0})
    q0 = jnp.asarray([0.1, -0.2, 0.3])
    for goal in (after_forward(p, q0), jnp.asarray([0.0, -20.0, 0.0])):
        st = state(q0, goal, M - 1)
        key = jax.random.key(2)
        obs, new, _, term, trunc, info = env.step(key, st, FORWARD, p)
        obs_raw, stepped, _, _, _ = env.step_env(None, st, FORWARD, p)
        assert bool(term | trunc) and not bool(term & trunc)
        np.testing.assert_array_equal(np.asarray(new.q), np.asarray(stepped.q))
        assert int(new.t) == 0
        np.testing.assert_array_equal(np.asarray(info["final_observation"]), np.asarray(obs_raw))
        obs_reset, _ = env.reset_env(jax.random.split(key)[1], p, stepped)
        np.testing.assert_array_equal(np.asarray(obs), np.asarray(obs_reset))


# -- the training loop's episode log ----------------------------------------------------------


def _loop_with_goals(cfg, goal_of_episode, n_runs, lanes, monkeypatch):
    """make_train_batch on ``n_runs`` runs whose episode e has the goal
    ``goal_of_episode[e]`` (the loop's own goal draws replaced)."""
    spec, p = build(cfg)
    goals = jnp.asarray(goal_of_episode, jnp.float32)
    monkeypatch.setattr(run_mod, "episode_goals", lambda spec_, key, params: goals)
    keys, pb = batch(p, n_runs)
    out = jax.tree.map(np.asarray, jax.jit(lanes_mod.make_train_batch(spec, lanes=lanes))(keys, pb))
    return spec, p, out


def test_the_loop_logs_a_success_on_the_last_step_with_max_steps_steps(monkeypatch):
    """One action (+1 x step on every joint): each episode's path from the
    home pose is known, so a goal placed where the tool is after s steps is
    reached at step s exactly. Goals at s = M (the limit's own step),
    M + 1 (never: truncated), M - 1 and M again: successes [T, F, T, T] of
    [M, M, M - 1, M] steps, and each episode's return the sum of the
    rewards of its path, stepped by hand through ReachEnv.step_env."""
    cfg = tiny(
        experiment={"episodes": 4, "restarts": 2},
        env={"max_steps": M, "tolerance": 1e-3},
        actions={"increments": [1.0], "step": 0.15},
    )
    spec, p = build(cfg)
    home = np.asarray(p.env.robot.home, np.float32)
    at = lambda s: np.asarray(position_single(p.env.robot, jnp.asarray(home + 0.15 * s, jnp.float32)))
    reach_steps = [M, M + 1, M - 1, M]
    n_runs = 2
    spec, p, out = _loop_with_goals(cfg, [at(s) for s in reach_steps], n_runs, None, monkeypatch)
    want_success = [s <= M for s in reach_steps]
    want_steps = [min(s, M) for s in reach_steps]
    env = ReachEnv(spec.env)
    step = jax.jit(lambda st: env.step_env(None, st, jnp.zeros(3, jnp.int32), p.env))
    want_returns, want_final = [], []
    for s in reach_steps:
        st = env.start(jnp.asarray(at(s)), p.env)
        total = 0.0
        for _ in range(min(s, M)):
            _, st, r, _, info = step(st)
            total += float(r)
        want_returns.append(total)
        want_final.append(float(info["distance"]))
    for run in range(n_runs):
        np.testing.assert_array_equal(out.success[run], want_success)
        np.testing.assert_array_equal(out.steps[run], want_steps)
        assert int(out.total_steps[run]) == sum(want_steps)
        np.testing.assert_allclose(out.returns[run], want_returns, rtol=1e-5)
        np.testing.assert_allclose(out.final_distance[run], want_final, rtol=1e-5, atol=1e-4)
    assert want_success == [True, False, True, True]  # the goals do what the docstring says
