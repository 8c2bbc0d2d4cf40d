"""The success rules on their boundaries, against the rules as the docs
write them: within the tolerance means d <= tolerance (d == tolerance is a
success, the next float32 above it is not); the authors' elbow condition is
theta_e >= 0 (exactly 0, and -0.0, succeed; the smallest negative angle
does not) and its penalty is 1 there; a pose goal's angle within
angle_tolerance means angle <= angle_tolerance."""

import jax.numpy as jnp
import numpy as np
import pytest
from builders import pose_env, tiny

from dmarl_jax.core import goals, rewards
from dmarl_jax.core.env import EnvState
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.core.rewards import RewardParams, authors
from dmarl_jax.interop import make as make_mod

F32 = np.float32
TINY = float(np.finfo(np.float32).tiny)  # the smallest normal float32, about 1.2e-38
UP = lambda x: F32(np.nextafter(F32(x), F32(np.inf)))
DOWN = lambda x: F32(np.nextafter(F32(x), F32(0)))

#: Elbow angles and whether the authors' rule (theta_e >= 0) holds there.
ELBOWS = [(0.0, True), (-0.0, True), (TINY, True), (1e-7, True), (-TINY, False), (-1e-7, False), (-0.5, False)]


def success(kind, d, tolerance, q_elbow):
    return bool(rewards.success(kind, jnp.float32(d), jnp.float32(tolerance), jnp.float32(q_elbow)))


@pytest.mark.parametrize("q_elbow, holds", ELBOWS)
def test_the_authors_success_at_an_elbow_of_exactly_zero_and_either_side(q_elbow, holds):
    assert success("authors", 0.5, 1.0, q_elbow) == holds
    assert not success("authors", 1.5, 1.0, q_elbow)  # outside the tolerance: never
    # The kinds without an elbow condition ignore the angle.
    assert success("continuous", 0.5, 1.0, q_elbow) and success("discrete", 0.5, 1.0, q_elbow)


@pytest.mark.parametrize("q_elbow, holds", ELBOWS)
def test_the_authors_elbow_penalty_is_one_exactly_where_the_elbow_condition_holds(q_elbow, holds):
    p = RewardParams(elbow_offset=jnp.float32(10.0), elbow_gain=jnp.float32(0.1))
    pen = float(authors.elbow_penalty(jnp.float32(q_elbow), p))
    # pen = 1 for theta_e >= 0, else 10 + 0.1 |theta_e in degrees|.
    want = 1.0 if holds else 10.0 + 0.1 * abs(np.degrees(q_elbow))
    assert pen == pytest.approx(want, rel=1e-6)
    # The step reward away from the goal: -(beta d^n + eps) pen, with beta 1, n 2, eps 0: -(3^2) pen.
    rp = p._replace(step_beta=jnp.float32(1.0), step_n=jnp.float32(2.0), step_eps=jnp.float32(0.0))
    r = rewards.reward("authors", jnp.float32(3.0), jnp.bool_(False), jnp.bool_(False), jnp.float32(q_elbow), rp)
    assert float(r) == pytest.approx(-9.0 * want, rel=1e-6)


def _scara_authors(tolerance=1.0):
    cfg = tiny(
        {"robot.name": "scara", "observation.joint_bins": 2, "reward.kind": "authors"},
        env={"tolerance": tolerance, "max_steps": 10},
    )
    return make_mod.env_of(cfg, "scara")


