"""Figures: learning curves (paper Figs. 7 and 9), end-effector traces with
the arm drawn (Figs. 8 and 10), histograms of episodes to convergence, sweep
heatmaps and learning curves of a sweep's best and worst settings, and an
animation of the arm.

The Axes-level functions (:func:`learning_curve`,
:func:`compare_learning_curves`, :func:`arm_trace`,
:func:`convergence_histogram`, :func:`convergence_by_value`,
:func:`sweep_heatmap`, :func:`sweep_curves`) draw on an Axes they are
given and return it, so a notebook lays figures out as it likes.
:func:`write_experiment_figures` and :func:`animate_arm` build their own
figures with ``matplotlib.figure`` and the Agg canvas (no pyplot, no global
backend), so they work headless in any process, and write each file
atomically.
"""

from __future__ import annotations

import io
import logging
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import matplotlib
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.core import kinematics, robots
from dmarl_jax.core.robots import Robot
from dmarl_jax.engine import files
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.report import metrics
from dmarl_jax.report.tables import ranked, summaries, value_text

# matplotlib logs "building the font cache" on its first import in a fresh
# environment; a --quiet sweep must write nothing to stderr.
logging.getLogger("matplotlib").setLevel(logging.ERROR)

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


# -- learning curves -----------------------------------------------------------------

def best_run(success, steps, definition: str = metrics.DEFAULT_DEFINITION) -> int:
    """The paper's "best case": the restart that converged first under
    ``definition`` (ties: the lowest index); when none converged, the one
    with the highest success rate.

    Args:
      success, steps: [R, K].
    """
    e = metrics.episodes_to_convergence(success, steps, definition)
    if np.any(e >= 0):
        return int(np.argmin(np.where(e >= 0, e, np.iinfo(np.int64).max)))
    return int(np.argmax(np.asarray(success, float).mean(axis=-1)))


def mean_ci(x: np.ndarray, level_z: float = 1.96):
    """Pointwise mean of x [R, K] over axis 0 and its normal-approximation
    95% CI, mean +- z s / sqrt(R) (zero width for R = 1)."""
    x = np.asarray(x, np.float64)
    m = x.mean(axis=0)
    if x.shape[0] < 2:
        return m, m, m
    half = level_z * x.std(axis=0, ddof=1) / math.sqrt(x.shape[0])
    return m, m - half, m + half


def learning_curve(ax, steps, success, *, definition: str = metrics.DEFAULT_DEFINITION,
                   max_steps: int | None = None, title: str | None = None, best: int | None = None):
    """Steps per episode against episode, as the paper's Figs. 7 and 9.

    Draws the best run (:func:`best_run`, its convergence episode marked),
    the mean over restarts with its 95% CI, and the 10-90% range of the
    restarts.

    Args:
      ax: a matplotlib Axes.
      steps, success: [R, K] one row per restart.
      definition: the convergence definition that picks the best run.
      max_steps: the step limit, drawn as a dashed line.
      title: Axes title.
      best: restart to draw as the best run (default :func:`best_run`).

    Returns:
      ax.
    """
    steps = np.asarray(steps)
    success = np.asarray(success, bool)
    R, K = steps.shape
    ep = np.arange(K)
    b = best_run(success, steps, definition) if best is None else int(best)
    e = metrics.episodes_to_convergence(success[b], steps[b], definition)
    m, lo, hi = mean_ci(steps)
    q10, q90 = np.quantile(steps, [0.1, 0.9], axis=0)
    ax.fill_between(ep, q10, q90, color="tab:blue", alpha=0.12, lw=0, label=f"10-90% of {R} restarts")
    ax.fill_between(ep, lo, hi, color="tab:blue", alpha=0.3, lw=0, label="95% CI of the mean")
    ax.plot(ep, m, color="tab:blue", lw=2, label="mean over restarts")
    conv = f", converged at episode {int(e)}" if e >= 0 else ", never converged"
    ax.plot(ep, steps[b], color="black", lw=1, label=f"best run (restart {b}{conv})")
    if e >= 0:
        ax.axvline(int(e), color="black", ls=":", lw=1)
    if max_steps is not None:
        ax.axhline(max_steps, color="gray", ls="--", lw=0.8, label=f"step limit ({max_steps})")
    ax.set_xlim(0, K - 1)
    ax.set_ylim(0, None)
    ax.set_xlabel("episode")
    ax.set_ylabel("steps per episode")
    if title:
        ax.set_title(title)
    ax.legend(loc="upper right", fontsize="small", framealpha=0.9)
    return ax


