"""The figures of a results folder, each written atomically as a PNG (and
replacing only a figure the library wrote there,
:func:`dmarl_jax.engine.owned.write_file`): the
paper's Figs. 7 to 10 of an experiment (learning curve, trace of the best
run, histogram of episodes to convergence) and a sweep's heatmap and
learning curves. Each figure is built with ``matplotlib.figure`` on the Agg
canvas (no pyplot, no global backend), so they are drawn headless in any
process."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import owned
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.report import arms, curves, metrics, sweeps
from dmarl_jax.report.tables import ranked, summaries, value_text


def _new_figure(figsize, projection=None):
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def _figure_setting(res: ExperimentResult) -> int:
    """The setting a single-setting figure shows: the only one, or in a
    sweep the best under the headline definition (lowest censored mean)."""
    return 0 if len(res.overrides) == 1 else ranked(res)[0]


def write_paper_figures(
    out_dir, experiment_results, trace_episodes: Sequence[int] | None = None, dpi: int = 100
) -> list[Path]:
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
        b = metrics.best_run(success, steps, head)

        fig, ax = _new_figure((7, 4.2))
        curves.learning_curve(
            ax,
            steps,
            success,
            definition=head,
            max_steps=scfg["env"]["max_steps"],
            best=b,
            title=f"{name} ({robot_name}{where}): learning curve, {R} restarts x {K} episodes",
        )
        written.append(_save(fig, out_dir / f"{name}_learning_curve.png", dpi))

        if "trace_q" in a and a["trace_q"].shape[2] > 0 and np.any(np.isfinite(a["trace_q"][i, b])):
            robot = C.make_robot(scfg)
            planar = arms.is_planar(robot)
            fig, ax = _new_figure((8.2, 5.2) if planar else (9.0, 6.0), None if planar else "3d")
            n_tr = a["trace_q"].shape[2]
            tr_succ = None
            lengths = np.sum(np.all(np.isfinite(a["trace_q"][i, b]), axis=-1), axis=-1) - 1
            traced = _traced_episodes(steps[b], lengths, trace_episodes)
            if traced is not None:
                tr_succ = success[b][traced]
            eps = f"episodes {traced[0]}-{traced[-1]}" if traced is not None else f"{n_tr} traced episodes"
            arms.arm_trace(
                ax,
                robot,
                a["trace_q"][i, b],
                a["trace_goal"][i, b],
                tolerance=float(scfg["env"]["tolerance"]),
                success=tr_succ,
                legend=None,
                title=f"{name}: best run (restart {b}), {eps}",
            )
            # Beside the Axes: inside, it would hide goals and paths.
            fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize="small")
            written.append(_save(fig, out_dir / f"{name}_trace.png", dpi))

        fig, ax = _new_figure((7, 4))
        curves.convergence_histogram(
            ax,
            success,
            steps,
            headline=head,
            title=f"{name} ({robot_name}{where}): episodes to convergence, {R} restarts",
        )
        written.append(_save(fig, out_dir / f"{name}_convergence_hist.png", dpi))

    return written


def _traced_episodes(steps_row, lengths, given=None) -> np.ndarray | None:
    """The episode indices of the traced episodes: ``given``, else the last
    n episodes when their step counts match the traced paths' lengths (the
    main job traces episodes 96-99 of 100), else None."""
    if given is not None:
        return np.asarray(given, int)
    n, K = len(lengths), len(steps_row)
    if n and n <= K and np.array_equal(np.asarray(steps_row)[K - n :], lengths):
        return np.arange(K - n, K)
    return None


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    # Rendered in memory, then written atomically: a reader of a results
    # folder never sees half a PNG. bbox "tight": the equal-aspect traces
    # leave margins otherwise.
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return owned.write_file(path, buf.getvalue())


def write_sweep_figures(out_dir, res: ExperimentResult, dpi: int = 100) -> list[Path]:
    """``<name>_heatmap.png``: mean episodes to convergence (never-converged
    runs counted as K) over two swept keys (``sweep.plot_axes``, default the
    first two that vary; other keys averaged over; a scatter plot for a
    random sweep), when at least two keys vary; ``<name>_curves.png``: the
    learning curves of the best and the worst settings
    (:func:`dmarl_jax.report.sweeps.sweep_curves`).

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
    axes = sweep.get("plot_axes") or sweeps.varied_keys(res.overrides)[:2]
    if len(axes) == 2 and len(res.overrides) > 1:
        title = f"{name}: mean episodes to convergence ({head}; never-converged runs count as {K})"
        others = [k for k in grids.swept_keys(sweep) if k not in axes]
        if others:
            title += f"\n(mean over {', '.join(others)})"
        vals, xs, ys = sweeps.sweep_matrix(stats, res.overrides, axes[0], axes[1], reduce="mean")
        fig, ax = _new_figure((6.4, 4.8))
        if sweep.get("mode") == "random" or len(xs) > 40 or len(ys) > 40:
            sweeps.sweep_scatter(ax, stats, res.overrides, axes[0], axes[1], title=title)
        else:
            sweeps.sweep_heatmap(
                ax, vals, xs, ys, xlabel=axes[0], ylabel=axes[1], title=title, label="mean_censored (episodes)"
            )
        written.append(_save(fig, out_dir / f"{name}_heatmap.png", dpi))
    order = ranked(res)
    pick = [order[0]] if len(order) == 1 else [order[0], order[-1]]
    labels = [
        ("best" if j == 0 else "worst")
        + f" #{i}: "
        + (", ".join(f"{k}={value_text(v)}" for k, v in res.overrides[i].items()) or name)
        for j, i in enumerate(pick)
    ]
    fig = Figure(figsize=(9.6, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    sweeps.sweep_curves(
        (fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)),
        res.arrays["steps"][pick],
        res.arrays["success"][pick],
        labels,
    )
    fig.suptitle(f"{name} ({cfg['robot']['name']}): learning curves", fontsize=9)
    written.append(_save(fig, out_dir / f"{name}_curves.png", dpi))
    return written


#: The figures an experiment ``{name}`` may have (which are drawn depends on its data).
FIGURES = (
    "{name}_heatmap.png",
    "{name}_curves.png",
    "{name}_learning_curve.png",
    "{name}_trace.png",
    "{name}_convergence_hist.png",
)


def figure_names(res: ExperimentResult) -> list[str]:
    """The names :func:`write_experiment_figures` may write for ``res``."""
    return [f.format(name=res.cfg["experiment"]["name"]) for f in FIGURES]


def write_experiment_figures(out_dir, res: ExperimentResult, dpi: int = 100) -> list[Path]:
    """Every figure of an experiment: :func:`write_sweep_figures`, and for an
    experiment of one setting (the main job) the paper's Figs. 7 to 10
    (:func:`write_paper_figures`)."""
    written = write_sweep_figures(out_dir, res, dpi)
    if len(res.overrides) == 1:
        written += write_paper_figures(out_dir, [res], dpi=dpi)
    return written
