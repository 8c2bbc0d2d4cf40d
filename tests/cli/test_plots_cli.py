"""``python -m dmarl_jax.plots RESULTS_DIR``: the figures of a results folder
drawn again without rerunning it."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from builders import files_too_large

from dmarl_jax import config as C, plots as plots_cli, sweep
from dmarl_jax.engine import files, folder, owned
from dmarl_jax.engine.execute import ExperimentResult


def tiny_cfg():
    return C.validate(
        {
            "experiment": {"name": "tiny_planar_3link", "restarts": 3, "episodes": 6},
            "env": {
                "max_steps": 30,
                "tolerance": 3.0,
                "goal": "annulus",
                "first_quadrant": True,
                "goal_r_low": 10.0,
                "goal_r_high": 20.0,
                "goal_z": 0.0,
            },
            "actions": {"step": 0.05},
            "agent": {"epsilon": 0.1},
        }
    )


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
    assert [Path(p).name for p in printed] == [
        "tiny_planar_3link_curves.png",
        "tiny_planar_3link_learning_curve.png",
        "tiny_planar_3link_trace.png",
        "tiny_planar_3link_convergence_hist.png",
    ]
    # The same files the sweep wrote into its own plots/ folder.
    assert sorted(Path(p).name for p in printed) == sorted(p.name for p in (out / "plots").glob("*.png"))
    assert plots_cli.main([str(tmp_path / "nothing")]) == 2


# -- one-line errors, nothing written ----------------------------------------------------


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A complete results folder of a tiny experiment, written by the sweep."""
    base = tmp_path_factory.mktemp("finished")
    cfg_path = base / "tiny.toml"
    cfg = C.with_overrides(tiny_cfg(), {"experiment.restarts": 2, "experiment.episodes": 3, "env.max_steps": 10})
    cfg_path.write_text(C.dumps(cfg))
    out = base / "run"
    assert sweep.main(["--config", str(cfg_path), "--out", str(out), "--quiet", "--devices", "1"]) == 0
    return out


@pytest.fixture
def results(finished, tmp_path):
    """A copy of the finished folder to damage."""
    copy = tmp_path / "run"
    shutil.copytree(finished, copy)
    return copy


def one_error_line(capsys, *names):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in captured.err, captured.err
    assert captured.out == ""
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


@pytest.mark.parametrize("dpi", ["0", "-3", "1001", "high"])
def test_dpi_is_checked_before_anything_is_read(tmp_path, capsys, dpi):
    assert plots_cli.main([str(tmp_path / "nothing"), "--dpi", dpi]) == 2
    one_error_line(capsys, "--dpi", repr(dpi), "1 to 1000")


def test_argument_errors_are_one_line(capsys):
    assert plots_cli.main([]) == 2
    one_error_line(capsys, "RESULTS_DIR")
    assert plots_cli.main(["x", "--colour", "red"]) == 2
    one_error_line(capsys, "--colour")


def test_a_truncated_results_npz_is_one_line(results, tmp_path, capsys):
    npz = results / "results.npz"
    npz.write_bytes(npz.read_bytes()[:300])
    assert plots_cli.main([str(results), "--out", str(tmp_path / "figs")]) == 2
    one_error_line(capsys, "results.npz")
    assert not (tmp_path / "figs").exists()


def test_a_results_npz_without_the_arrays_is_one_line(results, tmp_path, capsys):
    npz = results / "results.npz"
    with np.load(npz) as z:
        kept = {k: z[k] for k in z.files if not k.endswith(".steps")}
    np.savez(npz, **kept)
    assert plots_cli.main([str(results), "--out", str(tmp_path / "figs")]) == 2
    one_error_line(capsys, "results.npz")
    assert not (tmp_path / "figs").exists()


def _experiment(**arrays):
    return ExperimentResult(cfg=tiny_cfg(), overrides=[{}], arrays=arrays, compile_s=0.0, run_s=0.0, run_steps=0)


def test_check_arrays_names_what_the_figures_cannot_be_drawn_from():
    good = {"steps": np.full((1, 2, 3), 5), "success": np.ones((1, 2, 3), bool)}
    plots_cli.check_arrays(_experiment(**good), "run")
    cases = [
        ({"success": good["success"]}, "no tiny_planar_3link.steps array"),
        ({"steps": good["steps"]}, "no tiny_planar_3link.success array"),
        ({**good, "success": good["success"][:, :1]}, "must both be [1 settings, restarts, episodes]"),
        ({"steps": np.ones((2, 2, 3)), "success": np.ones((2, 2, 3))}, "must both be [1 settings"),
        ({"steps": good["steps"][0], "success": good["success"][0]}, "must both be"),
        ({"steps": np.ones((1, 2, 0)), "success": np.ones((1, 2, 0), bool)}, "holds no episode"),
        ({"steps": good["steps"].astype(str), "success": good["success"]}, "must be numbers"),
        ({**good, "trace_q": np.zeros((1, 2, 4, 11, 3))}, "no tiny_planar_3link.trace_goal"),
    ]
    for arrays, match in cases:
        with pytest.raises(plots_cli.PlotsError) as err:
            plots_cli.check_arrays(_experiment(**arrays), "run")
        msg = str(err.value)
        assert msg.startswith(f"{Path('run') / 'results.npz'}: experiment tiny_planar_3link") and match in msg, msg
        assert len(msg.splitlines()) == 1


