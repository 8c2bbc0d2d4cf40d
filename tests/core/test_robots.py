"""Robot DH tables: the paper's two robots, planar chains, and the checks
of make_robot."""

import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax.core import robots
from dmarl_jax.core.kinematics import end_effector_position


def test_paper_robots_tables():
    p = robots.planar_3link()
    np.testing.assert_array_equal(np.asarray(p.a), np.float32([8.625, 8.625, 6.125]))  # Table 1
    assert not np.any(np.asarray(p.prismatic)) and np.all(np.asarray(p.alpha) == 0)
    s = robots.scara()
    np.testing.assert_array_equal(np.asarray(s.a), np.float32([20, 20, 0, 0]))  # Table 2
    np.testing.assert_array_equal(np.asarray(s.alpha), np.float32([0, np.pi, 0, 0]))
    np.testing.assert_array_equal(np.asarray(s.prismatic), [False, False, False, True])
    np.testing.assert_array_equal(np.asarray(s.home), np.float32([0, 0, 0, 2]))
    np.testing.assert_array_equal(np.asarray(s.upper)[3], np.float32(2.0))
    # Home pose: both links along x, d4 = 2 down the flipped z axis.
    np.testing.assert_allclose(np.asarray(end_effector_position(s, s.home)), [40, 0, -2], atol=1e-5)


def test_planar_chain_defaults_and_errors():
    assert robots.planar_3link().n_joints == 3
    r = robots.planar_chain(12)
    np.testing.assert_allclose(float(r.a.sum()), sum(robots.PLANAR_3LINK_LENGTHS), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(end_effector_position(r, jnp.zeros(12))), [23.375, 0, 0], rtol=1e-5)
    assert robots.planar_chain(2, continuous=False).wrap.tolist() == [False, False]
    with pytest.raises(ValueError, match="n_links"):
        robots.planar_chain(0)
    with pytest.raises(ValueError, match="lengths"):
        robots.planar_chain(3, [1.0, 2.0])
    with pytest.raises(ValueError, match="positive"):
        robots.planar_chain(2, [1.0, -2.0])


def test_make_robot_checks_lengths_and_limits():
    ok = dict(
        theta=[0.0],
        d=[0.0],
        a=[1.0],
        alpha=[0.0],
        prismatic=[False],
        lower=[-1.0],
        upper=[1.0],
        wrap=[False],
        home=[0.0],
    )
    assert robots.make_robot(**ok).n_joints == 1
    with pytest.raises(ValueError, match="one length per joint"):
        robots.make_robot(**{**ok, "a": [1.0, 2.0]})
    with pytest.raises(ValueError, match="must not exceed"):
        robots.make_robot(**{**ok, "lower": [2.0]})


def test_puma560_closed_form_poses():
    """Positions worked out by hand from the DH rows (the tool is the wrist
    centre: frame 3's origin plus d4 along z_3):
    q = 0: T_2 T_3 carry (0, 0, 0.4318) to (0.0203 + 0.4318, 0.4318, 0.15005);
    A_1's Rx(pi/2) maps (x, y, z) to (x, -z, y), then d1 lifts it:
    (0.4521, -0.15005, 0.4318 + 0.6718 = 1.1036).
    q2 = pi/2: Rz(pi/2) turns (0.0203, 0.4318, 0.15005) into (-0.4318, 0.0203,
    0.15005), plus a2 along the new x (0, 0.4318, 0): (-0.4318, 0.4521,
    0.15005); then A_1: (-0.4318, -0.15005, 0.4521 + 0.6718 = 1.1239).
    q1 = pi/2: Rz(pi/2) of the home position (0.4521, -0.15005, 1.1036):
    (0.15005, 0.4521, 1.1036)."""
    r = robots.puma560()
    assert r.n_joints == 6 and not np.any(np.asarray(r.prismatic)) and not np.any(np.asarray(r.wrap))
    poses = {
        (0, 0, 0, 0, 0, 0): (0.4521, -0.15005, 1.1036),
        (0, np.pi / 2, 0, 0, 0, 0): (-0.4318, -0.15005, 1.1239),
        (np.pi / 2, 0, 0, 0, 0, 0): (0.15005, 0.4521, 1.1036),
    }
    for q, want in poses.items():
        np.testing.assert_allclose(np.asarray(end_effector_position(r, jnp.asarray(q, jnp.float32))), want, atol=2e-6)
    # The wrist joints 4 to 6 move no position.
    q = jnp.asarray([0.3, 0.2, -0.4, 0.0, 0.0, 0.0])
    p0 = np.asarray(end_effector_position(r, q))
    np.testing.assert_allclose(
        np.asarray(end_effector_position(r, q.at[3:].set(jnp.asarray([1.0, -0.7, 2.0])))), p0, atol=1e-6
    )
    # Limits in radians, home inside them.
    np.testing.assert_allclose(np.degrees(np.asarray(r.lower)), [-160, -45, -225, -110, -100, -266], rtol=1e-6)
    np.testing.assert_allclose(np.degrees(np.asarray(r.upper)), [160, 225, 45, 170, 100, 266], rtol=1e-6)
    assert robots.reach_bound(r) == pytest.approx(0.6718 + 0.4318 + 0.15005 + 0.0203 + 0.4318)


def test_dh_builds_any_chain_and_checks_it():
    planar = robots.dh(
        a=[8.625, 8.625, 6.125], alpha=[0, 0, 0], d=[0, 0, 0], theta=[0, 0, 0], joint_types="RRR", continuous=True
    )
    for f in planar._fields:
        np.testing.assert_array_equal(np.asarray(getattr(planar, f)), np.asarray(getattr(robots.planar_3link(), f)))
    scara = robots.dh(
        a=[20, 20, 0, 0],
        alpha=[0, np.pi, 0, 0],
        d=[0, 0, 0, 0],
        theta=[0, 0, 0, 0],
        joint_types="RRRP",
        upper=[np.pi, np.pi, np.pi, 2.0],
        lower=[-np.pi, -np.pi, -np.pi, 0.0],
        home=[0, 0, 0, 2.0],
    )
    for f in scara._fields:
        np.testing.assert_array_equal(np.asarray(getattr(scara, f)), np.asarray(getattr(robots.scara(), f)))
    # A prismatic joint's default range is [0, 1], its default home 0.
    one = robots.dh(a=[0.0], alpha=[0.0], d=[0.5], theta=[0.0], joint_types="P")
    assert np.asarray(one.upper).tolist() == [1.0] and np.asarray(one.home).tolist() == [0.0]
    with pytest.raises(ValueError, match="joint_types"):
        robots.dh(a=[1.0], alpha=[0.0], d=[0.0], theta=[0.0], joint_types="X")
    with pytest.raises(ValueError, match="within the limits"):
        robots.dh(a=[1.0], alpha=[0.0], d=[0.0], theta=[0.0], joint_types="R", home=[4.0])
