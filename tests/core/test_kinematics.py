"""Forward kinematics against closed forms (paper eqs. 6 and 7, with the
erratum of eq. 7, docs/paper_setup.md) and a float64 NumPy DH product."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpy_reference import dh_product64 as numpy_dh

from dmarl_jax.core import robots
from dmarl_jax.core.kinematics import (
    apply_joint_limits,
    end_effector_position,
    forward_kinematics,
    joint_trig,
    link_transforms,
    position_from_trig,
    position_single,
    rotate,
)

WRAPS = [pytest.param(lambda f: f, id="nojit"), pytest.param(jax.jit, id="jit")]


def eq6(q, a=robots.PLANAR_3LINK_LENGTHS):
    t1, t2, t3 = q
    c1, s1 = np.cos(t1), np.sin(t1)
    c12, s12 = np.cos(t1 + t2), np.sin(t1 + t2)
    c123, s123 = np.cos(t1 + t2 + t3), np.sin(t1 + t2 + t3)
    return np.array(
        [
            [c123, -s123, 0, a[0] * c1 + a[1] * c12 + a[2] * c123],
            [s123, c123, 0, a[0] * s1 + a[1] * s12 + a[2] * s123],
            [0, 0, 1, 0],
            [0, 0, 0, 1],
        ]
    )


def eq7_corrected(q, a1=20.0, a2=20.0):
    """Eq. (7) with the rotation's second column fixed (its printed determinant is -1)."""
    t1, t2, t3, d4 = q
    C, S = np.cos(t1 + t2 - t3), np.sin(t1 + t2 - t3)
    return np.array(
        [
            [C, S, 0, a1 * np.cos(t1) + a2 * np.cos(t1 + t2)],
            [S, -C, 0, a1 * np.sin(t1) + a2 * np.sin(t1 + t2)],
            [0, 0, -1, -d4],
            [0, 0, 0, 1],
        ]
    )


def eq7_printed(q, a1=20.0, a2=20.0):
    t1, t2, t3, d4 = q
    C, S = np.cos(t1 + t2 - t3), np.sin(t1 + t2 - t3)
    return np.array(
        [
            [C, -S, 0, a1 * np.cos(t1) + a2 * np.cos(t1 + t2)],
            [S, C, 0, a1 * np.sin(t1) + a2 * np.sin(t1 + t2)],
            [0, 0, -1, -d4],
            [0, 0, 0, 1],
        ]
    )


@pytest.mark.parametrize("wrap", WRAPS)
def test_planar_matches_eq6(wrap):
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, size=(64, 3))
    T = np.asarray(wrap(forward_kinematics)(robots.planar_3link(), jnp.asarray(q, jnp.float32)))
    ref = np.stack([eq6(x) for x in q])
    np.testing.assert_allclose(T, ref, atol=2e-5 * 24)


@pytest.mark.parametrize("wrap", WRAPS)
def test_scara_position_matches_eq7(wrap):
    rng = np.random.default_rng(1)
    q = np.concatenate([rng.uniform(-np.pi, np.pi, size=(64, 3)), rng.uniform(0, 2, size=(64, 1))], 1)
    T = np.asarray(wrap(forward_kinematics)(robots.scara(), jnp.asarray(q, jnp.float32)))
    ref = np.stack([eq7_corrected(x) for x in q])
    np.testing.assert_allclose(T[:, :3, 3], ref[:, :3, 3], atol=1e-4)
    # The rotation follows the DH product, i.e. the corrected eq. (7) ...
    np.testing.assert_allclose(T[:, :3, :3], ref[:, :3, :3], atol=1e-5)
    assert np.allclose(np.linalg.det(T[:, :3, :3]), 1.0, atol=1e-5)
    # ... and not the printed one, whose rotation has determinant -1.
    printed = np.stack([eq7_printed(x) for x in q])
    assert np.allclose(np.linalg.det(printed[:, :3, :3]), -1.0)
    assert not np.allclose(T[:, :3, :3], printed[:, :3, :3], atol=1e-2)


def test_scara_theta3_moves_no_position_and_d4_only_z():
    r = robots.scara()
    base = jnp.asarray([0.3, 0.7, 0.0, 1.0])
    p0 = np.asarray(end_effector_position(r, base))
    p3 = np.asarray(end_effector_position(r, base.at[2].set(1.2)))
    p4 = np.asarray(end_effector_position(r, base.at[3].set(0.25)))
    np.testing.assert_allclose(p0, p3, atol=1e-5)
    np.testing.assert_allclose(p0[:2], p4[:2], atol=1e-5)
    np.testing.assert_allclose(p4[2] - p0[2], 0.75, atol=1e-6)


def random_robot(rng, J):
    prismatic = rng.uniform(size=J) < 0.3
    return dict(
        theta=rng.uniform(-np.pi, np.pi, J),
        d=rng.uniform(-2, 2, J),
        a=rng.uniform(0, 5, J),
        alpha=rng.uniform(-np.pi, np.pi, J),
        prismatic=prismatic,
    )