def compare_learning_curves(ax, curves: Mapping[str, np.ndarray], *, max_steps: int | None = None,
                            title: str | None = None, band: bool = True):
    """Mean steps per episode of several settings, each with its 95% CI.

    Args:
      ax: a matplotlib Axes.
      curves: label -> steps [R, K].
      max_steps: the step limit, drawn as a dashed line.
      band: draw the CI bands.

    Returns:
      ax.
    """
    for i, (label, steps) in enumerate(curves.items()):
        steps = np.asarray(steps)
        m, lo, hi = mean_ci(steps)
        ep = np.arange(steps.shape[-1])
        c = COLORS[i % len(COLORS)]
        if band:
            ax.fill_between(ep, lo, hi, color=c, alpha=0.2, lw=0)
        ax.plot(ep, m, color=c, lw=1.5, label=label)
    if max_steps is not None:
        ax.axhline(max_steps, color="gray", ls="--", lw=0.8)
    ax.set_xlabel("episode")
    ax.set_ylabel("mean steps per episode")
    ax.set_ylim(0, None)
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return ax


# -- arm and trace -------------------------------------------------------------------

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


def _valid(path: np.ndarray) -> np.ndarray:
    """The rows of a [L, J] path before its NaN padding."""
    ok = ~np.any(np.isnan(path), axis=-1)
    return path[ok]


def _draw_arm(ax, pts: np.ndarray, planar: bool, *, color="black", alpha=1.0, pedestal=0.0, label=None):
    if planar:
        ax.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=3, alpha=alpha, solid_capstyle="round",
                label=label, zorder=3)
        ax.plot(pts[:-1, 0], pts[:-1, 1], "o", color="white", mec=color, ms=5, alpha=alpha, zorder=4)
        return
    if pedestal:
        # The SCARA column from the floor to the shoulder (drawn for scale; not in the DH chain).
        ax.plot([0, 0], [0, 0], [pedestal, pts[0, 2]], "-", color="dimgray", lw=6, alpha=alpha)
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-", color=color, lw=3, alpha=alpha, label=label)
    ax.plot(pts[:-1, 0], pts[:-1, 1], pts[:-1, 2], "o", color="white", mec=color, ms=4, alpha=alpha)


def _unit(robot: Robot) -> float:
    """A drawing's margins in units of the arm's size: 1 on the paper's
    40-unit SCARA."""
    return max(robots.reach_bound(robot), 1e-6) / 40.0


def arm_trace(ax, robot: Robot, trace_q, trace_goal, *, tolerance: float | None = None,
              success=None, title: str | None = None, legend: str | None = "best",
              view: tuple[float, float] = (50.0, -100.0)):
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
    paths = [_valid(p) for p in trace_q]
    ends = [p[-1] if len(p) else None for p in paths]
    all_pts = [arm_points(robot, p[0]) for p in paths[:1] if len(p)]
    all_pts += [arm_points(robot, e) for e in ends if e is not None]
    pedestal = 0.0
    unit = _unit(robot)
    if not planar:
        zs = np.concatenate([p[:, 2] for p in all_pts] + [trace_goal[:, 2]])
        pedestal = float(zs.min()) - 0.25 * max(unit, float(np.ptp(zs)) + 4.0 * unit)
    ee_all: list[np.ndarray] = []
    if paths and len(paths[0]):
        _draw_arm(ax, arm_points(robot, paths[0][0]), planar, color="gray", alpha=0.45,
                  pedestal=pedestal, label="arm at the start")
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
    reach = float(np.sum(np.abs(np.asarray(robot.a))))
    if planar:
        ax.add_patch(Circle((0, 0), reach, fill=False, color="lightgray", lw=0.8, ls=":"))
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


