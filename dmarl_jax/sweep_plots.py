"""The sweep's own figures: a heatmap of episodes to convergence over two
swept keys, and the learning curves of the best and the worst settings.

Drawn on matplotlib ``Figure`` objects with the Agg canvas (no pyplot, no
global state, no display needed) and returned as PNG bytes, which the
results folder writes atomically.
"""

from __future__ import annotations

import io
import logging
import math

import numpy as np


def _figure(w, h):
    # matplotlib logs "building the font cache" on its first import in a
    # fresh environment; a --quiet sweep must write nothing to stderr.
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    return buf.getvalue()


def _axis_values(values):
    """Distinct values in display order: numbers ascending, others as met."""
    keys = list(dict.fromkeys(values))
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in keys):
        return sorted(keys)
    return keys


def _label(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def default_axes(swept: list[str], rows: list[dict]) -> list[str] | None:
    """The first two swept keys that take more than one value, or None."""
    varied = [k for k in swept if len({str(r.get(k)) for r in rows}) > 1]
    return varied[:2] if len(varied) >= 2 else None


def heatmap_png(rows: list[dict], axes: list[str], stat: str = "mean_censored", title: str = "",
                max_cells: int = 40) -> bytes:
    """Mean episodes to convergence over two swept keys.

    Each cell averages ``stat`` over the settings that share its two
    values (the other swept keys, if any, are averaged over; the title says
    so). ``mean_censored`` counts a run that never converged as the episode
    count, so every cell has a value. A key with more than ``max_cells``
    distinct values (a random sweep) gives a scatter plot instead.

    Args:
      rows: summary rows (swept values under their ``section.key`` names).
      axes: [x key, y key].
      stat: the statistic to show.
      title: figure title.
    """
    xk, yk = axes
    xs, ys = [r[xk] for r in rows], [r[yk] for r in rows]
    z = np.asarray([float(r[stat]) for r in rows])
    fig = _figure(6.4, 4.8)
    ax = fig.add_subplot()
    xv, yv = _axis_values(xs), _axis_values(ys)
    if len(xv) > max_cells or len(yv) > max_cells:
        sc = ax.scatter(xs, ys, c=z, cmap="viridis_r", s=18)
        fig.colorbar(sc, ax=ax, label=stat)
    else:
        sums = np.zeros((len(yv), len(xv)))
        counts = np.zeros((len(yv), len(xv)))
        xi = {v: i for i, v in enumerate(xv)}
        yi = {v: i for i, v in enumerate(yv)}
        for x, y, v in zip(xs, ys, z):
            if math.isfinite(v):
                sums[yi[y], xi[x]] += v
                counts[yi[y], xi[x]] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            grid = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r")
        fig.colorbar(im, ax=ax, label=f"{stat} (episodes)")
        ax.set_xticks(range(len(xv)), [_label(v) for v in xv], rotation=45 if len(xv) > 6 else 0)
        ax.set_yticks(range(len(yv)), [_label(v) for v in yv])
        if len(xv) * len(yv) <= 150:
            lo, hi = np.nanmin(grid), np.nanmax(grid)
            for (i, j), v in np.ndenumerate(grid):
                if math.isfinite(v):
                    # viridis_r is light at low values: dark text there.
                    light = hi == lo or (v - lo) / (hi - lo) < 0.5
                    ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=7,
                            color="k" if light else "w")
        if counts.max() > 1:
            title = f"{title}\n(mean over the other swept keys)" if title else "mean over the other swept keys"
    ax.set_xlabel(xk)
    ax.set_ylabel(yk)
    ax.set_title(title, fontsize=9)
    return _png(fig)


def curves_png(steps, success, labels: list[str], title: str = "", window: int = 5) -> bytes:
    """Learning curves of a few settings: steps per episode (median and
    interquartile band over restarts) and success rate (mean over restarts,
    ``window``-episode moving average).

    Args:
      steps, success: [n, R, K] arrays of the settings to draw.
      labels: n legend labels.
    """
    steps = np.asarray(steps, np.float64)
    success = np.asarray(success, np.float64)
    K = steps.shape[-1]
    ep = np.arange(K)
    fig = _figure(9.6, 3.6)
    a1, a2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    w = max(1, min(window, K // 4))
    for s, ok, lab in zip(steps, success, labels):
        q25, med, q75 = np.percentile(s, [25, 50, 75], axis=0)
        (line,) = a1.plot(ep, med, label=lab, lw=1.2)
        a1.fill_between(ep, q25, q75, color=line.get_color(), alpha=0.2, lw=0)
        rate = ok.mean(axis=0)
        smooth = np.convolve(rate, np.ones(w) / w, mode="valid")
        a2.plot(ep[w - 1:], smooth, label=lab, lw=1.2, color=line.get_color())
    a1.set_xlabel("episode")
    a1.set_ylabel("steps (median, IQR over restarts)")
    a2.set_xlabel("episode")
    a2.set_ylabel(f"success rate ({w}-episode mean)")
    a2.set_ylim(-0.02, 1.02)
    a1.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    return _png(fig)
