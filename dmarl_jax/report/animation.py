"""A GIF of the arm following consecutive goals: each frame the arm at one
step, its end effector's path since the episode began, and the goal (with
its tolerance circle on a planar arm)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

# mpl_toolkits ships without a py.typed marker (matplotlib's own stubs name its Axes3D).
from mpl_toolkits.mplot3d import Axes3D  # type: ignore[import-untyped]

from dmarl_jax.core import kinematics
from dmarl_jax.core.robots import Robot
from dmarl_jax.report.arms import arm_points, is_planar, scale, valid_rows


def animate_arm(
    robot: Robot,
    paths,
    goals,
    out_path,
    *,
    tolerance: float | None = None,
    max_frames: int = 120,
    fps: int = 15,
    title: str | None = None,
    dpi: int = 60,
) -> Path:
    """Writes a GIF of the arm following consecutive goals (Pillow writer).

    Args:
      robot: the chain.
      paths: [N, L, J] joint paths, NaN after each episode's end (e.g.
        :meth:`dmarl_jax.engine.controller.Controller.follow` with ``record=True``).
      goals: [N, 3] positions, or [N, 12] pose goals (their positions
        are drawn).
      out_path: the .gif to write.
      tolerance: success radius, drawn around the goal in 2D.
      max_frames: frames are subsampled evenly down to this many.
      fps: frames per second.
      dpi: resolution (small keeps the file small).

    Returns:
      the path written.
    """
    paths = np.asarray(paths, np.float32)
    goals = np.asarray(goals, np.float32)[:, :3]
    seq = [(i, q) for i, p in enumerate(paths) for q in valid_rows(p)]
    if not seq:
        raise ValueError("animate_arm: every path is empty")
    pick = np.unique(np.linspace(0, len(seq) - 1, min(max_frames, len(seq))).round().astype(int))
    frames = [seq[k] for k in pick]
    q_all = np.stack([q for _, q in seq])
    ee_all = np.asarray(kinematics.end_effector_position(robot, q_all))
    pts_all = arm_points(robot, q_all)
    planar = is_planar(robot)
    fig = Figure(figsize=(4.5, 4.5), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot() if planar else fig.add_subplot(projection="3d")
    bounds = np.concatenate([pts_all.reshape(-1, 3), goals])
    pad = 2.0 * scale(robot)
    lo, hi = bounds.min(axis=0) - pad, bounds.max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if planar:
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    else:
        assert isinstance(ax, Axes3D)  # projection="3d"
        ax.set_zlim(lo[2], hi[2])
        ax.set_zlabel("z")
        ax.view_init(elev=30, azim=-65)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if title:
        ax.set_title(title, fontsize=9)
    proj = (lambda a: (a[:, 0], a[:, 1])) if planar else (lambda a: (a[:, 0], a[:, 1], a[:, 2]))
    (arm,) = ax.plot(*proj(pts_all[0]), "-o", color="black", lw=3, ms=4)
    (trail,) = ax.plot(*proj(ee_all[:1]), "-", color="tab:blue", lw=1)
    (goal_mark,) = ax.plot(*proj(goals[:1]), "*", color="tab:red", ms=14, mec="black")
    circle = None
    if planar and tolerance:
        circle = ax.add_patch(Circle(goals[0, :2], tolerance, fill=False, color="tab:red", ls="--"))
    starts: dict[int, int] = {}
    for k, (i, _) in enumerate(seq):
        starts.setdefault(i, k)

    def update(f):
        i, _ = frames[f]
        k = int(pick[f])
        seg = ee_all[starts[i] : k + 1]
        if planar:
            arm.set_data(*proj(pts_all[k]))
            trail.set_data(*proj(seg))
            goal_mark.set_data([goals[i, 0]], [goals[i, 1]])
            if circle is not None:
                circle.center = tuple(goals[i, :2])
        else:
            arm.set_data_3d(*proj(pts_all[k]))
            trail.set_data_3d(*proj(seg))
            goal_mark.set_data_3d([goals[i, 0]], [goals[i, 1]], [goals[i, 2]])
        ax.set_xlabel(f"x   (goal {i + 1}/{len(goals)}, step {k - starts[i]})")
        return arm, trail, goal_mark

    anim = FuncAnimation(fig, update, frames=len(frames), interval=1000 // fps, blit=False)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(out_path, writer=PillowWriter(fps=fps), dpi=dpi)
    return out_path
