"""The arm: its joints' positions at a pose, and the end-effector paths of
consecutive episodes drawn with the arm at the start and at each episode's
end, on a 2D Axes for a planar arm and a 3D one otherwise (paper Figs. 8
and 10)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from dmarl_jax.core import kinematics, robots
from dmarl_jax.core.robots import Robot
from dmarl_jax.report.style import COLORS


def is_planar(robot: Robot) -> bool:
    """True when every joint is revolute about parallel z axes (no twist, no
    prismatic joint): the arm lives in the plane z = const."""
    return bool(np.all(np.asarray(robot.alpha) == 0) and not np.any(np.asarray(robot.prismatic)))


def arm_points(robot: Robot, q) -> np.ndarray:
    """[..., J + 1, 3] the base and every frame origin T_0_i, i = 1..J: the
    polyline that draws the arm at pose q [..., J]."""
    q = np.asarray(q, np.float32)
    origins = np.asarray(kinematics.link_transforms(robot, q))[..., :3, 3]
    base = np.zeros(q.shape[:-1] + (1, 3), origins.dtype)
    return np.concatenate([base, origins], axis=-2)


def valid_rows(path: np.ndarray) -> np.ndarray:
    """The rows of a [L, J] path before its NaN padding."""
    ok = ~np.any(np.isnan(path), axis=-1)
    return path[ok]


def _draw_arm(ax, pts: np.ndarray, planar: bool, *, color="black", alpha=1.0, pedestal=0.0, label=None):
    if planar:
        ax.plot(
            pts[:, 0], pts[:, 1], "-", color=color, lw=3, alpha=alpha, solid_capstyle="round", label=label, zorder=3
        )
        ax.plot(pts[:-1, 0], pts[:-1, 1], "o", color="white", mec=color, ms=5, alpha=alpha, zorder=4)
        return
    if pedestal:
        # The SCARA column from the floor to the shoulder (drawn for scale; not in the DH chain).
        ax.plot([0, 0], [0, 0], [pedestal, pts[0, 2]], "-", color="dimgray", lw=6, alpha=alpha)
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color=color, lw=3, alpha=alpha, label=label)
    ax.plot(pts[:-1, 0], pts[:-1, 1], pts[:-1, 2], "o", color="white", mec=color, ms=4, alpha=alpha)


def scale(robot: Robot) -> float:
    """The unit of a drawing's margins, in proportion to the arm's reach
    (:func:`dmarl_jax.core.robots.reach_bound`): 1 on the paper's 40-unit
    SCARA."""
    return max(robots.reach_bound(robot), 1e-6) / 40.0


def planar_reach(robot: Robot) -> float:
    """The radius of a planar arm's workspace in its plane: the reach bound
    of the chain without its offsets d, which lie along z, out of the
    plane."""
    return robots.reach_bound(robot._replace(d=jnp.zeros(jnp.shape(robot.d), jnp.float32)))


def arm_trace(
    ax,
    robot: Robot,
    trace_q,
    trace_goal,
    *,
    tolerance: float | None = None,
    success=None,
    title: str | None = None,
    legend: str | None = "best",
    view: tuple[float, float] = (50.0, -100.0),
):
    """End-effector paths of consecutive episodes with the arm drawn, as the
    paper's Figs. 8 (planar, 2D Axes) and 10 (SCARA, 3D Axes).

    The arm is drawn at the start of the first episode (faded) and at the end
    of every episode; each goal is a numbered star, with its tolerance
    circle in 2D.

    Args:
      ax: a 2D Axes for a planar robot (:func:`is_planar`), otherwise an
        Axes with ``projection="3d"``.
      robot: the chain.
      trace_q: [T, L, J] joint paths, NaN after each episode's end.
      trace_goal: [T, 3] goals.
      tolerance: success radius, drawn around each goal in 2D.
      success: [T] bool, to say in the legend which goals were reached.
      title: Axes title.
      legend: legend location inside the Axes, or None for no legend (the
        caller may draw a figure legend from ``ax.get_legend_handles_labels()``).
      view: (elevation, azimuth) in degrees of a 3D Axes.

    Returns:
      ax.
    """
    planar = is_planar(robot)
    trace_q = np.asarray(trace_q, np.float32)
    trace_goal = np.asarray(trace_goal, np.float32)
    paths = [valid_rows(p) for p in trace_q]
    ends = [p[-1] if len(p) else None for p in paths]
    all_pts = [arm_points(robot, p[0]) for p in paths[:1] if len(p)]
    all_pts += [arm_points(robot, e) for e in ends if e is not None]
    pedestal = 0.0
    unit = scale(robot)
    if not planar:
        zs = np.concatenate([p[:, 2] for p in all_pts] + [trace_goal[:, 2]])
        pedestal = float(zs.min()) - 0.25 * max(unit, float(np.ptp(zs)) + 4.0 * unit)
    ee_all: list[np.ndarray] = []
    if paths and len(paths[0]):
        _draw_arm(
            ax,
            arm_points(robot, paths[0][0]),
            planar,
            color="gray",
            alpha=0.45,
            pedestal=pedestal,
            label="arm at the start",
        )
    for i, (path, goal) in enumerate(zip(paths, trace_goal)):
        c = COLORS[i % len(COLORS)]
        if not len(path):
            continue
        ee = np.asarray(kinematics.end_effector_position(robot, path))
        n_steps = len(path) - 1
        if success is None:
            label = f"goal {i + 1}: {n_steps} steps"
        elif bool(success[i]):
            label = f"goal {i + 1}: reached in {n_steps} steps"
        else:
            label = f"goal {i + 1}: not reached ({n_steps} steps)"
        ee_all.append(ee)
        if planar:
            ax.plot(ee[:, 0], ee[:, 1], "-", color=c, lw=1.2, label=label, zorder=2)
            ax.plot(*goal[:2], "*", color=c, ms=14, mec="black", mew=0.6, zorder=5)
            ax.annotate(str(i + 1), goal[:2], xytext=(5, 5), textcoords="offset points", fontsize=9)
            if tolerance:
                ax.add_patch(Circle(goal[:2], tolerance, fill=False, color=c, lw=0.8, ls="--"))
        else:
            ax.plot(ee[:, 0], ee[:, 1], ee[:, 2], "-", color=c, lw=1.2, label=label)
            ax.plot([goal[0]], [goal[1]], [goal[2]], "*", color=c, ms=14, mec="black", mew=0.6)
            ax.text(goal[0], goal[1], goal[2] + 0.3 * unit, str(i + 1), fontsize=9)
        _draw_arm(ax, arm_points(robot, path[-1]), planar, color=c, alpha=0.9, pedestal=pedestal)
    if planar:
        ax.add_patch(Circle((0, 0), planar_reach(robot), fill=False, color="lightgray", lw=0.8, ls=":"))
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        pts = np.concatenate([p[:, :2] for p in all_pts + ee_all] + [trace_goal[:, :2]])
        lo, hi = pts.min(axis=0) - 2, pts.max(axis=0) + 2
        ax.set_xlim(min(lo[0], -2), hi[0])
        ax.set_ylim(min(lo[1], -2), hi[1])
        ax.grid(alpha=0.3)
    else:
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        pts = np.concatenate(all_pts + ee_all + [trace_goal])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ax.set_xlim(min(lo[0], 0) - 2 * unit, hi[0] + 2 * unit)
        ax.set_ylim(min(lo[1], 0) - 2 * unit, hi[1] + 2 * unit)
        ax.set_zlim(pedestal, max(hi[2], 0) + unit)
        span = np.array([hi[0] - min(lo[0], 0) + 4 * unit, hi[1] - min(lo[1], 0) + 4 * unit, 0.0])
        span[2] = max(hi[2], 0) + unit - pedestal
        ax.set_box_aspect(tuple(np.maximum(span / span.max(), 0.25)))
        ax.view_init(elev=view[0], azim=view[1])
        ax.zaxis.set_major_locator(MaxNLocator(3))
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(loc=legend, fontsize="small", framealpha=0.9)
    return ax
