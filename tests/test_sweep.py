"""The sweep engine: one compile per grid, chunking and sharding that leave
the numbers alone, stable seeds, the results folder, resume, refusals."""

import json
import os
import subprocess
import sys
from pathlib import Path

import chex
import numpy as np
import pytest

from dmarl_jax import config as C, grid, results, runner, sweep
from dmarl_jax.sweep import builtin_config_path

ROOT = Path(__file__).resolve().parents[1]
SMOKE = str(builtin_config_path("smoke.toml"))


def smoke(**sweep_table):
    """The smoke config, with its [sweep] replaced when given."""
    cfg = C.load(SMOKE)
    if sweep_table:
        for k, v in sweep_table.items():
            cfg = grid.set_sweep_value(cfg, k, v, source="test")
    return cfg


def assert_same_arrays(a: dict, b: dict):
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        # bit for bit, NaNs (trace padding) included
        np.testing.assert_array_equal(a[k].view(np.uint8) if a[k].dtype.kind == "f" else a[k],
                                      b[k].view(np.uint8) if b[k].dtype.kind == "f" else b[k], err_msg=k)


def main(*argv):
    return sweep.main([*map(str, argv)])


def test_a_grid_compiles_once_per_static_shape(monkeypatch):
    # A step limit no other test uses: a fresh program, compiled here.
    cfg = C.set_value(smoke(), "env.max_steps", 37)
    original = runner.make_train_batch
    chex.clear_trace_counter()
    monkeypatch.setattr(runner, "make_train_batch",
                        lambda spec, **kw: chex.assert_max_traces(original(spec, **kw), n=1))
    before = runner.COMPILE_COUNT
    small = runner.run_experiment(cfg, chunk_runs=4)  # 4 settings x 4 restarts: 4 chunks
    assert runner.COMPILE_COUNT == before + 1
    big = grid.set_sweep_value(cfg, "grid", {"agent.alpha": [0.1, 0.2, 0.5, 0.9], "reward.n": [1.0, 2.0, 3.0]},
                               source="test")
    res = runner.run_experiment(big, chunk_runs=4)  # 12 settings, same shapes: no new compile
    assert runner.COMPILE_COUNT == before + 1
    assert res.arrays["steps"].shape == (12, 4, 5)
    # The traced values do reach the runs: settings differ.
    assert len({res.arrays["returns"][i].tobytes() for i in range(12)}) == 12
    np.testing.assert_array_equal(small.arrays["steps"][0], res.arrays["steps"][0])
    # A swept static key makes one program per value.
    two = grid.set_sweep_value(cfg, "grid", {"env.max_steps": [37, 38], "agent.alpha": [0.1, 0.5]},
                               source="test")
    p = runner.plan([two], chunk_runs=4)
    assert [len(g.settings) for g in p.groups] == [2, 2]


def test_chunk_size_does_not_change_numbers():
    cfg = C.set_value(smoke(), "experiment.restarts", 5)  # 20 runs
    a = runner.run_experiment(cfg, chunk_runs=16)  # two chunks, the second padded with 12 copies
    b = runner.run_experiment(cfg, chunk_runs=4)
    assert_same_arrays(a.arrays, b.arrays)


def test_adding_settings_or_restarts_leaves_existing_results_unchanged():
    base = smoke()
    wider = smoke(grid={"agent.alpha": [0.1, 0.3, 0.5], "reward.n": [1.0, 2.0]})
    wider = C.set_value(wider, "experiment.restarts", 6)
    a = runner.run_experiment(base, chunk_runs=4)
    b = runner.run_experiment(wider, chunk_runs=4)
    where = {json.dumps(sorted(ov.items())): i for i, ov in enumerate(b.overrides)}
    for i, ov in enumerate(a.overrides):
        j = where[json.dumps(sorted(ov.items()))]
        for k, v in a.arrays.items():
            np.testing.assert_array_equal(v[i], b.arrays[k][j][:4], err_msg=f"{ov} {k}")