@pytest.mark.parametrize("q_elbow, holds", ELBOWS)
def test_the_scara_at_its_goal_terminates_exactly_when_its_elbow_is_at_or_above_zero(q_elbow, holds):
    """The goal where the tool is (d = 0): the elbow decides. The home pose
    (0, 0, 0, 2) has the elbow at exactly 0."""
    env, p = _scara_authors()
    q = jnp.asarray(p.robot.home).at[1].set(jnp.float32(q_elbow))
    goal = position_single(p.robot, q)
    ev = env.evaluate(EnvState(q=q, goal=goal, t=jnp.int32(3)), p)
    assert float(ev.distance) <= 1e-5
    assert bool(ev.terminated) == holds and not bool(ev.truncated)
    # Eq. (4) at the goal; elsewhere eq. (5) times 10 + 0.1 |theta_e in degrees|.
    pen = 10.0 + 0.1 * abs(np.degrees(q_elbow))
    want = rewards.goal_reward(ev.distance, p.reward) if holds else rewards.punishment(ev.distance, p.reward) * pen
    assert float(ev.reward) == pytest.approx(float(want), rel=1e-6)
    # On the step limit's own step a goal blocked by the elbow truncates instead.
    ev = env.evaluate(EnvState(q=q, goal=goal, t=jnp.int32(10)), p)
    assert bool(ev.terminated) == holds and bool(ev.truncated) == (not holds)


@pytest.mark.parametrize("kind", rewards.NAMES)
def test_every_kind_counts_a_distance_equal_to_the_tolerance_as_reached(kind):
    for tol in (1.0, 0.3, 2.5e-3):
        assert success(kind, tol, tol, 0.0)
        assert success(kind, DOWN(tol), tol, 0.0)
        assert not success(kind, UP(tol), tol, 0.0)
    assert success(kind, 0.0, 0.0, 0.0) and not success(kind, TINY, 0.0, 0.0)


@pytest.mark.parametrize("kind", ["continuous", "authors"])
def test_the_env_terminates_at_a_distance_equal_to_its_tolerance(kind):
    """evaluate's own distance d as the tolerance: reached; the float32
    below d: not reached (and truncated on the limit's step)."""
    env, p = _scara_authors() if kind == "authors" else make_mod.env_of(tiny(env={"max_steps": 10}), "tiny")
    q = jnp.asarray(p.robot.home).at[0].add(0.2)
    st = EnvState(q=q, goal=position_single(p.robot, q) + jnp.asarray([1.5, -0.7, 0.0]), t=jnp.int32(10))
    d = F32(env.evaluate(st, p).distance)
    assert 1.6 < d < 1.7
    at = env.evaluate(st, p._replace(tolerance=jnp.float32(d)))
    assert bool(at.terminated) and not bool(at.truncated)
    below = env.evaluate(st, p._replace(tolerance=jnp.float32(DOWN(d))))
    assert not bool(below.terminated) and bool(below.truncated)


def test_a_pose_goal_counts_an_angle_equal_to_the_angle_tolerance_as_reached():
    """The wrist turned about the tool's axis (the tool point stays): the
    angle a evaluate measures as angle_tolerance is reached, the float32
    below it is not; the position's tolerance likewise."""
    env, p = pose_env(max_steps=10)
    q = jnp.asarray([0.2, -0.3, 0.4, 0.1, 0.5, -0.2], jnp.float32)
    goal = goals.pose_goal(p.robot, q)
    st = EnvState(q=q.at[5].add(0.08), goal=goal, t=jnp.int32(10))
    err = env.evaluate(st, p).pose
    a, d_pos = F32(err.angle), F32(err.position)
    assert a == pytest.approx(0.08, abs=1e-4) and d_pos < 0.02
    at = env.evaluate(st, p._replace(angle_tolerance=jnp.float32(a)))
    assert bool(at.terminated) and not bool(at.truncated)
    below = env.evaluate(st, p._replace(angle_tolerance=jnp.float32(DOWN(a))))
    assert not bool(below.terminated) and bool(below.truncated)
    # The position: the tool moved off its goal point by the shoulder, the angle well within.
    st = EnvState(q=q.at[1].add(0.01), goal=goal, t=jnp.int32(3))
    err = env.evaluate(st, p).pose
    d_pos = F32(err.position)
    loose = p._replace(angle_tolerance=jnp.float32(1.0))
    assert bool(env.evaluate(st, loose._replace(tolerance=jnp.float32(d_pos))).terminated)
    assert not bool(env.evaluate(st, loose._replace(tolerance=jnp.float32(DOWN(d_pos)))).terminated)
