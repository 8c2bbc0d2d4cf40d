"""Tool-frame forward kinematics against roboticstoolbox-python (the ``test``
extra installs it; the test is skipped where it is missing).

The reference is an rtb ``DHRobot`` built from our own PUMA 560 table
(:data:`dmarl_jax.core.robots.PUMA560_DH`) with the same tool. Of rtb's
models, ``models.DH.Puma560`` is the one with our table: the same a, alpha,
d2..d6, zero offsets and the same joint limits, but d1 = 0.67183 m where
ours is 0.6718 m, so its poses are ours shifted by 3e-5 m along the base's
z axis (checked below).
"""

import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax.core import robots
from dmarl_jax.core.kinematics import forward_kinematics

rtb = pytest.importorskip("roboticstoolbox")
SE3 = pytest.importorskip("spatialmath").SE3

TOOL = (0.02, -0.01, 0.1)


def _rtb_puma(tool):
    t = robots.PUMA560_DH
    links = [rtb.RevoluteDH(d=d, a=a, alpha=al) for d, a, al in zip(t["d"], t["a"], t["alpha"])]
    return rtb.DHRobot(links, name="ours", tool=SE3(*tool))


def _configs(n=32, seed=11):
    lim = np.radians(np.asarray(robots.PUMA560_LIMITS_DEG))
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], (n, 6)).astype(np.float32)


def test_puma_tool_poses_agree_with_an_rtb_dhrobot_of_our_table():
    q = _configs()
    ours = np.asarray(forward_kinematics(robots.with_tool(robots.puma560(), TOOL), jnp.asarray(q)), np.float64)
    ref = _rtb_puma(TOOL)
    for x, T in zip(q.astype(np.float64), ours):
        want = ref.fkine(x).A
        np.testing.assert_allclose(T[:3, 3], want[:3, 3], atol=1e-5)
        np.testing.assert_allclose(T[:3, :3], want[:3, :3], atol=1e-5)


def test_a_dh_robot_with_a_tool_agrees_with_rtb():
    a, alpha, d, theta = [0.3, 0.25, 0.0, 0.1], [0.4, -1.1, 0.7, 0.0], [0.2, 0.0, 0.15, 0.05], [0.0, 0.3, -0.2, 0.1]
    robot = robots.with_tool(robots.dh(a=a, alpha=alpha, d=d, theta=theta, joint_types="RRRR"), TOOL)
    links = [rtb.RevoluteDH(d=di, a=ai, alpha=al, offset=th) for ai, al, di, th in zip(a, alpha, d, theta)]
    ref = rtb.DHRobot(links, tool=SE3(*TOOL))
    q = np.random.default_rng(2).uniform(-3, 3, (16, 4)).astype(np.float32)
    ours = np.asarray(forward_kinematics(robot, jnp.asarray(q)), np.float64)
    for x, T in zip(q.astype(np.float64), ours):
        np.testing.assert_allclose(T[:3, :], ref.fkine(x).A[:3, :], atol=1e-5)


def test_rtbs_own_puma560_is_our_table_with_d1_0_67183():
    model = rtb.models.DH.Puma560()
    t = robots.PUMA560_DH
    np.testing.assert_allclose([link.a for link in model.links], t["a"], atol=1e-12)
    np.testing.assert_allclose([link.alpha for link in model.links], t["alpha"], atol=1e-12)
    np.testing.assert_allclose([link.d for link in model.links][1:], t["d"][1:], atol=1e-12)
    np.testing.assert_allclose([link.offset for link in model.links], 0.0, atol=1e-12)
    lim = np.radians(np.asarray(robots.PUMA560_LIMITS_DEG))
    np.testing.assert_allclose(np.asarray(model.qlim).T, lim, atol=1e-6)
    assert model.links[0].d == pytest.approx(0.67183)
    q = _configs(8)
    ours = np.asarray(forward_kinematics(robots.puma560(), jnp.asarray(q)), np.float64)
    for x, T in zip(q.astype(np.float64), ours):
        want = model.fkine(x).A
        np.testing.assert_allclose(T[:3, 3] + [0.0, 0.0, 0.67183 - 0.6718], want[:3, 3], atol=1e-5)
        np.testing.assert_allclose(T[:3, :3], want[:3, :3], atol=1e-5)
