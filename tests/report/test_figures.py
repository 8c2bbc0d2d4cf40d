"""Every plot function on tiny data: it runs headless (matplotlib.figure, the
Agg canvas) and writes a non-empty PNG; write_paper_figures on a tiny
experiment; a sweep's heatmap and curves; the GIF animation."""

from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dmarl_jax import config as C
from dmarl_jax.engine.execute import ExperimentResult, run_experiment
from dmarl_jax.engine.plan import setting_configs
from dmarl_jax.report import figures as plots, metrics

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def tiny_cfg(robot="planar_3link", **sections):
    raw = {"experiment": {"name": f"tiny_{robot}", "restarts": 3, "episodes": 6},
           "robot": {"name": robot},
           "env": {"max_steps": 30, "tolerance": 3.0, "goal": "annulus", "first_quadrant": True,
                   "goal_r_low": 10.0 if robot == "planar_3link" else 22.0,
                   "goal_r_high": 20.0 if robot == "planar_3link" else 36.0},
           "actions": {"step": 0.05},
           "agent": {"epsilon": 0.1}}
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    if robot == "planar_3link":
        raw["env"]["goal_z"] = 0.0
    return C.validate(raw)


def fake_runs(R=4, K=12, seed=0):
    rng = np.random.default_rng(seed)
    success = rng.random((R, K)) < np.linspace(0.2, 1.0, K)
    steps = np.where(success, rng.integers(5, 60, (R, K)), 100)
    return success, steps


def save_png(fig, path):
    fig.savefig(path)
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 1000
    return path


def new_ax(projection=None):
    fig = Figure(figsize=(5, 4))
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(projection=projection)


def test_learning_curve_png(tmp_path):
    success, steps = fake_runs()
    fig, ax = new_ax()
    plots.learning_curve(ax, steps, success, max_steps=100, title="tiny")
    assert ax.get_xlabel() == "episode" and ax.get_ylabel() == "steps per episode"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("best run") for t in labels) and "mean over restarts" in labels
    save_png(fig, tmp_path / "curve.png")


