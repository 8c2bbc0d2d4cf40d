"""The continuous observation towards ``pose`` goals: its orientation
features against a float64 NumPy R_tool^T R_goal built from the DH product,
its position part against the position-goal layout, and its space."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy_reference import tool_pose64

import dmarl_jax
from dmarl_jax.core import goals, observations
from dmarl_jax.core.env import EnvState


def _env(kinematics="exact"):
    return dmarl_jax.make("puma560_pose", observation={"kind": "continuous"}, env={"kinematics": kinematics})


@pytest.mark.parametrize("kinematics", ["exact", "rotated"])
def test_orientation_features_are_the_goal_axes_in_the_tool_frame(kinematics):
    env, p = _env(kinematics)
    rng = np.random.default_rng(11)
    observe = jax.jit(lambda s: env.evaluate(s, p).obs)
    J = 6
    for _ in range(6):
        q_tool, q_goal = rng.uniform(-2.5, 2.5, (2, J))
        (R_tool, p_tool), (R_goal, p_goal) = tool_pose64(p.robot, q_tool), tool_pose64(p.robot, q_goal)
        goal = np.concatenate([p_goal, R_goal.reshape(9)])
        state = env.start(jnp.asarray(goal, jnp.float32), p)._replace(q=jnp.asarray(q_tool, jnp.float32))
        if kinematics == "rotated":
            state = state._replace(trig=jnp.stack([jnp.cos(state.q), jnp.sin(state.q)], axis=-1))
        obs = np.asarray(observe(state))
        assert obs.shape == (2 * J + 15,) and obs.dtype == np.float32
        r_e = R_tool.T @ R_goal
        np.testing.assert_allclose(obs[2 * J + 9 :], np.concatenate([r_e[:, 0], r_e[:, 1]]), atol=2e-5)
        # The rest is the position-goal layout of the goal's position.
        scale = float(observations.reach_scale(p.robot))
        tool, target = np.clip(p_tool / scale, -1, 1), np.clip(p_goal / scale, -1, 1)
        want = np.concatenate([np.stack([np.cos(q_tool), np.sin(q_tool)], -1).reshape(-1), tool, target, target - tool])
        np.testing.assert_allclose(obs[: 2 * J + 9], want, atol=2e-5)


def test_at_the_goal_orientation_the_features_are_the_identity_columns():
    env, p = _env()
    goal = goals.pose_goal(p.robot, p.robot.home)
    feats = np.asarray(env.evaluate(env.start(goal, p), p).obs)[-6:]
    np.testing.assert_allclose(feats, [1, 0, 0, 0, 1, 0], atol=1e-6)


def test_the_space_bounds_every_observation_near_a_half_turn():
    env, p = _env()
    space = env.observation_space(p)
    J = 6
    assert space.shape == (observations.n_features(J, "pose"),) == (2 * J + 15,)
    high = np.asarray(space.high)
    np.testing.assert_array_equal(high, np.concatenate([np.ones(2 * J + 6), np.full(3, 2.0), np.ones(6)]))
    np.testing.assert_array_equal(np.asarray(space.low), -high)
    # Goals half a turn away about the tool's own axes: the features stay in [-1, 1]
    # and in the space, where a rotation vector would flip its axis.
    q = jnp.asarray(np.random.default_rng(2).uniform(-1, 1, J), jnp.float32)
    for qq in (q, q.at[5].add(jnp.pi), q.at[5].add(jnp.pi - 1e-3), q.at[3].add(-jnp.pi)):
        state = EnvState(q=q, goal=goals.pose_goal(p.robot, qq), t=jnp.int32(0))
        obs = env.evaluate(state, p).obs
        assert bool(space.contains(obs)), np.asarray(obs)


def test_position_goals_keep_their_layout_and_bounds():
    assert observations.n_features(6) == observations.n_features(6, "joints") == 21
    for a, b in zip(observations.continuous_bounds(3), observations.continuous_bounds(3, "annulus")):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert a.shape == (15,)