def test_a_folder_with_only_meta_json_is_one_line(finished, tmp_path, capsys):
    only = tmp_path / "only"
    only.mkdir()
    shutil.copy(finished / "meta.json", only / "meta.json")
    assert plots_cli.main([str(only)]) == 2
    one_error_line(capsys, only)
    assert [p.name for p in only.iterdir()] == ["meta.json"]


def test_an_out_that_cannot_be_a_folder_is_one_line(results, tmp_path, capsys):
    shutil.rmtree(results / "plots")
    (results / "plots").write_text("not a folder")
    assert plots_cli.main([str(results)]) == 2
    one_error_line(capsys, results / "plots", "not a folder")
    assert (results / "plots").read_text() == "not a folder"
    user = tmp_path / "notes.txt"
    user.write_text("mine")
    assert plots_cli.main([str(results), "--out", str(user)]) == 2
    one_error_line(capsys, "--out", user)
    long = tmp_path / ("p" * (os.pathconf(tmp_path, "PC_NAME_MAX") + 1))
    assert plots_cli.main([str(results), "--out", str(long)]) == 2
    one_error_line(capsys, "--out", "bytes")
    assert user.read_text() == "mine" and not os.path.exists(long)


def test_a_figure_that_cannot_be_written_is_one_line_naming_it(results, tmp_path, capsys, monkeypatch):
    figs = tmp_path / "figs"
    files_too_large(monkeypatch, lambda path: path.suffix == ".png")
    assert plots_cli.main([str(results), "--out", str(figs), "--dpi", "20"]) == 2
    line = one_error_line(capsys, "File too large", figs / "tiny_planar_3link_curves.png")
    assert line.startswith(f"error: cannot write {figs / 'tiny_planar_3link_curves.png'}:")
    assert not list(figs.glob("*.png"))


# -- what is written: only into a folder of its own, replacing only its own files ----------


def test_figures_of_yours_in_out_are_left_as_they_are(results, tmp_path, capsys):
    figs = tmp_path / "figs"
    figs.mkdir()
    mine = {n: f"my {n}".encode() for n in ("tiny_planar_3link_curves.png", "tiny_planar_3link_heatmap.png")}
    for name, data in mine.items():
        (figs / name).write_bytes(data)
    assert plots_cli.main([str(results), "--out", str(figs), "--dpi", "20"]) == 2
    one_error_line(capsys, "--out", figs, "did not write", "tiny_planar_3link_curves.png")
    assert {p.name: p.read_bytes() for p in figs.iterdir()} == mine  # nothing written, not even a lock


@pytest.mark.slow
def test_a_figure_of_yours_in_a_folder_it_wrote_is_left_as_it_is(results, tmp_path, capsys):
    figs = tmp_path / "figs"
    assert plots_cli.main([str(results), "--out", str(figs), "--dpi", "20"]) == 0
    capsys.readouterr()
    drawn = {p.name: p.read_bytes() for p in figs.glob("*.png")}
    # Drawn again into its own folder: its own figures are replaced.
    assert plots_cli.main([str(results), "--out", str(figs), "--dpi", "21"]) == 0
    capsys.readouterr()
    redrawn = {p.name: p.read_bytes() for p in figs.glob("*.png")}
    assert set(redrawn) == set(drawn) and redrawn != drawn
    # One of them replaced by the user (same name, other bytes), one added.
    curves = figs / "tiny_planar_3link_curves.png"
    curves.write_bytes(b"my own curves")
    (figs / "notes.txt").write_text("mine")
    assert plots_cli.main([str(results), "--out", str(figs), "--dpi", "20"]) == 2
    one_error_line(capsys, curves, "not a file dmarl_jax wrote")
    assert curves.read_bytes() == b"my own curves" and (figs / "notes.txt").read_text() == "mine"
    assert {p.name: p.read_bytes() for p in figs.glob("*.png") if p != curves} == {
        k: v for k, v in redrawn.items() if k != curves.name
    }


def test_a_second_writer_is_refused_while_the_folder_is_held(results, tmp_path, capsys):
    figs = tmp_path / "figs"
    with owned.writing(figs):
        lock = files.FolderLock(figs)
        with pytest.raises(RuntimeError, match="another dmarl_jax command is writing"):
            lock.acquire()


def test_the_plots_of_a_folder_written_before_the_ledger_are_replaced(results, capsys):
    # A results folder of an earlier version: its plots/ without a ledger.
    plots = results / "plots"
    (plots / owned.LEDGER).unlink()
    (plots / ".lock").unlink(missing_ok=True)
    (plots / "notes.txt").write_text("mine")
    before = {p.name: p.read_bytes() for p in plots.glob("*.png")}
    assert plots_cli.main([str(results), "--dpi", "20"]) == 0
    capsys.readouterr()
    after = {p.name: p.read_bytes() for p in plots.glob("*.png")}
    assert set(after) == set(before) and all(after[k] != before[k] for k in before)
    assert (plots / "notes.txt").read_text() == "mine"