def test_four_virtual_devices_give_the_results_of_one(tmp_path):
    out = tmp_path / "four"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=4")
    # 6 runs per chunk on 4 devices: padded to 8, two per device.
    p = subprocess.run([sys.executable, "-m", "dmarl_jax.sweep", "--config", SMOKE, "--out", str(out),
                        "--quiet", "--chunk-runs", "6"], capture_output=True, text=True, cwd=ROOT, env=env,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    loaded = results.load(out)
    assert loaded["meta"]["environment"]["devices_used"] == [f"cpu:{i}" for i in range(4)]
    one = runner.run_experiment(C.load(SMOKE), n_devices=1, chunk_runs=16)
    assert_same_arrays(loaded["arrays"], {f"smoke.{k}": v for k, v in one.arrays.items()})


def test_results_folder_and_resume_after_an_interruption(tmp_path, monkeypatch, capsys):
    full, cut = tmp_path / "full", tmp_path / "cut"
    args = ["--config", SMOKE, "--set", "experiment.restarts=5", "--chunk-runs", "4", "--quiet"]
    assert main(*args, "--out", full) == 0
    table = capsys.readouterr().out
    assert "95% CI" in table and "rank" in table and "agent.alpha" in table

    # The folder a notebook reads.
    loaded = results.load(full)
    meta = loaded["meta"]
    assert meta["complete"] is True and meta["chunks"] == 5
    env = meta["environment"]
    assert env["jax"] and env["numpy"] and env["devices"] and "git_revision" in env
    assert meta["compile_s"] >= 0 and meta["run_s"] > 0 and meta["experiments"][0]["run_steps"] > 0
    assert (full / "smoke.toml").is_file() and "restarts = 5" in (full / "smoke.toml").read_text()
    rows = loaded["summary"]
    assert len(rows) == 4 and {"agent.alpha", "reward.n", "mean", "ci_low", "ci_high", "converged",
                               "first_streak.mean"} <= set(rows[0])
    assert loaded["arrays"]["smoke.steps"].shape == (4, 5, 5)
    for png in meta["plots"]:
        assert (full / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"plots/smoke-heatmap.png", "plots/smoke-curves.png"} == set(meta["plots"])
    assert not list(full.rglob("*.tmp"))

    # Interrupt after two of the five chunks (Ctrl-C reaches Python between chunks).
    real = runner.run_chunk
    calls = []

    def flaky(*a, **k):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(runner, "run_chunk", flaky)
    assert main(*args, "--out", cut) == 130
    assert "--resume" in capsys.readouterr().err
    assert len(list((cut / "chunks").glob("*.npz"))) == 2
    assert not results.is_complete(cut)
    with pytest.raises(results.IncompleteResultsError, match="--resume"):
        results.load(cut)
    assert results.load(cut, allow_incomplete=True)["meta"]["complete"] is False
    assert not (cut / "results.npz").exists() and not (cut / "summary.csv").exists()

    calls.clear()
    monkeypatch.setattr(runner, "run_chunk", lambda *a, **k: calls.append(1) or real(*a, **k))
    assert main("--resume", cut, "--quiet") == 0
    assert len(calls) == 3  # only the missing chunks
    resumed = results.load(cut)
    assert resumed["meta"]["resumed"] == 1
    assert_same_arrays(loaded["arrays"], resumed["arrays"])
    assert (full / "summary.csv").read_bytes() == (cut / "summary.csv").read_bytes()

    # A finished sweep resumes to nothing; another config is refused.
    calls.clear()
    assert main("--resume", cut, "--quiet") == 0 and not calls
    capsys.readouterr()
    assert main("--resume", cut, "--set", "agent.gamma=0.5") == 2
    err = capsys.readouterr().err
    assert "differs" in err and "gamma" in err and len(err.strip().splitlines()) == 1
    assert main(*args, "--out", cut) == 2
    assert "--resume" in capsys.readouterr().err
    # So is a resume after the numeric code changed (unless forced).
    manifest = json.loads((cut / "manifest.json").read_text())
    (cut / "manifest.json").write_text(json.dumps({**manifest, "code": "0"}))
    assert main("--resume", cut) == 2
    assert "code" in capsys.readouterr().err
    assert main("--resume", cut, "--force", "--quiet") == 0


def test_set_overrides_reach_the_run(tmp_path, capsys):
    out = tmp_path / "set"
    assert main("--config", SMOKE, "--set", "env.tolerance=3.5", "--set", "sweep.chunk_runs=4",
                "--out", out, "--quiet") == 0
    assert "tolerance = 3.5" in (out / "smoke.toml").read_text()
    assert [g["chunk_runs"] for g in json.loads((out / "manifest.json").read_text())["experiments"][0]["groups"]] == [4]
    expected = runner.run_experiment(C.set_value(C.load(SMOKE), "env.tolerance", 3.5))
    got = results.load(out)["arrays"]
    assert_same_arrays(got, {f"smoke.{k}": v for k, v in expected.arrays.items()})
    default = runner.run_experiment(C.load(SMOKE))
    assert not np.array_equal(default.arrays["final_distance"], expected.arrays["final_distance"])
    # A key the sweep varies cannot be --set (the sweep's values would win).
    capsys.readouterr()
    assert main("--config", SMOKE, "--set", "agent.alpha=0.2", "--out", tmp_path / "x") == 2
    err = capsys.readouterr().err
    assert "agent.alpha" in err and "sweep varies" in err and not (tmp_path / "x").exists()


@pytest.mark.parametrize("extra, needle", [
    (["--max-hours", "1e-9"], "run-steps"),
    (["--memory-gb", "1e-7"], "budget"),
    (["--set", "sweep.chunk_runs=1"], "sweep.chunk_runs"),
    (["--set", 'sweep.plot_axes=["agent.alpha", "agent.gamma"]'], "not swept"),
    (["--devices", "64"], "--devices 64"),
    (["--resume", "nowhere"], "manifest.json"),
])
def test_refused_before_any_work_in_one_line(tmp_path, capsys, extra, needle):
    out = tmp_path / "never"
    argv = ["--config", SMOKE, *extra] + ([] if "--resume" in extra else ["--out", out])
    assert main(*argv) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_flags_are_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        main("--chunk-runs", "x")
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "--chunk-runs" in err and len(err.strip().splitlines()) == 1


def test_forced_plan_and_estimate():
    cfg = smoke()
    with pytest.raises(runner.PlanError, match="per device"):
        runner.plan([cfg], memory_gb=1e-7)
    p = runner.plan([cfg], memory_gb=1e-7, force=True)
    assert p.groups[0].chunk_runs >= 2
    est = runner.run_bytes(p.groups[0].spec, p.groups[0].params)
    assert est["q_tables"] == 3 * 27 * 5 * 4 and est["logs"] == 5 * 17 and est["device"] > est["state"]


@pytest.mark.parametrize("agent,q_bytes", [
    ({"architecture": "centralized"}, 27 * 5 ** 3 * 4),  # one table: 27 states x 125 joint actions
    ({"learner": "lenient"}, 3 * 27 * 5 * 4),  # per-joint tables, plus temperatures of that size
])
def test_estimate_counts_the_learners_own_tables(agent, q_bytes):
    """The memory plan sizes the tables the run really carries: the
    centralized table, and the lenient learner's temperatures (on the device,
    never in the output)."""
    import tomllib  # noqa: PLC0415

    raw = tomllib.loads(Path(SMOKE).read_text())
    raw.pop("sweep", None)
    raw["agent"].update(agent)
    cfg = C.validate(raw, "estimate")
    spec, params = C.train_spec(cfg), C.params(cfg)
    est = runner.run_bytes(spec, params)
    assert est["q_tables"] == q_bytes
    extra = q_bytes if agent.get("learner") == "lenient" else 0  # the temperatures
    assert est["state"] >= q_bytes + extra
    assert est["output"] <= est["state"] - q_bytes - extra  # tables stay on the device unless returned
