"""Learning curves, curves of several settings, histograms of episodes to
convergence and episodes to convergence by value, on tiny data: each draws
headless (matplotlib.figure, the Agg canvas) and writes a non-empty PNG."""

import numpy as np
from figure_inputs import fake_runs, new_ax, save_png

from dmarl_jax.report import curves, metrics


def test_learning_curve_png(tmp_path):
    success, steps = fake_runs()
    fig, ax = new_ax()
    curves.learning_curve(ax, steps, success, max_steps=100, title="tiny")
    assert ax.get_xlabel() == "episode" and ax.get_ylabel() == "steps per episode"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("best run") for t in labels) and "mean over restarts" in labels
    save_png(fig, tmp_path / "curve.png")


def test_compare_learning_curves_png(tmp_path):
    fig, ax = new_ax()
    curves.compare_learning_curves(ax, {"a": fake_runs(seed=1)[1], "b": fake_runs(seed=2)[1]}, max_steps=100)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a", "b"]
    save_png(fig, tmp_path / "curves.png")


def test_convergence_histogram_png(tmp_path):
    success, steps = fake_runs(R=6, K=20)
    fig, ax = new_ax()
    curves.convergence_histogram(ax, success, steps, title="hist")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0].startswith("sustained_success") and len(labels) == 4
    assert "never" in [t.get_text() for t in ax.get_xticklabels()]
    save_png(fig, tmp_path / "hist.png")


def test_convergence_by_value_png(tmp_path):
    success, steps = fake_runs(R=6, K=20)
    s = metrics.summarize(success, steps)
    empty = metrics.summarize(np.zeros_like(success), steps)  # nothing converged: NaN mean, no crash
    fig, ax = new_ax()
    curves.convergence_by_value(ax, [1.0, 2.0], [s, empty], label="x")
    save_png(fig, tmp_path / "byvalue.png")