def test_best_run_is_the_first_to_converge():
    success = np.array([[0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
                        [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
                        [0] * 12], bool)
    steps = np.where(success, 10, 100)
    assert plots.best_run(success, steps) == 1
    # Nobody converged: the highest success rate.
    none = np.zeros((3, 12), bool)
    none[2, :4] = True
    assert plots.best_run(none, steps) == 2


def test_compare_learning_curves_png(tmp_path):
    fig, ax = new_ax()
    plots.compare_learning_curves(ax, {"a": fake_runs(seed=1)[1], "b": fake_runs(seed=2)[1]}, max_steps=100)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a", "b"]
    save_png(fig, tmp_path / "curves.png")


def test_arm_points_planar_home_is_a_straight_line():
    robot = C.make_robot(tiny_cfg())
    pts = plots.arm_points(robot, np.zeros(3, np.float32))
    np.testing.assert_allclose(pts[:, 0], [0, 8.625, 17.25, 23.375], rtol=1e-6)
    np.testing.assert_allclose(pts[:, 1:], 0, atol=1e-6)


@pytest.mark.parametrize("robot_name", ["planar_3link", "scara"])
def test_arm_trace_png(tmp_path, robot_name):
    robot = C.make_robot(tiny_cfg(robot_name))
    J = robot.n_joints
    T, L = 2, 9
    trace_q = np.full((T, L, J), np.nan, np.float32)
    home = np.asarray(robot.home)
    for t in range(T):
        n = 4 + 3 * t  # episodes of different lengths; NaN after each end
        ramp = np.linspace(0, 1, n)[:, None] * np.array([0.8, 0.5, 0.2, 0.0][:J]) * (t + 1)
        trace_q[t, :n] = home + ramp
    goals = np.asarray([[15.0, 5.0, 0.0], [10.0, 12.0, 0.0]], np.float32)
    if robot_name == "scara":
        goals[:, 2] = -2.0
    fig, ax = new_ax(None if plots.is_planar(robot) else "3d")
    assert plots.is_planar(robot) == (robot_name == "planar_3link")
    plots.arm_trace(ax, robot, trace_q, goals, tolerance=1.0, success=np.array([True, False]), title="t")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["arm at the start", "goal 1: reached in 3 steps", "goal 2: not reached (6 steps)"]
    save_png(fig, tmp_path / f"trace_{robot_name}.png")


def test_convergence_histogram_png(tmp_path):
    success, steps = fake_runs(R=6, K=20)
    fig, ax = new_ax()
    plots.convergence_histogram(ax, success, steps, title="hist")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0].startswith("sustained_success") and len(labels) == 4
    assert "never" in [t.get_text() for t in ax.get_xticklabels()]
    save_png(fig, tmp_path / "hist.png")


def test_sweep_matrix_and_heatmap_png(tmp_path):
    overrides = [{"a": a, "b": b, "c": c} for a in (1, 2, 3) for b in (0.1, 1.0) for c in (0, 1)]
    summaries = [{"mean_censored": float(o["a"] * 10 + o["b"] + o["c"])} for o in overrides]
    vals, xs, ys = plots.sweep_matrix(summaries, overrides, "a", "b", reduce="min")
    assert xs == [1, 2, 3] and ys == [0.1, 1.0]
    np.testing.assert_allclose(vals, [[10.1, 20.1, 30.1], [11.0, 21.0, 31.0]])  # min over c
    # The default averages over the other keys: (10.1 + 11.1) / 2 = 10.6, ...
    mean, _, _ = plots.sweep_matrix(summaries, overrides, "a", "b")
    np.testing.assert_allclose(mean, [[10.6, 20.6, 30.6], [11.5, 21.5, 31.5]])
    # Values are shown in order: numbers ascending.
    assert plots.sweep_matrix(summaries[::-1], overrides[::-1], "a", "b")[1] == [1, 2, 3]
    vals[0, 0] = np.nan  # a blank cell is allowed
    fig, ax = new_ax()
    plots.sweep_heatmap(ax, vals, xs, ys, xlabel="a", ylabel="b", label="stat")
    save_png(fig, tmp_path / "heat.png")


def test_convergence_by_value_png(tmp_path):
    success, steps = fake_runs(R=6, K=20)
    s = metrics.summarize(success, steps)
    empty = metrics.summarize(np.zeros_like(success), steps)  # nothing converged: NaN mean, no crash
    fig, ax = new_ax()
    plots.convergence_by_value(ax, [1.0, 2.0], [s, empty], label="x")
    save_png(fig, tmp_path / "byvalue.png")


def synthetic_sweep_result():
    """An ExperimentResult-shaped SCARA sweep (2 x 2 settings) made of numbers, no training."""
    cfg = C.validate({**tiny_cfg("scara"), "sweep": {"grid": {"agent.alpha": [0.2, 0.5], "reward.n": [1.0, 2.0]}}})
    overrides, _ = setting_configs(cfg)
    S, R, K, T, L = len(overrides), 3, 6, 2, 31
    success, steps = fake_runs(R=S * R, K=K, seed=3)
    robot = C.make_robot(cfg)
    trace_q = np.full((S, R, T, L, 4), np.nan, np.float32)
    for t in range(T):
        n = 5 + t
        trace_q[:, :, t, :n + 1] = np.asarray(robot.home) + np.linspace(0, 0.4, n + 1)[:, None] * [1, 1, 0, 0]
    arrays = {"success": success.reshape(S, R, K), "steps": steps.reshape(S, R, K), "trace_q": trace_q,
              "trace_goal": np.tile(np.float32([30.0, 10.0, -2.0]), (S, R, T, 1))}
    return ExperimentResult(cfg=cfg, overrides=overrides, arrays=arrays, compile_s=0.0, run_s=0.0, run_steps=0)


@pytest.fixture(scope="module")
def tiny_results():
    # One real (tiny) run of the main job's kind, one synthetic sweep.
    return [run_experiment(tiny_cfg(), trace_episodes=(4, 5)), synthetic_sweep_result()]


def test_write_paper_figures(tmp_path, tiny_results):
    paths = plots.write_paper_figures(tmp_path / "figs", tiny_results)
    names = sorted(p.name for p in paths)
    assert names == sorted([
        "tiny_planar_3link_learning_curve.png", "tiny_planar_3link_trace.png",
        "tiny_planar_3link_convergence_hist.png",
        "tiny_scara_learning_curve.png", "tiny_scara_trace.png", "tiny_scara_convergence_hist.png"])
    for p in paths:
        data = p.read_bytes()
        assert p.parent == tmp_path / "figs" and data.startswith(PNG_MAGIC) and len(data) > 1000


def test_write_paper_figures_without_traces(tmp_path, tiny_results):
    res = tiny_results[0]
    arrays = {k: v for k, v in res.arrays.items() if not k.startswith("trace")}
    bare = ExperimentResult(cfg=res.cfg, overrides=res.overrides, arrays=arrays, compile_s=0.0, run_s=0.0,
                            run_steps=0)
    names = [p.name for p in plots.write_paper_figures(tmp_path, [bare])]
    assert names == ["tiny_planar_3link_learning_curve.png", "tiny_planar_3link_convergence_hist.png"]


@pytest.mark.parametrize("robot_name", ["planar_3link", "scara"])
def test_animate_arm_gif(tmp_path, robot_name):
    robot = C.make_robot(tiny_cfg(robot_name))
    J = robot.n_joints
    paths = np.full((2, 6, J), np.nan, np.float32)
    paths[0, :4] = np.asarray(robot.home) + np.linspace(0, 0.5, 4)[:, None] * (np.arange(J) < 3)
    paths[1, :6] = paths[0, 3] + np.linspace(0, 0.5, 6)[:, None] * (np.arange(J) < 3)
    goals = np.asarray([[15.0, 5.0, 0.0], [10.0, 12.0, 0.0]], np.float32)
    out = plots.animate_arm(robot, paths, goals, tmp_path / "arm.gif", tolerance=1.0, max_frames=5, dpi=40)
    data = out.read_bytes()
    assert data[:6] in (b"GIF87a", b"GIF89a") and len(data) > 500
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == 5


def test_write_sweep_figures(tmp_path, tiny_results):
    sweep_res = tiny_results[1]
    names = [p.name for p in plots.write_sweep_figures(tmp_path, sweep_res)]
    assert names == ["tiny_scara_heatmap.png", "tiny_scara_curves.png"]
    # An experiment of one setting has no heatmap, and gets the paper's figures too.
    names = [p.name for p in plots.write_experiment_figures(tmp_path / "one", tiny_results[0])]
    assert names == ["tiny_planar_3link_curves.png", "tiny_planar_3link_learning_curve.png",
                     "tiny_planar_3link_trace.png", "tiny_planar_3link_convergence_hist.png"]
    for p in (tmp_path / "one").iterdir():
        assert p.read_bytes().startswith(PNG_MAGIC)


def test_a_random_sweep_gets_a_scatter_heatmap(tmp_path):
    cfg = C.validate({**tiny_cfg(), "sweep": {"random": {"agent.alpha": [0.1, 0.9], "reward.n": [1.0, 3.0]},
                                              "samples": 5}})
    overrides, _ = setting_configs(cfg)
    success, steps = fake_runs(R=5 * 2, K=6, seed=4)
    res = ExperimentResult(cfg=cfg, overrides=overrides, arrays={"success": success.reshape(5, 2, 6),
                                                                   "steps": steps.reshape(5, 2, 6)},
                           compile_s=0.0, run_s=0.0, run_steps=0)
    paths = plots.write_sweep_figures(tmp_path, res)
    assert [p.name for p in paths] == ["tiny_planar_3link_heatmap.png", "tiny_planar_3link_curves.png"]
