"""The envs' ``rgb_array`` frames: shape and dtype, and the goal, the tool
and a link at the pixels an orthographic projection computed here by hand
puts them (the tool's position from the env's own info, not the renderer's
kinematics); the vector env's frame per lane."""

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from dmarl_jax.core.robots import reach_bound
from dmarl_jax.interop import render
from dmarl_jax.interop.gymnasium_env import ReachGymEnv, ReachVectorEnv


def _pixel(x, y, half, size=256):
    """(row, column) of the point (x, y) in a view of [-half, half]^2, y up."""
    return int(np.rint((half - y) / (2 * half) * (size - 1))), int(np.rint((x + half) / (2 * half) * (size - 1)))


def test_a_planar_frame_has_the_goal_the_tool_and_the_links_where_projected():
    env = ReachGymEnv("paper_planar", render_mode="rgb_array")
    _, info = env.reset(seed=0, options={"goal": [-10.0, 12.0, 0.0]})
    img = env.render()
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    half = 1.1 * (8.625 + 8.625 + 6.125)  # the paper's link lengths
    np.testing.assert_array_equal(img[_pixel(-10.0, 12.0, half)], render.GOAL)
    x, y, _ = info["pos"]
    assert abs(x - 23.375) < 1e-3 and abs(y) < 1e-3  # the home pose, stretched along x
    np.testing.assert_array_equal(img[_pixel(x, y, half)], render.TOOL)
    np.testing.assert_array_equal(img[_pixel(8.625 / 2, 0.0, half)], render.LINK)  # the first link
    np.testing.assert_array_equal(img[_pixel(-20.0, -20.0, half)], render.BACKGROUND)
    for _ in range(20):
        _, _, _, _, info = env.step(np.asarray([4, 4, 4]))
    img = env.render()
    np.testing.assert_array_equal(img[_pixel(*info["pos"][:2], half)], render.TOOL)


def test_a_3d_arm_has_a_side_view_with_the_goal_and_the_tool_at_their_height():
    env = ReachGymEnv("puma560", render_mode="rgb_array")
    goal = np.asarray([-0.3, 0.4, -0.2])
    _, info = env.reset(seed=0, options={"goal": goal})
    img = env.render()
    assert img.shape == (256, 512, 3) and img.dtype == np.uint8
    half = 1.1 * reach_bound(env.env_params.robot)
    top, side = img[:, :256], img[:, 256:]
    np.testing.assert_array_equal(top[_pixel(goal[0], goal[1], half)], render.GOAL)
    np.testing.assert_array_equal(side[_pixel(goal[0], goal[2], half)], render.GOAL)
    x, y, z = info["pos"]
    np.testing.assert_array_equal(top[_pixel(x, y, half)], render.TOOL)
    np.testing.assert_array_equal(side[_pixel(x, z, half)], render.TOOL)


def test_the_vector_env_renders_one_frame_per_lane():
    venv = ReachVectorEnv("paper_planar", num_envs=3, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="reset"):
        venv.render()
    venv.reset(seed=0)
    obs, _, _, _, infos = venv.step(np.asarray([[0, 1, 2], [4, 4, 4], [2, 0, 3]]))
    frames = venv.render()
    assert isinstance(frames, tuple) and len(frames) == 3
    half = 1.1 * 23.375
    for lane, frame in enumerate(frames):
        assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
        np.testing.assert_array_equal(frame[_pixel(*infos["pos"][lane, :2], half)], render.TOOL)
    assert ReachVectorEnv("paper_planar", num_envs=2).render() is None
    with pytest.raises(ValueError, match="render_mode"):
        ReachVectorEnv("paper_planar", num_envs=2, render_mode="human")
