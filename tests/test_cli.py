"""The main job as a user runs it: ``python -m dmarl_jax.sweep`` in a
subprocess, on tiny configs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from dmarl_jax import results
from dmarl_jax.sweep import builtin_config_path

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=None):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, "-m", "dmarl_jax.sweep", *args], capture_output=True,
                          text=True, cwd=cwd or ROOT, env=env, timeout=600)


def test_cli_runs_smoke_config_and_writes_results(tmp_path):
    out = tmp_path / "out"
    p = run_cli("--config", str(builtin_config_path("smoke.toml")), "--set", "experiment.restarts=3",
                "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""  # --quiet
    assert "smoke" in p.stdout and f"results written to {out}" in p.stdout
    loaded = results.load(out)
    assert loaded["meta"]["complete"] is True
    assert len(loaded["summary"]) == 4  # 2 alphas x 2 exponents
    assert loaded["arrays"]["smoke.steps"].shape == (4, 3, 5)  # settings x restarts (--set) x episodes
    assert {r["agent.alpha"] for r in loaded["summary"]} == {0.1, 0.5}
    saved = (out / "smoke.toml").read_text()
    assert "restarts = 3" in saved
    assert json.loads((out / "meta.json").read_text())["environment"]["jax"]


def test_cli_same_config_same_numbers(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        p = run_cli("--config", str(builtin_config_path("smoke.toml")), "--out", str(d), "--quiet")
        assert p.returncode == 0, p.stderr
    za, zb = results.load(a)["arrays"], results.load(b)["arrays"]
    assert za.keys() == zb.keys()
    for k in za:
        np.testing.assert_array_equal(za[k], zb[k])


def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[agent]\nalpah = 0.3\n')
    out = tmp_path / "never"
    p = run_cli("--config", str(bad), "--out", str(out))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "agent.alpah" in lines[0] and "did you mean 'alpha'" in lines[0]
    assert not out.exists()
    p = run_cli("--config", str(builtin_config_path("smoke.toml")), "--set", "agent.alpha=-1",
                "--out", str(out))
    assert p.returncode == 2 and "agent.alpha" in p.stderr and "(0, 1]" in p.stderr
    assert not out.exists()
