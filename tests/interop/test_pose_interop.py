"""Pose goals through the interfaces: dmarl_jax.make's gymnax env, the
Gymnasium env (its checker, a goal set through reset's options) and the
vector env."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.utils.env_checker import check_env

import dmarl_jax
from dmarl_jax.core import goals
from dmarl_jax.interop.gymnasium_env import ReachGymEnv, ReachVectorEnv

SHORT = {"env": {"max_steps": 8}}


def test_gymnax_env_resets_and_steps_towards_pose_goals():
    env, p = dmarl_jax.make("puma560_pose_tuned", **SHORT)
    obs, st = env.reset(jax.random.key(0))
    assert st.goal.shape == (12,) and bool(env.observation_space(p).contains(obs))
    obs, st, r, term, trunc, info = jax.jit(env.step)(jax.random.key(1), st, jnp.full(6, 4, jnp.int32))
    assert {"position_distance", "angle", "final_observation"} <= set(info)
    assert float(info["distance"]) >= float(info["position_distance"])


def test_gymnasium_env_takes_a_pose_goal_through_its_options():
    env = ReachGymEnv("puma560_pose_tuned", **SHORT)
    check_env(env, skip_render_check=True)
    _, p = dmarl_jax.make("puma560_pose_tuned")
    home = goals.pose_goal(p.robot, p.robot.home)
    obs, _ = env.reset(seed=3, options={"goal": np.asarray(home)})
    np.testing.assert_allclose(np.asarray(env._state.goal), np.asarray(home))
    # The home pose is the goal's own: the first step that stays still ends there.
    _, _, terminated, _, info = env.step(np.full(6, 2, np.int64))
    assert terminated and info["is_success"] and info["distance"] < 1e-5


def test_vector_env_steps_pose_goals():
    env = ReachVectorEnv("puma560_pose_tuned", num_envs=3, **SHORT)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3, 6)
    for _ in range(10):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == (3, 6) and r.shape == (3,)
    assert isinstance(env, gymnasium.vector.VectorEnv)


CONTINUOUS = {"observation": {"kind": "continuous"}, **SHORT}


def test_the_continuous_observation_reaches_pose_tasks_through_make():
    env, p = dmarl_jax.make("puma560_pose", **CONTINUOUS)
    obs, st = env.reset(jax.random.key(0))
    assert obs.shape == env.observation_space(p).shape == (6 * 2 + 15,)
    obs, st, r, term, trunc, info = jax.jit(env.step)(jax.random.key(1), st, jnp.full(6, 4, jnp.int32))
    assert bool(env.observation_space(p).contains(obs)) and info["final_observation"].shape == obs.shape


def test_the_gymnasium_id_with_the_continuous_observation_passes_the_checker():
    env = gymnasium.make("dmarl_jax/puma560_pose-v0", **CONTINUOUS)
    check_env(env.unwrapped, skip_render_check=True)
    space = env.observation_space
    assert isinstance(space, gymnasium.spaces.Box) and space.shape == (27,) and space.dtype == np.float32
    np.testing.assert_array_equal(space.high, np.concatenate([np.ones(18), np.full(3, 2.0), np.ones(6)]))
    _, p = dmarl_jax.make("puma560_pose")
    home = goals.pose_goal(p.robot, p.robot.home)
    obs, _ = env.reset(seed=1, options={"goal": np.asarray(home)})
    # At home, towards the home pose: the goal's axes are the tool's.
    np.testing.assert_allclose(obs[-6:], [1, 0, 0, 0, 1, 0], atol=1e-6)
