"""The GIF of the arm following consecutive goals, planar and SCARA."""

import numpy as np
import pytest
from figure_inputs import tiny_cfg
from PIL import Image

from dmarl_jax import config as C
from dmarl_jax.report import animation


@pytest.mark.parametrize("robot_name", ["planar_3link", "scara"])
def test_animate_arm_gif(tmp_path, robot_name):
    robot = C.make_robot(tiny_cfg(robot_name))
    J = robot.n_joints
    paths = np.full((2, 6, J), np.nan, np.float32)
    paths[0, :4] = np.asarray(robot.home) + np.linspace(0, 0.5, 4)[:, None] * (np.arange(J) < 3)
    paths[1, :6] = paths[0, 3] + np.linspace(0, 0.5, 6)[:, None] * (np.arange(J) < 3)
    goals = np.asarray([[15.0, 5.0, 0.0], [10.0, 12.0, 0.0]], np.float32)
    out = animation.animate_arm(robot, paths, goals, tmp_path / "arm.gif", tolerance=1.0, max_frames=5, dpi=40)
    data = out.read_bytes()
    assert data[:6] in (b"GIF87a", b"GIF89a") and len(data) > 500
    with Image.open(out) as im:
        assert im.n_frames == 5


def test_animate_arm_refuses_empty_paths(tmp_path):
    robot = C.make_robot(tiny_cfg())
    with pytest.raises(ValueError, match="every path is empty"):
        animation.animate_arm(
            robot, np.full((1, 3, 3), np.nan, np.float32), np.zeros((1, 3), np.float32), tmp_path / "arm.gif"
        )
