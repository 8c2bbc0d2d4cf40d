"""The tool frame and ``pose`` goals: tool poses against the closed form and
a float64 DH product, the orientation error against float64 NumPy, the
729 goal reaching indices, the success rule and the combined distance."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import pose_env

from dmarl_jax.core import goals, observations, robots
from dmarl_jax.core.env import EnvState
from dmarl_jax.core.kinematics import (
    end_effector_position,
    forward_kinematics,
    link_transforms,
    pose_from_trig,
    pose_single,
    position_single,
)

TOOL = (0.0, 0.0, 0.1)


def _puma_tool(tool=TOOL):
    return robots.with_tool(robots.puma560(), tool)


def _dh64(robot, q, tool=None):
    """float64 T_0_J (times the tool's translation) by 4x4 products."""
    T = np.eye(4)
    for i in range(robot.n_joints):
        th = float(robot.theta[i]) + float(q[i])
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(float(robot.alpha[i])), np.sin(float(robot.alpha[i]))
        a, d = float(robot.a[i]), float(robot.d[i])
        T = T @ np.array(
            [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]]
        )
    if tool is not None:
        Tt = np.eye(4)
        Tt[:3, 3] = tool
        T = T @ Tt
    return T


def _rot(axis, angle):
    """float64 rotation by ``angle`` about a unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


# Closed-form tool poses of the PUMA 560 with the tool 0.1 m along z_6. At
# q = 0 every theta is 0, so R_06 = Rx(sum alpha) = I and the tool sits 0.1 m
# above the wrist centre (0.4521, -0.15005, 1.1036). q5 = pi/2 turns the
# wrist by Rx(pi/2) Rz(pi/2) Rx(-pi/2) = Ry(-pi/2): z_6 points along -x.
# q1 = pi/2 turns the whole arm by Rz(pi/2).
HAND_POSES = {
    "home": (np.zeros(6), np.eye(3), (0.4521, -0.15005, 1.2036)),
    "wrist_bent": (np.array([0, 0, 0, 0, np.pi / 2, 0]), _rot([0, 1, 0], -np.pi / 2), (0.3521, -0.15005, 1.1036)),
    "waist_turned": (np.array([np.pi / 2, 0, 0, 0, 0, 0]), _rot([0, 0, 1], np.pi / 2), (0.15005, 0.4521, 1.2036)),
}


@pytest.mark.parametrize("name", list(HAND_POSES))
def test_tool_pose_matches_the_closed_form(name):
    q, R, p = HAND_POSES[name]
    robot = _puma_tool()
    T = np.asarray(forward_kinematics(robot, jnp.asarray(q, jnp.float32)), np.float64)
    np.testing.assert_allclose(T[:3, 3], p, atol=1e-5)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-5)
    rot, pos = pose_single(robot, jnp.asarray(q, jnp.float32))
    np.testing.assert_allclose(np.asarray(pos), p, atol=1e-5)
    np.testing.assert_allclose(np.asarray(rot), R, atol=1e-5)
    np.testing.assert_allclose(np.asarray(position_single(robot, jnp.asarray(q, jnp.float32))), p, atol=1e-5)


def test_every_tool_kinematics_agrees_with_a_float64_dh_product():
    rng = np.random.default_rng(3)
    tool = (0.03, -0.02, 0.12)
    cases = [
        (_puma_tool(tool), rng.uniform(-2, 2, (16, 6))),
        (
            robots.with_tool(
                robots.dh(
                    a=[0.4, 0.3, 0.0],
                    alpha=[0.5, -1.2, 0.3],
                    d=[0.2, 0.1, 0.05],
                    theta=[0.1, 0.0, -0.2],
                    joint_types="RRR",
                ),
                tool,
            ),
            rng.uniform(-3, 3, (16, 3)),
        ),
    ]
    for robot, qs in cases:
        q = jnp.asarray(qs, jnp.float32)
        want = np.stack([_dh64(robot, np.asarray(x, np.float64), tool) for x in np.asarray(q)])
        T = np.asarray(forward_kinematics(robot, q))
        np.testing.assert_allclose(T, want, atol=1e-5)
        np.testing.assert_allclose(np.asarray(end_effector_position(robot, q)), want[:, :3, 3], atol=1e-5)
        frames = np.asarray(link_transforms(robot, q))
        assert frames.shape == (len(qs), robot.n_joints + 1, 4, 4)
        np.testing.assert_allclose(frames[:, -1], want, atol=1e-5)
        # The frame before the tool is the last link's: no tool there.
        no_tool = np.stack([_dh64(robot, np.asarray(x, np.float64)) for x in np.asarray(q)])
        np.testing.assert_allclose(frames[:, -2], no_tool, atol=1e-5)
        theta = jax.vmap(lambda x: robot.theta + x)(q)
        rot, pos = jax.vmap(lambda c, s: pose_from_trig(robot, c, s, robot.d))(jnp.cos(theta), jnp.sin(theta))
        np.testing.assert_allclose(np.asarray(rot), want[:, :3, :3], atol=1e-5)
        np.testing.assert_allclose(np.asarray(pos), want[:, :3, 3], atol=1e-5)


def test_a_robot_without_a_tool_keeps_its_kinematics_bit_for_bit():
    """with_tool(robot, None) is the robot itself, and its kinematics are
    those of the tool-less table, entry for entry."""
    r = robots.puma560()
    assert r.tool is None and robots.with_tool(_puma_tool(), None).tool is None
    q = jnp.asarray(np.random.default_rng(0).uniform(-2, 2, (8, 6)), jnp.float32)
    assert np.asarray(link_transforms(r, q)).shape == (8, 6, 4, 4)
    rot, pos = jax.vmap(lambda x: pose_single(r, x))(q)
    np.testing.assert_array_equal(np.asarray(pos), np.asarray(end_effector_position(r, q)))
    # A zero tool lands on the last frame's origin.
    z = robots.with_tool(r, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(np.asarray(end_effector_position(z, q)), np.asarray(pos), atol=1e-6)
    assert robots.reach_bound(_puma_tool()) == pytest.approx(robots.reach_bound(r) + 0.1)


@pytest.mark.parametrize("bad", [(0.0, 0.1), (0.0, 0.0, 0.1, 0.0), (0.0, np.nan, 0.0)])
def test_with_tool_refuses_anything_but_three_finite_numbers(bad):
    with pytest.raises(ValueError, match="tool must be three finite numbers"):
        robots.with_tool(robots.puma560(), bad)


def test_orientation_error_matches_float64_numpy():
    rng = np.random.default_rng(7)
    for angle in [0.0, 1e-4, 0.3, 1.0, 2.0, 3.0, np.pi - 1e-3]:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R_tool = _rot(rng.normal(size=3), rng.uniform(0, np.pi))
        R_goal = _rot(axis, angle) @ R_tool  # the goal is R_tool turned by angle about axis
        a, e = goals.orientation_error(jnp.asarray(R_tool, jnp.float32), jnp.asarray(R_goal, jnp.float32))
        # float64 NumPy: arccos of the trace, and the rotation vector.
        want = np.arccos(np.clip((np.trace(R_tool.T @ R_goal) - 1) / 2, -1, 1))
        assert float(a) == pytest.approx(want, abs=2e-3 if angle > 3 else 1e-5)
        assert float(a) == pytest.approx(angle, abs=2e-3 if angle > 3 else 1e-5)
        # The rotation vector in the tool frame: R_tool^T (angle axis).
        np.testing.assert_allclose(np.asarray(e), angle * R_tool.T @ axis, atol=2e-3 if angle > 3 else 1e-5)


def test_pose_error_combines_position_and_angle():
    R = _rot([0, 0, 1], 0.5)
    goal = jnp.asarray(np.concatenate([[1.0, 2.0, 3.0], R.reshape(9)]), jnp.float32)
    err = goals.pose_error(goal, jnp.eye(3), jnp.asarray([1.0, 2.0, 2.7]), jnp.float32(0.2))
    assert float(err.position) == pytest.approx(0.3, abs=1e-6)
    assert float(err.angle) == pytest.approx(0.5, abs=1e-6)
    assert float(err.distance) == pytest.approx(np.hypot(0.3, 0.2 * 0.5), abs=1e-6)
    np.testing.assert_allclose(np.asarray(err.rotation), [0, 0, 0.5], atol=1e-6)
    # In the tool frame: a tool turned by pi/2 about x has its y axis along
    # the base's z, so the goal's turn about the base's z is one about its y.
    tool = jnp.asarray(np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), jnp.float32)
    goal2 = jnp.asarray(np.concatenate([[0, 0, 0], (R @ np.asarray(tool)).reshape(9)]), jnp.float32)
    err2 = goals.pose_error(goal2, tool, jnp.zeros(3), jnp.float32(0.2))
    np.testing.assert_allclose(np.asarray(err2.rotation), [0, 0.5, 0], atol=1e-6)


def test_pose_goal_index_signs_with_the_dead_zone():
    """729 indices: the position's sign index times 27 plus the rotation
    vector's (scaled by angle_scale, banded by the same dead zone)."""
    pos, goal = jnp.zeros(3), jnp.asarray([0.5, -0.5, 0.0])
    # rho e = (0.2, -0.05, 0) with rho 0.1: +, zero band (|-0.05| < 0.1), zero.
    rot = jnp.asarray([2.0, -0.5, 0.0])
    g = int(observations.pose_goal_index(pos, goal, rot, 0.1, 0.1))
    assert g == (2 * 9 + 0 * 3 + 1) * 27 + (2 * 9 + 1 * 3 + 1)
    # No dead zone: every nonzero component counts.
    g0 = int(observations.pose_goal_index(pos, goal, rot, 0.0, 0.1))
    assert g0 == (2 * 9 + 0 * 3 + 1) * 27 + (2 * 9 + 0 * 3 + 1)
    assert observations.n_goal_indices("pose") == 729 and observations.n_goal_indices("joints") == 27


