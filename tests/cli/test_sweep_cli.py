"""The main job and sweeps as a user runs them: ``python -m dmarl_jax.sweep``
in-process and in subprocesses, on tiny configs: the results folder,
resume, overrides, devices, and bad input refused in one line with nothing
written."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from builders import assert_same

from dmarl_jax import config as C, sweep
from dmarl_jax.engine import execute, files, resume, store

ROOT = Path(__file__).resolve().parents[2]
SMOKE = str(C.shipped_path("smoke.toml"))


def main(*argv):
    return sweep.main([*map(str, argv)])


def run_cli(*args, cwd=None, env=None):
    env = dict(os.environ, JAX_PLATFORMS="cpu", **(env or {}))
    return subprocess.run(
        [sys.executable, "-m", "dmarl_jax.sweep", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        env=env,
        timeout=600,
    )


@pytest.mark.slow
def test_cli_runs_smoke_config_and_writes_results(tmp_path):
    out = tmp_path / "out"
    p = run_cli(
        "--config",
        str(C.shipped_path("smoke.toml")),
        "--set",
        "experiment.restarts=3",
        "--out",
        str(out),
        "--quiet",
    )
    assert p.returncode == 0, p.stderr
    # --quiet: no progress bar and no status lines (a dependency's own
    # warnings may still reach stderr).
    assert "compiling" not in p.stderr and "chunk/s" not in p.stderr and "run-steps/s" not in p.stderr
    assert "smoke" in p.stdout and f"results written to {out}" in p.stdout
    loaded = store.load(out)
    assert loaded["meta"]["complete"] is True
    assert len(loaded["summary"]) == 4  # 2 alphas x 2 exponents
    assert loaded["arrays"]["smoke.steps"].shape == (4, 3, 5)  # settings x restarts (--set) x episodes
    assert {r["agent.alpha"] for r in loaded["summary"]} == {0.1, 0.5}
    saved = (out / "smoke.toml").read_text()
    assert "restarts = 3" in saved
    assert json.loads((out / "meta.json").read_text())["environment"]["jax"]


@pytest.mark.slow
def test_cli_same_config_same_numbers(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        p = run_cli("--config", str(C.shipped_path("smoke.toml")), "--out", str(d), "--quiet")
        assert p.returncode == 0, p.stderr
    za, zb = store.load(a)["arrays"], store.load(b)["arrays"]
    assert za.keys() == zb.keys()
    for k in za:
        np.testing.assert_array_equal(za[k], zb[k])


@pytest.mark.slow
def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[agent]\nalpah = 0.3\n")
    out = tmp_path / "never"
    p = run_cli("--config", str(bad), "--out", str(out))
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "agent.alpah" in lines[0] and "did you mean 'alpha'" in lines[0]
    assert not out.exists()
    p = run_cli("--config", str(C.shipped_path("smoke.toml")), "--set", "agent.alpha=-1", "--out", str(out))
    assert p.returncode == 2 and "agent.alpha" in p.stderr and "(0, 1]" in p.stderr
    assert not out.exists()


@pytest.mark.slow
def test_four_virtual_devices_give_the_results_of_one(tmp_path):
    out = tmp_path / "four"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=4")
    # 6 runs per chunk on 4 devices: padded to 8, two per device.
    p = subprocess.run(
        [sys.executable, "-m", "dmarl_jax.sweep", "--config", SMOKE, "--out", str(out), "--quiet", "--chunk-runs", "6"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    loaded = store.load(out)
    assert loaded["meta"]["environment"]["devices_used"] == [f"cpu:{i}" for i in range(4)]
    one = execute.run_experiment(C.load(SMOKE), n_devices=1, chunk_runs=16)
    assert_same(loaded["arrays"], {f"smoke.{k}": v for k, v in one.arrays.items()})


def test_results_folder_and_resume_after_an_interruption(tmp_path, monkeypatch, capsys):
    full, cut = tmp_path / "full", tmp_path / "cut"
    args = ["--config", SMOKE, "--set", "experiment.restarts=5", "--chunk-runs", "4", "--quiet"]
    assert main(*args, "--out", full) == 0
    table = capsys.readouterr().out
    assert "95% CI" in table and "rank" in table and "agent.alpha" in table

    # The folder a notebook reads.
    loaded = store.load(full)
    meta = loaded["meta"]
    assert meta["complete"] is True and meta["chunks"] == 5
    env = meta["environment"]
    assert env["jax"] and env["numpy"] and env["devices"] and "git_revision" in env
    assert meta["compile_s"] >= 0 and meta["run_s"] > 0 and meta["experiments"][0]["run_steps"] > 0
    assert (full / "smoke.toml").is_file() and "restarts = 5" in (full / "smoke.toml").read_text()
    rows = loaded["summary"]
    assert len(rows) == 4 and {
        "agent.alpha",
        "reward.n",
        "mean",
        "ci_low",
        "ci_high",
        "converged",
        "first_streak.mean",
    } <= set(rows[0])
    assert loaded["arrays"]["smoke.steps"].shape == (4, 5, 5)
    for png in meta["plots"]:
        assert (full / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"plots/smoke_heatmap.png", "plots/smoke_curves.png"} == set(meta["plots"])
    assert not list(full.rglob("*.tmp"))

    # Interrupt after two of the five chunks (Ctrl-C reaches Python between chunks).
    real = execute.run_chunk
    calls = []

    def flaky(*a, **k):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(execute, "run_chunk", flaky)
    assert main(*args, "--out", cut) == 130
    assert "--resume" in capsys.readouterr().err
    assert len(list((cut / "chunks").glob("*.npz"))) == 2
    assert not store.is_complete(cut)
    with pytest.raises(store.IncompleteResultsError, match="--resume"):
        store.load(cut)
    assert store.load(cut, allow_incomplete=True)["meta"]["complete"] is False
    assert not (cut / "store.npz").exists() and not (cut / "summary.csv").exists()

    calls.clear()
    monkeypatch.setattr(execute, "run_chunk", lambda *a, **k: calls.append(1) or real(*a, **k))
    assert main("--resume", cut, "--quiet") == 0
    assert len(calls) == 3  # only the missing chunks
    resumed = store.load(cut)
    assert resumed["meta"]["resumed"] == 1
    assert_same(loaded["arrays"], resumed["arrays"])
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
    monkeypatch.setattr(resume, "code_fingerprint", lambda: "another")
    assert main("--resume", cut) == 2
    assert "code" in capsys.readouterr().err
    assert main("--resume", cut, "--force", "--quiet") == 0


def test_set_overrides_reach_the_run(tmp_path, capsys):
    out = tmp_path / "set"
    assert (
        main("--config", SMOKE, "--set", "env.tolerance=3.5", "--set", "sweep.chunk_runs=4", "--out", out, "--quiet")
        == 0
    )
    assert "tolerance = 3.5" in (out / "smoke.toml").read_text()
    assert [g["chunk_runs"] for g in json.loads((out / "manifest.json").read_text())["experiments"][0]["groups"]] == [4]
    expected = execute.run_experiment(C.set_value(C.load(SMOKE), "env.tolerance", 3.5))
    got = store.load(out)["arrays"]
    assert_same(got, {f"smoke.{k}": v for k, v in expected.arrays.items()})
    default = execute.run_experiment(C.load(SMOKE))
    assert not np.array_equal(default.arrays["final_distance"], expected.arrays["final_distance"])
    # A key the sweep varies cannot be --set (the sweep's values would win).
    capsys.readouterr()
    assert main("--config", SMOKE, "--set", "agent.alpha=0.2", "--out", tmp_path / "x") == 2
    err = capsys.readouterr().err
    assert "agent.alpha" in err and "sweep varies" in err and not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--max-hours", "1e-9"], "run-steps"),
        (["--memory-gb", "1e-7"], "budget"),
        (["--set", "sweep.chunk_runs=1"], "sweep.chunk_runs"),
        (["--set", 'sweep.plot_axes=["agent.alpha", "agent.gamma"]'], "not swept"),
        (["--devices", "64"], "--devices 64"),
        (["--resume", "nowhere"], "manifest.json"),
    ],
)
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


CLI_BAD = [
    ("[agent]\nalpah = 0.3\n", (), "did you mean 'alpha'"),
    ("[agent\nalpha = ", (), "not valid TOML"),
    ("[agent]\nalpha = inf\n", (), "agent.alpha: expected a finite number"),
    ("[sweep]\ngrid = {}\n", (), "sweep.grid must be a non-empty table"),
    ("[reward]\nn = 30.0\n", (), "Q values could reach"),
    ("", ("--set", "agent.alpah=0.3"), "--set agent.alpah: unknown key agent.alpah (did you mean 'alpha'?)"),
    ("", ("--set", "agent.alpha"), "expected KEY=VALUE"),
    ("", ("--set", "reward.kind=sparse"), "reward.kind: 'sparse' is not allowed; allowed: "),
    ("", ("--set", "experiment.seed=-3"), "experiment.seed: -3 is out of range"),
    ("", ("--set", "env.max_steps=[1, 2]"), "env.max_steps: expected an integer (one value"),
    ("[experiment]\nseed = " + "1" * 5000 + "\n", (), "experiment.seed: an integer of more than 4,300 digits"),
    ("", ("--set", "experiment.seed=" + "1" * 5000), "--set experiment.seed: an integer of more than 4,300"),
]


@pytest.mark.parametrize("text, extra, needle", CLI_BAD, ids=[n[:30] for _, _, n in CLI_BAD])
def test_cli_main_refuses_with_one_line_and_writes_nothing(tmp_path, capsys, text, extra, needle):
    path = tmp_path / "user.toml"
    path.write_text(text)
    out = tmp_path / "results"
    assert sweep.main(["--config", str(path), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and needle in err[0], err
    assert not out.exists()


@pytest.mark.slow
def test_cli_missing_file_in_a_real_process(tmp_path):
    # One real process: the exit status, and no traceback on stderr.
    out = tmp_path / "results"
    p = subprocess.run(
        [sys.executable, "-m", "dmarl_jax.sweep", "--config", str(tmp_path / "nope.toml"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr
    line = p.stderr.strip()
    assert "\n" not in line and line.startswith(f"error: {tmp_path / 'nope.toml'}: no such config file; allowed: ")
    assert not out.exists()


def test_resume_repairs_a_damaged_results_file_and_chunk(tmp_path, capsys):
    out = tmp_path / "r"
    assert main("--config", SMOKE, "--chunk-runs", "4", "--out", out, "--quiet") == 0
    want = store.load(out)["arrays"]
    data = (out / "results.npz").read_bytes()
    (out / "results.npz").write_bytes(data[: len(data) // 3])
    chunk = sorted((out / "chunks").glob("*.npz"))[1]
    chunk.write_bytes(chunk.read_bytes()[:100])
    with pytest.raises(store.CorruptResultsError, match="--resume"):
        store.load(out)
    capsys.readouterr()
    assert main("--resume", out, "--quiet") == 0
    assert_same(store.load(out)["arrays"], want)


def test_a_random_sweep_is_reproducible_seeded_and_resumable(tmp_path, monkeypatch, capsys):
    def random_sweep(seed):
        return [
            "--config",
            SMOKE,
            "--set",
            'sweep.random={"agent.alpha" = [0.05, 0.9]}',
            "--set",
            "sweep.samples=5",
            "--set",
            f"sweep.sample_seed={seed}",
            "--chunk-runs",
            "4",
            "--quiet",
        ]

    assert main(*random_sweep(3), "--out", tmp_path / "a") == 0
    a = store.load(tmp_path / "a")
    alphas = [r["agent.alpha"] for r in a["summary"]]
    assert len(set(alphas)) == 5 and all(0.05 <= x <= 0.9 for x in alphas)
    assert main(*random_sweep(4), "--out", tmp_path / "c") == 0
    assert [r["agent.alpha"] for r in store.load(tmp_path / "c")["summary"]] != alphas
    # The same seed again, interrupted after two chunks and resumed: the same numbers.
    real = execute.run_chunk
    calls = []

    def flaky(*args, **kw):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(execute, "run_chunk", flaky)
    assert main(*random_sweep(3), "--out", tmp_path / "b") == 130
    monkeypatch.setattr(execute, "run_chunk", real)
    assert main("--resume", tmp_path / "b", "--quiet") == 0
    b = store.load(tmp_path / "b")
    assert [r["agent.alpha"] for r in b["summary"]] == alphas
    assert_same(b["arrays"], a["arrays"])
    capsys.readouterr()


def test_io_failures_are_one_line_and_leave_a_resumable_folder(tmp_path, monkeypatch, capsys):
    import errno
    import shutil

    out = tmp_path / "full"
    real = files.atomic_save_npz
    saved = []

    def fill_up(path, arrays, compress=False):
        if len(saved) == 2:  # the third chunk finds the disk full
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        saved.append(path)
        return real(path, arrays, compress)

    monkeypatch.setattr(files, "atomic_save_npz", fill_up)
    assert main("--config", SMOKE, "--chunk-runs", "4", "--out", out, "--quiet") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: cannot write ") and "No space left on device" in err[0]
    assert f"--resume {out}" in err[0] and "Traceback" not in err[0]
    assert len(list((out / "chunks").glob("*.npz"))) == 2 and not store.is_complete(out)
    monkeypatch.setattr(files, "atomic_save_npz", real)
    assert main("--resume", out, "--quiet") == 0
    assert_same(
        store.load(out)["arrays"],
        {f"smoke.{k}": v for k, v in execute.run_experiment(C.load(SMOKE), chunk_runs=4).arrays.items()},
    )
    # A folder removed while the sweep runs stops it too (it is not created again).
    gone = tmp_path / "gone"
    removed = []

    def remove_then_save(path, arrays, compress=False):
        if not removed:
            shutil.rmtree(gone)
            removed.append(1)
        return real(path, arrays, compress)

    monkeypatch.setattr(files, "atomic_save_npz", remove_then_save)
    capsys.readouterr()
    assert main("--config", SMOKE, "--chunk-runs", "4", "--out", gone, "--quiet") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0] and not gone.exists()


def test_shards_merged_equal_one_sweep(tmp_path, capsys):
    assert main("--config", SMOKE, "--chunk-runs", "4", "--out", tmp_path / "whole", "--quiet") == 0
    for k in range(3):  # 4 settings in 3 shards: 2, 1 and 1 settings
        assert (
            main("--config", SMOKE, "--chunk-runs", "4", "--shard", f"{k}/3", "--out", tmp_path / f"s{k}", "--quiet")
            == 0
        )
    assert len(store.load(tmp_path / "s0")["summary"]) == 2
    capsys.readouterr()
    # A shard resumes as itself; another --shard is refused.
    assert main("--resume", tmp_path / "s1", "--shard", "0/3") == 2
    assert "runs shard 1/3" in capsys.readouterr().err
    assert main("--merge", tmp_path / "s0", tmp_path / "s1", "--out", tmp_path / "m") == 2
    assert "each of 0/N to N-1/N once" in capsys.readouterr().err and not (tmp_path / "m").exists()
    assert main("--merge", tmp_path / "s2", tmp_path / "s0", tmp_path / "s1", "--out", tmp_path / "m", "--quiet") == 0
    whole, merged = store.load(tmp_path / "whole"), store.load(tmp_path / "m")
    assert_same(merged["arrays"], whole["arrays"])
    assert (tmp_path / "m" / "summary.csv").read_bytes() == (tmp_path / "whole" / "summary.csv").read_bytes()
    assert merged["meta"]["shards"] == ["0/3", "1/3", "2/3"] and merged["meta"]["complete"] is True
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main("--merge", tmp_path / "s0", "--config", SMOKE, "--out", tmp_path / "x")
    assert main("--config", SMOKE, "--shard", "3/3", "--out", tmp_path / "y") == 2
    assert "expected K/N with 0 <= K < N" in capsys.readouterr().err
