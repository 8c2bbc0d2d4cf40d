"""A sweep's table of one statistic over two keys, its heatmap (tick labels
of every kind of swept value), scatter plot and learning curves."""

import numpy as np
from figure_inputs import fake_runs, new_ax, save_png
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dmarl_jax.report import sweeps


def test_sweep_matrix_and_heatmap_png(tmp_path):
    overrides = [{"a": a, "b": b, "c": c} for a in (1, 2, 3) for b in (0.1, 1.0) for c in (0, 1)]
    summaries = [{"mean_censored": float(o["a"] * 10 + o["b"] + o["c"])} for o in overrides]
    vals, xs, ys = sweeps.sweep_matrix(summaries, overrides, "a", "b", reduce="min")
    assert xs == [1, 2, 3] and ys == [0.1, 1.0]
    np.testing.assert_allclose(vals, [[10.1, 20.1, 30.1], [11.0, 21.0, 31.0]])  # min over c
    # The default averages over the other keys: (10.1 + 11.1) / 2 = 10.6, ...
    mean, _, _ = sweeps.sweep_matrix(summaries, overrides, "a", "b")
    np.testing.assert_allclose(mean, [[10.6, 20.6, 30.6], [11.5, 21.5, 31.5]])
    # Values are shown in order: numbers ascending.
    assert sweeps.sweep_matrix(summaries[::-1], overrides[::-1], "a", "b")[1] == [1, 2, 3]
    vals[0, 0] = np.nan  # a blank cell is allowed
    fig, ax = new_ax()
    sweeps.sweep_heatmap(ax, vals, xs, ys, xlabel="a", ylabel="b", label="stat")
    save_png(fig, tmp_path / "heat.png")


def test_heatmap_ticks_show_list_values_floats_and_missing_keys():
    # A list value is a tuple on the heatmap's axis; a setting without the key is a blank tick.
    overrides = [{"x": 0.123456789, "y": [0.5, 1.0]}, {"x": 3, "y": [2, 3.25]}, {"x": "s"}]
    vals, xs, ys = sweeps.sweep_matrix([{"mean_censored": 1.0}] * 3, overrides, "x", "y")
    assert ys == [(0.5, 1.0), (2, 3.25), None]
    _, ax = new_ax()
    sweeps.sweep_heatmap(ax, vals, xs, ys)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.123457", "3", "s"]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["[0.5, 1]", "[2, 3.25]", ""]


def test_varied_keys_are_the_keys_that_take_two_values():
    overrides = [{"a": 1, "b": [1, 2]}, {"a": 2, "b": [1, 2]}, {"a": 1, "b": [1, 2], "c": 0.5}]
    assert sweeps.varied_keys(overrides) == ["a", "c"]


def test_sweep_scatter_and_curves_png(tmp_path):
    overrides = [{"a": a, "b": b} for a in (0.1, 0.4, 0.7) for b in (1.0, 2.0)]
    stats = [{"mean_censored": 10 * o["a"] + o["b"]} for o in overrides]
    fig, ax = new_ax()
    sweeps.sweep_scatter(ax, stats, overrides, "a", "b", title="scatter")
    assert ax.get_xlabel() == "a" and ax.get_ylabel() == "b"
    save_png(fig, tmp_path / "scatter.png")
    fig = Figure(figsize=(8, 3))
    FigureCanvasAgg(fig)
    runs = [fake_runs(R=3, K=16, seed=i) for i in range(2)]
    axes = (fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2))
    sweeps.sweep_curves(axes, [r[1] for r in runs], [r[0] for r in runs], ["one", "two"])
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["one", "two"]
    save_png(fig, tmp_path / "sweep_curves.png")
