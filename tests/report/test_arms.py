"""The arm's points at a pose, its reach in the drawing's plane, and the
traces of consecutive episodes on a planar (2D) and a SCARA (3D) arm."""

import numpy as np
import pytest
from figure_inputs import new_ax, save_png, tiny_cfg

from dmarl_jax import config as C
from dmarl_jax.core import robots
from dmarl_jax.report import arms


def test_arm_points_planar_home_is_a_straight_line():
    robot = C.make_robot(tiny_cfg())
    pts = arms.arm_points(robot, np.zeros(3, np.float32))
    np.testing.assert_allclose(pts[:, 0], [0, 8.625, 17.25, 23.375], rtol=1e-6)
    np.testing.assert_allclose(pts[:, 1:], 0, atol=1e-6)


def test_a_planar_arms_reach_in_its_plane_leaves_out_its_offsets():
    robot = C.make_robot(tiny_cfg())
    assert arms.planar_reach(robot) == pytest.approx(23.375)
    raised = robot._replace(d=np.float32([1.0, 2.0, 0.5]))  # the offsets move the plane, not the reach in it
    assert arms.is_planar(raised) and arms.planar_reach(raised) == pytest.approx(23.375)
    assert robots.reach_bound(raised) == pytest.approx(23.375 + 3.5)
    assert arms.scale(robot) == pytest.approx(23.375 / 40)


@pytest.mark.parametrize("robot_name", ["planar_3link", "scara"])
def test_arm_trace_png(tmp_path, robot_name):
    robot = C.make_robot(tiny_cfg(robot_name))
    J = robot.n_joints
    T, L = 2, 9
    trace_q = np.full((T, L, J), np.nan, np.float32)
    home = np.asarray(robot.home)
    for t in range(T):
        n = 4 + 3 * t  # episodes of different lengths; NaN after each end
        ramp = np.linspace(0, 1, n)[:, None] * np.array([0.8, 0.5, 0.2, 0.0][:J]) * (t + 1)
        trace_q[t, :n] = home + ramp
    goals = np.asarray([[15.0, 5.0, 0.0], [10.0, 12.0, 0.0]], np.float32)
    if robot_name == "scara":
        goals[:, 2] = -2.0
    fig, ax = new_ax(None if arms.is_planar(robot) else "3d")
    assert arms.is_planar(robot) == (robot_name == "planar_3link")
    arms.arm_trace(ax, robot, trace_q, goals, tolerance=1.0, success=np.array([True, False]), title="t")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["arm at the start", "goal 1: reached in 3 steps", "goal 2: not reached (6 steps)"]
    save_png(fig, tmp_path / f"trace_{robot_name}.png")
