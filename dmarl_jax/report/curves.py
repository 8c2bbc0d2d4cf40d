"""Learning curves and episodes to convergence, drawn on an Axes the caller
gives (each function returns it): steps per episode of one setting's
restarts (paper Figs. 7 and 9), the mean curves of several settings, the
histogram of episodes to convergence under each definition, and episodes to
convergence against a swept value."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from dmarl_jax.report import metrics
from dmarl_jax.report.style import COLORS


def learning_curve(
    ax,
    steps,
    success,
    *,
    definition: str = metrics.DEFAULT_DEFINITION,
    max_steps: int | None = None,
    title: str | None = None,
    best: int | None = None,
):
    """Steps per episode against episode, as the paper's Figs. 7 and 9.

    Draws the best run (:func:`dmarl_jax.report.metrics.best_run`, its
    convergence episode marked), the mean over restarts with its 95% CI, and
    the 10-90% range of the restarts.

    Args:
      ax: a matplotlib Axes.
      steps, success: [R, K] one row per restart.
      definition: the convergence definition that picks the best run.
      max_steps: the step limit, drawn as a dashed line.
      title: Axes title.
      best: restart to draw as the best run (default
        :func:`dmarl_jax.report.metrics.best_run`).

    Returns:
      ax.
    """
    steps = np.asarray(steps)
    success = np.asarray(success, bool)
    R, K = steps.shape
    ep = np.arange(K)
    b = metrics.best_run(success, steps, definition) if best is None else int(best)
    e = metrics.episodes_to_convergence(success[b], steps[b], definition)
    m, lo, hi = metrics.mean_ci(steps)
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


def compare_learning_curves(
    ax, curves: Mapping[str, np.ndarray], *, max_steps: int | None = None, title: str | None = None, band: bool = True
):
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
        m, lo, hi = metrics.mean_ci(steps)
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


def convergence_histogram(
    ax,
    success,
    steps,
    *,
    definitions: Sequence[str] | None = None,
    headline: str = metrics.DEFAULT_DEFINITION,
    bin_width: int = 5,
    title: str | None = None,
):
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
        ci = f"mean {s['mean']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]" if s["converged"] > 0 else "none converged"
        label = f"{name}: {ci}, {n_never}/{R} never"
        c = COLORS[i % len(COLORS)]
        if name == headline:
            handles.append(ax.bar(edges[:-1], counts, width=bin_width, align="edge", color=c, alpha=0.6, label=label))
            ax.bar([never_x], [n_never], width=bin_width * 0.8, color=c, alpha=0.6, hatch="//")
        else:
            handles.extend(
                ax.step(
                    np.append(edges, edges[-1]),
                    np.concatenate([[0], counts, [0]]),
                    where="pre",
                    color=c,
                    lw=1.3,
                    label=label,
                )
            )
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


def convergence_by_value(
    ax,
    values: Sequence,
    stats: Sequence[dict],
    *,
    label: str | None = None,
    offset: float = 0.0,
    color=None,
    log_x: bool = False,
):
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
    bars = ax.errorbar(xs, m, yerr=np.where(np.isnan(err), 0, err), fmt="o-", capsize=3, color=color, label=label)
    c = bars[0].get_color()
    for xi, mi, s in zip(xs, m, stats):
        if not np.isnan(mi):
            ax.annotate(
                f"{s['converged']:.0%}", (xi, mi), xytext=(4, -10), textcoords="offset points", fontsize=7, color=c
            )
    if log_x:
        ax.set_xscale("log")
    ax.set_ylabel("episodes to convergence (mean, 95% CI)")
    return ax
