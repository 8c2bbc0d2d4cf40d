"""The arm as an RGB image for the Gymnasium env's ``render_mode="rgb_array"``
(matplotlib's Agg canvas, no pyplot)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from dmarl_jax.core.kinematics import link_transforms
from dmarl_jax.core.robots import reach_bound


def arm_image(robot, q: np.ndarray, goal: np.ndarray, tolerance: float, title: str) -> np.ndarray:
    """[H, W, 3] uint8: the arm and the goal from above (x, y), and from the
    side (x, z) for a non-planar arm."""
    origins = np.asarray(link_transforms(robot, jnp.asarray(q, jnp.float32)))[:, :3, 3]
    pts = np.concatenate([np.zeros((1, 3)), origins], axis=0)
    planar = bool(np.all(np.asarray(robot.alpha) == 0) and not np.any(np.asarray(robot.prismatic)))
    views = [(0, 1, "x", "y")] if planar else [(0, 1, "x", "y"), (0, 2, "x", "z")]
    fig = Figure(figsize=(3.2 * len(views), 3.2), dpi=80, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    reach = 1.1 * max(reach_bound(robot), 1e-6)
    for n, (i, j, xi, xj) in enumerate(views):
        ax = fig.add_subplot(1, len(views), n + 1)
        ax.plot(pts[:, i], pts[:, j], "-o", color="black", lw=2, ms=3)
        ax.plot([goal[i]], [goal[j]], "*", color="tab:red", ms=12)
        if n == 0:
            ax.add_patch(_goal_circle((goal[i], goal[j]), tolerance))
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.set_xlabel(xi)
        ax.set_ylabel(xj)
    fig.suptitle(title)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _goal_circle(center, radius):
    return Circle(center, radius, fill=False, color="tab:red", lw=1)