# -- convergence statistics ----------------------------------------------------------

def convergence_histogram(ax, success, steps, *, definitions: Sequence[str] | None = None,
                          headline: str = metrics.DEFAULT_DEFINITION, bin_width: int = 5,
                          title: str | None = None):
    """Histograms of episodes to convergence over restarts, one per
    definition: the headline filled, the others as outlines; runs that
    never converged stand in a last bar marked "never".

    Args:
      ax: a matplotlib Axes.
      success, steps: [R, K].
      definitions: names from :data:`dmarl_jax.report.metrics.DEFINITIONS`
        (default: all, the headline first).
      headline: the definition drawn filled.
      bin_width: episodes per bin.

    Returns:
      ax.
    """
    success = np.asarray(success, bool)
    R, K = success.shape
    names = list(definitions or [headline] + [d for d in metrics.DEFINITIONS if d != headline])
    n_bins = math.ceil(K / bin_width)
    never_x = n_bins * bin_width + 2 * bin_width  # centre of the "never" bar, clear of the last tick
    handles = []
    edges = np.arange(n_bins + 1) * bin_width
    for i, name in enumerate(names):
        e = metrics.episodes_to_convergence(success, steps, name)
        counts, _ = np.histogram(e[e >= 0], bins=edges)
        n_never = int(np.sum(e < 0))
        s = metrics.summarize(success, steps, name)
        ci = (f"mean {s['mean']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]"
              if s["converged"] > 0 else "none converged")
        label = f"{name}: {ci}, {n_never}/{R} never"
        c = COLORS[i % len(COLORS)]
        if name == headline:
            handles.append(ax.bar(edges[:-1], counts, width=bin_width, align="edge", color=c, alpha=0.6,
                                  label=label))
            ax.bar([never_x], [n_never], width=bin_width * 0.8, color=c, alpha=0.6,
                   hatch="//")
        else:
            handles.extend(ax.step(np.append(edges, edges[-1]), np.concatenate([[0], counts, [0]]),
                                   where="pre", color=c, lw=1.3, label=label))
            ax.plot([never_x], [n_never], "o", color=c)
    tick_step = bin_width * max(1, math.ceil(n_bins / 10))
    ticks = list(range(0, n_bins * bin_width + 1, tick_step))
    ax.set_xticks(ticks + [never_x], [str(t) for t in ticks] + ["never"])
    ax.set_xlim(0, never_x + bin_width)
    ax.set_xlabel("episodes to convergence (0-based episode index)")
    ax.set_ylabel("restarts")
    if title:
        ax.set_title(title)
    ax.legend(handles=handles, fontsize="x-small", loc="upper left")
    return ax


def convergence_by_value(ax, values: Sequence, stats: Sequence[dict], *, label: str | None = None,
                         offset: float = 0.0, color=None, log_x: bool = False):
    """Mean episodes to convergence with its bootstrap 95% CI against a
    swept value, each point labelled with the fraction of restarts that
    converged.

    Args:
      ax: a matplotlib Axes.
      values: x values (numbers).
      stats: one :func:`dmarl_jax.report.metrics.summarize` dict per value.
      label: legend label.
      offset: horizontal shift (fraction of the x step, or a factor in log
        x), so that several series do not overlap.

    Returns:
      ax.
    """
    x = np.asarray(values, np.float64)
    xs = x * (1 + offset) if log_x else x + offset
    m = np.array([s["mean"] for s in stats], np.float64)
    lo = np.array([s["ci_low"] for s in stats], np.float64)
    hi = np.array([s["ci_high"] for s in stats], np.float64)
    err = np.vstack([m - lo, hi - m])
    bars = ax.errorbar(xs, m, yerr=np.where(np.isnan(err), 0, err), fmt="o-", capsize=3, color=color,
                       label=label)
    c = bars[0].get_color()
    for xi, mi, s in zip(xs, m, stats):
        if not np.isnan(mi):
            ax.annotate(f"{s['converged']:.0%}", (xi, mi), xytext=(4, -10), textcoords="offset points",
                        fontsize=7, color=c)
    if log_x:
        ax.set_xscale("log")
    ax.set_ylabel("episodes to convergence (mean, 95% CI)")
    return ax


