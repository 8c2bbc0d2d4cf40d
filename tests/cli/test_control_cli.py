"""``python -m dmarl_jax.control`` as a user runs it: train, save, animate,
load; one-line errors."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dmarl_jax import config as C, control as control_cli

ROOT = Path(__file__).resolve().parents[2]


def small_cfg(**sections):
    raw = {"experiment": {"name": "ctl", "seed": 0, "restarts": 6, "episodes": 40},
           "env": {"max_steps": 300, "tolerance": 1.0, "goal": "annulus", "goal_r_low": 8.98,
                   "goal_r_high": 23.375, "first_quadrant": True, "goal_z": 0.0},
           "actions": {"step": 0.02}, "agent": {"alpha": 0.3, "gamma": 0.9, "epsilon": 0.01}}
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return C.validate(raw)


def run_cli(*args):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, "-m", "dmarl_jax.control", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


def report_lines(text):
    return [line for line in text.splitlines() if line.startswith(("each goal", "goals in a row"))]


@pytest.mark.slow
def test_cli_trains_saves_animates_and_loads(tmp_path, capsys):
    cfg_path = tmp_path / "ctl.toml"
    cfg_path.write_text(C.dumps(small_cfg()))
    saved, gif = tmp_path / "ctl.npz", tmp_path / "arm.gif"
    p = run_cli("--config", str(cfg_path), "--set", "experiment.restarts=1", "--goals", "40",
                "--save", str(saved), "--gif", str(gif), "--gif-goals", "1", "--gif-frames", "4")
    assert p.returncode == 0, p.stderr
    assert "kept restart" in p.stdout and saved.is_file()
    lines = report_lines(p.stdout)
    assert len(lines) == 2 and all("/40)" in line for line in lines)
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    # Loading what the CLI saved, here in-process: the same goals (same --seed), the same report.
    assert control_cli.main(["--load", str(saved), "--goals", "40"]) == 0
    assert report_lines(capsys.readouterr().out) == lines


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert control_cli.main(["--load", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text("[agent]\nalpah = 0.3\n")
    assert control_cli.main(["--config", str(bad)]) == 2
    assert "did you mean 'alpha'" in capsys.readouterr().err


def test_load_of_a_file_that_is_not_a_controller_is_one_line(tmp_path, capsys):
    bad = tmp_path / "x.npz"
    np.savez(bad, data=np.zeros(3))
    assert control_cli.main(["--load", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a dmarl_jax controller file" in err[0] and "--save" in err[0]
    assert "pickled" not in err[0]