@pytest.mark.parametrize("J", [1, 2, 5, 8])
def test_random_dh_robots_match_numpy_float64(J):
    rng = np.random.default_rng(J)
    for _ in range(5):
        f = random_robot(rng, J)
        robot = robots.make_robot(**f, lower=[-4.0] * J, upper=[4.0] * J, wrap=[False] * J, home=[0.0] * J)
        q = rng.uniform(-np.pi, np.pi, size=(7, J))
        ref = np.stack([numpy_dh(f["theta"], f["d"], f["a"], f["alpha"], f["prismatic"], x) for x in q])
        T = np.asarray(forward_kinematics(robot, jnp.asarray(q, jnp.float32)))
        np.testing.assert_allclose(T, ref, atol=1e-4 * (1 + J))
        pos = np.asarray(end_effector_position(robot, jnp.asarray(q, jnp.float32)))
        np.testing.assert_allclose(pos, ref[:, :3, 3], atol=1e-4 * (1 + J))
        frames = np.asarray(link_transforms(robot, jnp.asarray(q, jnp.float32)))
        np.testing.assert_allclose(frames[:, -1], T, atol=1e-5 * (1 + J))


def test_leading_axes_and_vmap_agree():
    r = robots.planar_chain(5)
    q = jax.random.uniform(jax.random.key(0), (2, 3, 5), minval=-3, maxval=3)
    T = forward_kinematics(r, q)
    assert T.shape == (2, 3, 4, 4)
    T2 = jax.vmap(jax.vmap(lambda x: forward_kinematics(r, x)))(q)
    np.testing.assert_array_equal(np.asarray(T), np.asarray(T2))


def test_joint_limits_clip_and_wrap():
    clipped = robots.planar_3link(continuous=False)
    wrapped = robots.planar_3link(continuous=True)
    q = jnp.asarray([3.5, -3.3, 0.5])
    np.testing.assert_allclose(np.asarray(apply_joint_limits(clipped, q)), [np.pi, -np.pi, 0.5], rtol=1e-6)
    np.testing.assert_allclose(
        np.asarray(apply_joint_limits(wrapped, q)), [3.5 - 2 * np.pi, -3.3 + 2 * np.pi, 0.5], rtol=1e-5
    )
    s = robots.scara()
    np.testing.assert_allclose(
        np.asarray(apply_joint_limits(s, jnp.asarray([4.0, 0.0, -4.0, 2.5]))), [np.pi, 0, -np.pi, 2.0], rtol=1e-6
    )


def test_rotate_joint_trig_and_position_from_trig():
    rng = np.random.default_rng(4)
    a, b = rng.uniform(-np.pi, np.pi, (2, 100)).astype(np.float32)
    pair = lambda x: np.stack([np.cos(x), np.sin(x)], -1)
    # cos and sin of a sum from those of its terms, to float32 rounding.
    np.testing.assert_allclose(
        np.asarray(rotate(jnp.asarray(pair(a)), jnp.asarray(pair(b)))),
        pair(a.astype(np.float64) + b),
        rtol=0,
        atol=3e-7,
    )
    # Turning by (1, 0) only renormalises (to rounding), and leaves the pair
    # (1, 0) of a prismatic joint's zero offset exactly as it is.
    ident = np.broadcast_to(np.float32([1.0, 0.0]), (100, 2))
    np.testing.assert_allclose(np.asarray(rotate(jnp.asarray(pair(a)), jnp.asarray(ident))), pair(a), rtol=0, atol=2e-7)
    np.testing.assert_array_equal(np.asarray(rotate(jnp.asarray(ident), jnp.asarray(ident))), ident)
    # Pairs off unit length come back to it (one Newton step): 1.01 -> 1 - 1.5e-4.
    long = rotate(jnp.asarray(1.01 * pair(a)), jnp.asarray(ident))
    np.testing.assert_allclose(np.linalg.norm(np.asarray(long), axis=-1), 1.0, atol=2e-4)
    # joint_trig is (cos, sin) of theta_i: the offset, plus q on a revolute joint
    # (SCARA: theta3 is revolute, d4 prismatic with theta_4 = 0).
    robot = robots.scara()
    q = jnp.asarray([0.3, -1.2, 2.0, 1.5])
    np.testing.assert_allclose(
        np.asarray(joint_trig(robot, q)), pair(np.float64([0.3, -1.2, 2.0, 0.0])), rtol=0, atol=1e-7
    )
    # The position from the pose's own pairs is position_single's, bit for bit.
    d = robot.d + jnp.where(robot.prismatic, q, 0.0)
    tr = joint_trig(robot, q)
    np.testing.assert_array_equal(
        np.asarray(position_from_trig(robot, tr[:, 0], tr[:, 1], d)), np.asarray(position_single(robot, q))
    )
