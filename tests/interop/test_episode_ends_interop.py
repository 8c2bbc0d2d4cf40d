"""The Gymnasium env and vector env on the step limit's own step: a goal
reached there terminates the episode (is_success) and does not truncate it,
one not reached truncates it; the vector env's final_obs and final_info are
the finished episode's last observation and info, before the same-step
reset."""

import jax.numpy as jnp
import numpy as np
from builders import tiny

from dmarl_jax.core.env import EnvState
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.interop import make as make_mod
from dmarl_jax.interop.gymnasium_env import ReachGymEnv, ReachVectorEnv

M = 4  # the step limit of these tests
#: Actions 4 (increment +2 x step 0.15): every joint turns by +0.3 rad a step.
FORWARD = np.asarray([4, 4, 4], np.int32)
FAR = np.asarray([0.0, -20.0, 0.0], np.float32)


def env_and_params():
    cfg = tiny(env={"max_steps": M, "tolerance": 1e-3}, observation={"kind": "continuous", "joint_bins": 0})
    return make_mod.env_of(cfg, "tiny")


def tool_after(p, steps):
    """The tool position after ``steps`` FORWARD steps from the home pose."""
    return np.asarray(position_single(p.robot, p.robot.home + 0.3 * steps))


def test_the_single_env_terminates_on_the_limits_step_at_the_goal_and_truncates_short_of_it():
    gx, p = env_and_params()
    env = ReachGymEnv(gymnax_env=gx, env_params=p)
    for goal, reached in ((tool_after(p, M), True), (FAR, False)):
        env.reset(seed=0, options={"goal": goal})
        for step in range(1, M + 1):
            obs, reward, terminated, truncated, info = env.step(FORWARD)
            last = step == M
            assert terminated == (last and reached) and info["is_success"] == terminated
            assert truncated == (last and not reached)
            assert int(env.state.t) == step
        assert (info["distance"] <= 1e-3) == reached
        want = gx.evaluate(env.state, p)
        np.testing.assert_allclose(obs, np.asarray(want.obs), atol=1e-6)
        assert reward == float(want.reward)


def test_the_vector_env_on_the_limits_step_ends_both_lanes_with_their_final_obs_and_info():
    """Lane 0 reaches its goal on step M, lane 1 does not: terminations
    [T, F], truncations [F, T]; final_obs is each lane's observation after
    M steps (the state before the reset), obs the next episode's first."""
    gx, p = env_and_params()
    venv = ReachVectorEnv(gymnax_env=gx, env_params=p, num_envs=2)
    goals = np.stack([tool_after(p, M), FAR])
    venv.reset(seed=3, options={"goal": goals})
    actions = np.stack([FORWARD, FORWARD])
    for _ in range(M - 1):
        _, _, terminations, truncations, infos = venv.step(actions)
        assert not terminations.any() and not truncations.any() and "final_obs" not in infos
    before = venv.states
    obs, rewards, terminations, truncations, infos = venv.step(actions)
    np.testing.assert_array_equal(terminations, [True, False])
    np.testing.assert_array_equal(truncations, [False, True])
    np.testing.assert_array_equal(infos["_final_obs"], [True, True])
    np.testing.assert_array_equal(infos["final_info"]["is_success"], [True, False])
    q_end = np.asarray(before.q) + 0.3
    for lane in range(2):
        end = EnvState(q=jnp.asarray(q_end[lane]), goal=jnp.asarray(goals[lane]), t=jnp.int32(M))
        ev = gx.evaluate(end, p)
        np.testing.assert_allclose(infos["final_obs"][lane], np.asarray(ev.obs), atol=1e-5)
        np.testing.assert_allclose(infos["final_info"]["distance"][lane], float(ev.distance), atol=1e-5)
        np.testing.assert_allclose(infos["final_info"]["pos"][lane], np.asarray(ev.pos), atol=1e-5)
        np.testing.assert_allclose(rewards[lane], float(ev.reward), rtol=1e-5)
        # The lane was reset in the same step: home pose, step 0, a new goal drawn from its chain.
        start = gx.evaluate(EnvState(q=p.robot.home, goal=venv.states.goal[lane], t=jnp.int32(0)), p)
        np.testing.assert_array_equal(obs[lane], np.asarray(start.obs))
        assert not np.allclose(obs[lane], infos["final_obs"][lane])
        assert not np.array_equal(np.asarray(venv.states.goal[lane]), goals[lane])
    np.testing.assert_array_equal(np.asarray(venv.states.t), [0, 0])
    np.testing.assert_array_equal(np.asarray(venv.states.q), np.broadcast_to(np.asarray(p.robot.home), (2, 3)))
    np.testing.assert_array_equal(infos["is_success"], [False, False])  # the new episodes' first states