def test_pose_goals_are_tool_poses_of_the_joint_box():
    env, p = pose_env()
    assert env.spec.goal_size == 12 and env.spec.n_goal_uniforms == 6 and env.spec.n_states == 729
    u = jnp.asarray([0.1, 0.9, 0.5, 0.3, 0.7, 0.2], jnp.float32)
    goal = np.asarray(env.sample_goal(u, p))
    q = np.asarray(p.goal_q_low + u * (p.goal_q_high - p.goal_q_low), np.float64)
    T = _dh64(p.robot, q, TOOL)
    np.testing.assert_allclose(goal[:3], T[:3, 3], atol=1e-5)
    np.testing.assert_allclose(goal[3:].reshape(3, 3), T[:3, :3], atol=1e-5)


@pytest.mark.parametrize("kinematics", ["exact", "rotated"])
def test_success_needs_both_the_position_and_the_angle(kinematics):
    """At the goal's own configuration: reached. The wrist turned by more
    than the angle tolerance (q6 about the tool's z: the tool point does not
    move): the position is within tolerance, the angle is not."""
    env, p = pose_env(kinematics=kinematics)
    q = jnp.asarray([0.2, -0.3, 0.4, 0.1, 0.5, -0.2], jnp.float32)
    goal = goals.pose_goal(p.robot, q)

    def evaluate(x):
        st = EnvState(q=x, goal=goal, t=jnp.int32(1))
        if env.rotated:
            st = st._replace(trig=jnp.stack([jnp.cos(x), jnp.sin(x)], -1))
        return env.evaluate(st, p)

    at = evaluate(q)
    assert bool(at.terminated) and float(at.pose.angle) < 1e-3 and float(at.pose.position) < 1e-5
    turned = evaluate(q.at[5].add(0.15))
    assert float(turned.pose.position) < 1e-5
    assert float(turned.pose.angle) == pytest.approx(0.15, abs=1e-4)
    assert not bool(turned.terminated)
    assert float(turned.distance) == pytest.approx(0.1 * 0.15, abs=1e-5)
    within = evaluate(q.at[5].add(0.08))
    assert bool(within.terminated)
    moved = evaluate(q.at[1].add(0.1))  # the shoulder moves the tool point
    assert float(moved.pose.position) > 0.02 and not bool(moved.terminated)
    # Reward of the continuous kind at the combined distance: -d^2 (beta 1, n 2).
    assert float(moved.reward) == pytest.approx(-(float(moved.distance) ** 2), rel=1e-5)
    _, _, _, _, info = env.step_env(None, EnvState(q=q, goal=goal, t=jnp.int32(0)), jnp.ones(6, jnp.int32), p)
    assert set(info) == {"pos", "distance", "position_distance", "angle", "truncated"}


def test_pose_env_observation_spaces():
    env, p = pose_env(n_bins=3)
    assert env.observation_space(p).nvec.tolist() == [729 * 3] * 6
    obs, st = env.reset(jax.random.key(0), p)
    assert st.goal.shape == (12,) and obs.shape == (6,) and int(obs.max()) < 729 * 3
    env, p = pose_env(observation="continuous")
    obs, st = env.reset(jax.random.key(0), p)
    assert obs.shape == env.observation_space(p).shape == (2 * 6 + 15,)
