"""``python -m dmarl_jax.plots RESULTS_DIR``: the figures of a results folder
drawn again without rerunning it."""

import pytest
from pathlib import Path

from dmarl_jax import config as C, plots as plots_cli, sweep
from dmarl_jax.engine import folder


def tiny_cfg():
    return C.validate({"experiment": {"name": "tiny_planar_3link", "restarts": 3, "episodes": 6},
                       "env": {"max_steps": 30, "tolerance": 3.0, "goal": "annulus", "first_quadrant": True,
                               "goal_r_low": 10.0, "goal_r_high": 20.0, "goal_z": 0.0},
                       "actions": {"step": 0.05}, "agent": {"epsilon": 0.1}})


@pytest.mark.slow
def test_plots_cli_redraws_a_results_folder(tmp_path, capsys):
    cfg_path = tmp_path / "tiny.toml"
    cfg_path.write_text(C.dumps(tiny_cfg()))
    out = tmp_path / "run"
    assert sweep.main(["--config", str(cfg_path), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    experiments = folder.load_experiments(out)
    assert [e.cfg["experiment"]["name"] for e in experiments] == ["tiny_planar_3link"]
    assert experiments[0].arrays["steps"].shape == (1, 3, 6)
    assert plots_cli.main([str(out), "--out", str(tmp_path / "figs"), "--dpi", "50"]) == 0
    printed = capsys.readouterr().out.split()
    assert [Path(p).name for p in printed] == ["tiny_planar_3link_curves.png", "tiny_planar_3link_learning_curve.png",
                                               "tiny_planar_3link_trace.png", "tiny_planar_3link_convergence_hist.png"]
    # The same files the sweep wrote into its own plots/ folder.
    assert sorted(Path(p).name for p in printed) == sorted(p.name for p in (out / "plots").iterdir())
    assert plots_cli.main([str(tmp_path / "nothing")]) == 2
