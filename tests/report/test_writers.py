"""The PNGs of a results folder: the paper's figures on a tiny experiment
(with and without traces), a sweep's heatmap and curves, and the scatter
heatmap of a random sweep."""

import numpy as np
import pytest
from figure_inputs import PNG_MAGIC, fake_runs, tiny_cfg

from dmarl_jax import config as C
from dmarl_jax.engine import owned
from dmarl_jax.engine.execute import ExperimentResult, run_experiment
from dmarl_jax.engine.settings import setting_configs
from dmarl_jax.report import writers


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
        trace_q[:, :, t, : n + 1] = np.asarray(robot.home) + np.linspace(0, 0.4, n + 1)[:, None] * [1, 1, 0, 0]
    arrays = {
        "success": success.reshape(S, R, K),
        "steps": steps.reshape(S, R, K),
        "trace_q": trace_q,
        "trace_goal": np.tile(np.float32([30.0, 10.0, -2.0]), (S, R, T, 1)),
    }
    return ExperimentResult(cfg=cfg, overrides=overrides, arrays=arrays, compile_s=0.0, run_s=0.0, run_steps=0)


@pytest.fixture(scope="module")
def tiny_results():
    # One real (tiny) run of the main job's kind, one synthetic sweep.
    return [run_experiment(tiny_cfg(), trace_episodes=(4, 5)), synthetic_sweep_result()]


def test_write_paper_figures(tmp_path, tiny_results):
    paths = writers.write_paper_figures(tmp_path / "figs", tiny_results)
    names = sorted(p.name for p in paths)
    assert names == sorted(
        [
            "tiny_planar_3link_learning_curve.png",
            "tiny_planar_3link_trace.png",
            "tiny_planar_3link_convergence_hist.png",
            "tiny_scara_learning_curve.png",
            "tiny_scara_trace.png",
            "tiny_scara_convergence_hist.png",
        ]
    )
    for p in paths:
        data = p.read_bytes()
        assert p.parent == tmp_path / "figs" and data.startswith(PNG_MAGIC) and len(data) > 1000


def test_write_paper_figures_without_traces(tmp_path, tiny_results):
    res = tiny_results[0]
    arrays = {k: v for k, v in res.arrays.items() if not k.startswith("trace")}
    bare = ExperimentResult(cfg=res.cfg, overrides=res.overrides, arrays=arrays, compile_s=0.0, run_s=0.0, run_steps=0)
    names = [p.name for p in writers.write_paper_figures(tmp_path, [bare])]
    assert names == ["tiny_planar_3link_learning_curve.png", "tiny_planar_3link_convergence_hist.png"]


def test_write_sweep_figures(tmp_path, tiny_results):
    sweep_res = tiny_results[1]
    names = [p.name for p in writers.write_sweep_figures(tmp_path, sweep_res)]
    assert names == ["tiny_scara_heatmap.png", "tiny_scara_curves.png"]
    # An experiment of one setting has no heatmap, and gets the paper's figures too.
    names = [p.name for p in writers.write_experiment_figures(tmp_path / "one", tiny_results[0])]
    assert names == [
        "tiny_planar_3link_curves.png",
        "tiny_planar_3link_learning_curve.png",
        "tiny_planar_3link_trace.png",
        "tiny_planar_3link_convergence_hist.png",
    ]
    assert sorted(p.name for p in (tmp_path / "one").glob("*.png")) == sorted(names)
    for p in (tmp_path / "one").glob("*.png"):
        assert p.read_bytes().startswith(PNG_MAGIC)
    assert sorted(names) == sorted(set(writers.figure_names(tiny_results[0])) - {"tiny_planar_3link_heatmap.png"})


def test_a_figure_of_yours_is_not_replaced(tmp_path, tiny_results):
    mine = tmp_path / "tiny_scara_curves.png"
    mine.write_bytes(PNG_MAGIC + b"mine")
    with pytest.raises(owned.NotOwnedError, match=f"{mine}: exists and is not a file dmarl_jax wrote"):
        writers.write_sweep_figures(tmp_path, tiny_results[1])
    assert mine.read_bytes() == PNG_MAGIC + b"mine"


def test_a_random_sweep_gets_a_scatter_heatmap(tmp_path):
    cfg = C.validate(
        {**tiny_cfg(), "sweep": {"random": {"agent.alpha": [0.1, 0.9], "reward.n": [1.0, 3.0]}, "samples": 5}}
    )
    overrides, _ = setting_configs(cfg)
    success, steps = fake_runs(R=5 * 2, K=6, seed=4)
    res = ExperimentResult(
        cfg=cfg,
        overrides=overrides,
        arrays={"success": success.reshape(5, 2, 6), "steps": steps.reshape(5, 2, 6)},
        compile_s=0.0,
        run_s=0.0,
        run_steps=0,
    )
    paths = writers.write_sweep_figures(tmp_path, res)
    assert [p.name for p in paths] == ["tiny_planar_3link_heatmap.png", "tiny_planar_3link_curves.png"]