def sweep_matrix(stats: Sequence[dict], overrides: Sequence[dict], x_key: str, y_key: str | None = None,
                 statistic: str = "mean_censored", reduce: str = "mean"):
    """A [len(y), len(x)] table of one statistic over two swept keys.

    Settings that differ in other keys are reduced to one number per cell
    (``mean``, ``min`` or ``max`` of the statistic; NaN entries ignored).

    Args:
      stats: one statistics dict per setting (:func:`dmarl_jax.report.tables.summaries`).
      overrides: the settings' override dicts, same order.
      x_key, y_key: swept ``section.key`` names (y_key None: one row).
      statistic: a key of the statistics dicts.
      reduce: how settings sharing a cell combine.

    Returns:
      (values [Y, X], x_values, y_values), the values of each axis in
      display order (numbers ascending, others as met).
    """
    label = lambda v: tuple(v) if isinstance(v, list) else v
    xs = _axis_values([label(o.get(x_key)) for o in overrides])
    ys = _axis_values([label(o.get(y_key)) for o in overrides]) if y_key else [None]
    cells: dict = {}
    for s, o in zip(stats, overrides):
        key = (ys.index(label(o.get(y_key))) if y_key else 0, xs.index(label(o.get(x_key))))
        cells.setdefault(key, []).append(float(s[statistic]))
    fn = {"min": np.nanmin, "max": np.nanmax, "mean": np.nanmean}[reduce]
    out = np.full((len(ys), len(xs)), np.nan)
    for (i, j), v in cells.items():
        if not np.all(np.isnan(v)):
            out[i, j] = fn(v)
    return out, xs, ys


def _axis_values(values):
    """Distinct values in display order: numbers ascending, others as met."""
    keys = list(dict.fromkeys(values))
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in keys):
        return sorted(keys)
    return keys


