"""A sweep's settings side by side, drawn on Axes the caller gives: one
statistic over two swept keys as a heatmap (:func:`sweep_matrix` makes its
table) or, for a random sweep, a scatter plot; and the learning curves of a
few settings."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import matplotlib
import numpy as np

from dmarl_jax.report.tables import value_text


def sweep_matrix(
    stats: Sequence[dict],
    overrides: Sequence[dict],
    x_key: str,
    y_key: str | None = None,
    statistic: str = "mean_censored",
    reduce: str = "mean",
):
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
    reducers: dict[str, Callable[[list[float]], Any]] = {"min": np.nanmin, "max": np.nanmax, "mean": np.nanmean}
    fn = reducers[reduce]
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


def sweep_heatmap(
    ax,
    values,
    x_values: Sequence,
    y_values: Sequence,
    *,
    xlabel: str = "",
    ylabel: str = "",
    label: str = "",
    fmt: str = "{:.0f}",
    cmap: str = "viridis_r",
    title: str | None = None,
    annotate_max: int = 150,
):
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
    ax.set_xticks(range(len(x_values)), [value_text(x, 6) for x in x_values], rotation=45 if len(x_values) > 6 else 0)
    ax.set_yticks(range(len(y_values)), [value_text(y, 6) for y in y_values])
    finite = v[np.isfinite(v)]
    mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    if v.size <= annotate_max:
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                if np.isfinite(v[i, j]):
                    dark = (v[i, j] > mid) == cmap.endswith("_r")
                    ax.text(
                        j,
                        i,
                        fmt.format(v[i, j]),
                        ha="center",
                        va="center",
                        fontsize=8,
                        color="white" if dark else "black",
                    )
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.figure.colorbar(im, ax=ax, label=label)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def sweep_scatter(
    ax,
    stats: Sequence[dict],
    overrides: Sequence[dict],
    x_key: str,
    y_key: str,
    *,
    statistic: str = "mean_censored",
    title: str | None = None,
):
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
        a2.plot(ep[w - 1 :], smooth, label=lab, lw=1.2, color=line.get_color())
    a1.set_xlabel("episode")
    a1.set_ylabel("steps (median, IQR over restarts)")
    a2.set_xlabel("episode")
    a2.set_ylabel(f"success rate ({w}-episode mean)")
    a2.set_ylim(-0.02, 1.02)
    a1.legend(fontsize=7)
    return axes


def varied_keys(overrides: Sequence[dict]) -> list[str]:
    """The swept keys that take more than one value, in order."""
    keys = list(dict.fromkeys(k for o in overrides for k in o))
    return [k for k in keys if len({str(o.get(k)) for o in overrides}) > 1]