def sweep_heatmap(ax, values, x_values: Sequence, y_values: Sequence, *, xlabel: str = "",
                  ylabel: str = "", label: str = "", fmt: str = "{:.0f}", cmap: str = "viridis_r",
                  title: str | None = None, annotate_max: int = 150):
    """A heatmap of one statistic over a two-key sweep, cells annotated when
    there are at most ``annotate_max`` (NaN cells, e.g. no run converged,
    are left blank and grey).

    Args:
      ax: a matplotlib Axes.
      values: [len(y_values), len(x_values)] (:func:`sweep_matrix`).
      x_values, y_values: tick labels.
      label: colorbar label.
      fmt: cell text format.
      cmap: colour map (the default puts low, i.e. fast, in yellow).

    Returns:
      ax.
    """
    v = np.asarray(values, np.float64)
    masked = np.ma.masked_invalid(v)
    cm = matplotlib.colormaps[cmap].with_extremes(bad="lightgray")
    im = ax.imshow(masked, cmap=cm, aspect="auto", origin="lower")
    ax.set_xticks(range(len(x_values)), [_fmt_value(x) for x in x_values],
                  rotation=45 if len(x_values) > 6 else 0)
    ax.set_yticks(range(len(y_values)), [_fmt_value(y) for y in y_values])
    finite = v[np.isfinite(v)]
    mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    if v.size <= annotate_max:
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                if np.isfinite(v[i, j]):
                    dark = (v[i, j] > mid) == cmap.endswith("_r")
                    ax.text(j, i, fmt.format(v[i, j]), ha="center", va="center", fontsize=8,
                            color="white" if dark else "black")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.figure.colorbar(im, ax=ax, label=label)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def sweep_scatter(ax, stats: Sequence[dict], overrides: Sequence[dict], x_key: str, y_key: str, *,
                  statistic: str = "mean_censored", title: str | None = None):
    """One point per setting over two swept keys, coloured by a statistic:
    the heatmap of a random sweep, whose values do not form a grid."""
    xs = [o.get(x_key) for o in overrides]
    ys = [o.get(y_key) for o in overrides]
    sc = ax.scatter(xs, ys, c=[float(s[statistic]) for s in stats], cmap="viridis_r", s=18)
    ax.figure.colorbar(sc, ax=ax, label=statistic)
    ax.set_xlabel(x_key)
    ax.set_ylabel(y_key)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def sweep_curves(axes, steps, success, labels: Sequence[str], window: int = 5):
    """Learning curves of a few settings on two Axes: steps per episode
    (median and interquartile band over restarts) and success rate (mean
    over restarts, ``window``-episode moving average).

    Args:
      axes: (steps Axes, success Axes).
      steps, success: [n, R, K] arrays of the settings to draw.
      labels: n legend labels.
    """
    a1, a2 = axes
    steps = np.asarray(steps, np.float64)
    success = np.asarray(success, np.float64)
    K = steps.shape[-1]
    ep = np.arange(K)
    w = max(1, min(window, K // 4))
    for s, ok, lab in zip(steps, success, labels):
        q25, med, q75 = np.percentile(s, [25, 50, 75], axis=0)
        (line,) = a1.plot(ep, med, label=lab, lw=1.2)
        a1.fill_between(ep, q25, q75, color=line.get_color(), alpha=0.2, lw=0)
        smooth = np.convolve(ok.mean(axis=0), np.ones(w) / w, mode="valid")
        a2.plot(ep[w - 1:], smooth, label=lab, lw=1.2, color=line.get_color())
    a1.set_xlabel("episode")
    a1.set_ylabel("steps (median, IQR over restarts)")
    a2.set_xlabel("episode")
    a2.set_ylabel(f"success rate ({w}-episode mean)")
    a2.set_ylim(-0.02, 1.02)
    a1.legend(fontsize=7)
    return axes


def _fmt_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    return str(v)


# -- animation -----------------------------------------------------------------------

def animate_arm(robot: Robot, paths, goals, out_path, *, tolerance: float | None = None,
                max_frames: int = 120, fps: int = 15, title: str | None = None, dpi: int = 60) -> Path:
    """Writes a GIF of the arm following consecutive goals (Pillow writer).

    Args:
      robot: the chain.
      paths: [N, L, J] joint paths, NaN after each episode's end (e.g.
        :meth:`dmarl_jax.engine.controller.Controller.follow` with ``record=True``).
      goals: [N, 3].
      out_path: the .gif to write.
      tolerance: success radius, drawn around the goal in 2D.
      max_frames: frames are subsampled evenly down to this many.
      fps: frames per second.
      dpi: resolution (small keeps the file small).

    Returns:
      the path written.
    """
    paths = np.asarray(paths, np.float32)
    goals = np.asarray(goals, np.float32)
    seq = [(i, q) for i, p in enumerate(paths) for q in _valid(p)]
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
    pad = 2.0 * _unit(robot)
    lo, hi = bounds.min(axis=0) - pad, bounds.max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if planar:
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    else:
        ax.set_zlim(lo[2], hi[2])
        ax.set_zlabel("z")
        ax.view_init(elev=30, azim=-65)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if title:
        ax.set_title(title, fontsize=9)
    proj = (lambda a: (a[:, 0], a[:, 1])) if planar else (lambda a: (a[:, 0], a[:, 1], a[:, 2]))
    arm, = ax.plot(*proj(pts_all[0]), "-o", color="black", lw=3, ms=4)
    trail, = ax.plot(*proj(ee_all[:1]), "-", color="tab:blue", lw=1)
    goal_mark, = ax.plot(*proj(goals[:1]), "*", color="tab:red", ms=14, mec="black")
    circle = None
    if planar and tolerance:
        circle = ax.add_patch(Circle(goals[0, :2], tolerance, fill=False, color="tab:red", ls="--"))
    starts = {}
    for k, (i, _) in enumerate(seq):
        starts.setdefault(i, k)

    def update(f):
        i, q = frames[f]
        k = int(pick[f])
        seg = ee_all[starts[i]:k + 1]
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


# -- the main job's figures ----------------------------------------------------------

def _new_figure(figsize, projection=None):
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def _figure_setting(res: ExperimentResult) -> int:
    """The setting a single-setting figure shows: the only one, or in a
    sweep the best under the headline definition (lowest censored mean)."""
    return 0 if len(res.overrides) == 1 else ranked(res)[0]


def varied_keys(overrides: Sequence[dict]) -> list[str]:
    """The swept keys that take more than one value, in order."""
    keys = list(dict.fromkeys(k for o in overrides for k in o))
    return [k for k in keys if len({str(o.get(k)) for o in overrides}) > 1]


def write_paper_figures(out_dir, experiment_results, trace_episodes: Sequence[int] | None = None,
                        dpi: int = 100) -> list[Path]:
    """Writes the paper's Fig. 7 to 10 equivalents for every experiment.

    Per experiment ``<name>`` (``cfg["experiment"]["name"]``):
    ``<name>_learning_curve.png`` (Figs. 7 and 9), ``<name>_trace.png``
    (Figs. 8 and 10: the best run's traced episodes, when the results carry
    ``trace_q``) and ``<name>_convergence_hist.png``. A sweep's figures
    show its best setting (:func:`write_sweep_figures` draws the sweep).

    Args:
      out_dir: folder to write into (created).
      experiment_results: :class:`dmarl_jax.engine.execute.ExperimentResult` list,
        arrays shaped [settings, restarts, ...].
      trace_episodes: the episodes ``trace_q`` holds, for the labels
        (default: the last ones, as the main job traces, when their step
        counts agree; otherwise the trace is labelled without episode
        numbers).
      dpi: resolution.

    Returns:
      the paths written, in order.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for res in experiment_results:
        cfg = res.cfg
        name = cfg["experiment"]["name"]
        robot_name = cfg["robot"]["name"]
        head = cfg["metrics"]["definition"]
        i = _figure_setting(res)
        scfg = C.with_overrides(cfg, res.overrides[i]) if res.overrides[i] else cfg
        a = res.arrays
        steps, success = a["steps"][i], a["success"][i]
        R, K = steps.shape
        where = "" if len(res.overrides) == 1 else f", best setting #{i}"
        b = best_run(success, steps, head)

        fig, ax = _new_figure((7, 4.2))
        learning_curve(ax, steps, success, definition=head, max_steps=scfg["env"]["max_steps"], best=b,
                       title=f"{name} ({robot_name}{where}): learning curve, {R} restarts x {K} episodes")
        written.append(_save(fig, out_dir / f"{name}_learning_curve.png", dpi))

        if "trace_q" in a and a["trace_q"].shape[2] > 0 and np.any(np.isfinite(a["trace_q"][i, b])):
            robot = C.make_robot(scfg)
            planar = is_planar(robot)
            fig, ax = _new_figure((8.2, 5.2) if planar else (9.0, 6.0), None if planar else "3d")
            n_tr = a["trace_q"].shape[2]
            tr_succ = None
            lengths = np.sum(np.all(np.isfinite(a["trace_q"][i, b]), axis=-1), axis=-1) - 1
            traced = _traced_episodes(steps[b], lengths, trace_episodes)
            if traced is not None:
                tr_succ = success[b][traced]
            eps = f"episodes {traced[0]}-{traced[-1]}" if traced is not None else f"{n_tr} traced episodes"
            arm_trace(ax, robot, a["trace_q"][i, b], a["trace_goal"][i, b],
                      tolerance=float(scfg["env"]["tolerance"]), success=tr_succ, legend=None,
                      title=f"{name}: best run (restart {b}), {eps}")
            # Beside the Axes: inside, it would hide goals and paths.
            fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize="small")
            written.append(_save(fig, out_dir / f"{name}_trace.png", dpi))

        fig, ax = _new_figure((7, 4))
        convergence_histogram(ax, success, steps, headline=head,
                              title=f"{name} ({robot_name}{where}): episodes to convergence, {R} restarts")
        written.append(_save(fig, out_dir / f"{name}_convergence_hist.png", dpi))

    return written


def _traced_episodes(steps_row, lengths, given=None) -> np.ndarray | None:
    """The episode indices of the traced episodes: ``given``, else the last
    n episodes when their step counts match the traced paths' lengths (the
    main job traces episodes 96-99 of 100), else None."""
    if given is not None:
        return np.asarray(given, int)
    n, K = len(lengths), len(steps_row)
    if n and n <= K and np.array_equal(np.asarray(steps_row)[K - n:], lengths):
        return np.arange(K - n, K)
    return None


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    # Rendered in memory, then written atomically: a reader of a results
    # folder never sees half a PNG. bbox "tight": the equal-aspect traces
    # leave margins otherwise.
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    files.atomic_write_bytes(path, buf.getvalue())
    return path


# -- a sweep's figures ----------------------------------------------------------------

def write_sweep_figures(out_dir, res: ExperimentResult, dpi: int = 100) -> list[Path]:
    """``<name>_heatmap.png``: mean episodes to convergence (never-converged
    runs counted as K) over two swept keys (``sweep.plot_axes``, default the
    first two that vary; other keys averaged over; a scatter plot for a
    random sweep), when at least two keys vary; ``<name>_curves.png``: the
    learning curves of the best and the worst settings (:func:`sweep_curves`).

    Returns:
      the paths written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = res.cfg
    name, head, K = cfg["experiment"]["name"], cfg["metrics"]["definition"], cfg["experiment"]["episodes"]
    sweep = cfg.get("sweep") or {}
    stats = summaries(res)
    written = []
    axes = sweep.get("plot_axes") or varied_keys(res.overrides)[:2]
    if len(axes) == 2 and len(res.overrides) > 1:
        title = f"{name}: mean episodes to convergence ({head}; never-converged runs count as {K})"
        others = [k for k in grids.swept_keys(sweep) if k not in axes]
        if others:
            title += f"\n(mean over {', '.join(others)})"
        vals, xs, ys = sweep_matrix(stats, res.overrides, axes[0], axes[1], reduce="mean")
        fig, ax = _new_figure((6.4, 4.8))
        if sweep.get("mode") == "random" or len(xs) > 40 or len(ys) > 40:
            sweep_scatter(ax, stats, res.overrides, axes[0], axes[1], title=title)
        else:
            sweep_heatmap(ax, vals, xs, ys, xlabel=axes[0], ylabel=axes[1], title=title,
                          label="mean_censored (episodes)")
        written.append(_save(fig, out_dir / f"{name}_heatmap.png", dpi))
    order = ranked(res)
    pick = [order[0]] if len(order) == 1 else [order[0], order[-1]]
    labels = [("best" if j == 0 else "worst") + f" #{i}: "
              + (", ".join(f"{k}={value_text(v)}" for k, v in res.overrides[i].items()) or name)
              for j, i in enumerate(pick)]
    fig = Figure(figsize=(9.6, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    sweep_curves((fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)), res.arrays["steps"][pick],
                 res.arrays["success"][pick], labels)
    fig.suptitle(f"{name} ({cfg['robot']['name']}): learning curves", fontsize=9)
    written.append(_save(fig, out_dir / f"{name}_curves.png", dpi))
    return written


def write_experiment_figures(out_dir, res: ExperimentResult, dpi: int = 100) -> list[Path]:
    """Every figure of an experiment: :func:`write_sweep_figures`, and for an
    experiment of one setting (the main job) the paper's Figs. 7 to 10
    (:func:`write_paper_figures`)."""
    written = write_sweep_figures(out_dir, res, dpi)
    if len(res.overrides) == 1:
        written += write_paper_figures(out_dir, [res], dpi=dpi)
    return written
