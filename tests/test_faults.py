"""A sweep killed at any moment: its folder is never presented as complete
when it is not, and --resume then gives the results of an uninterrupted
run, bit for bit."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dmarl_jax import config as C, sweep
from dmarl_jax.engine import execute, files, store as results
from dmarl_jax.report import tables

ROOT = Path(__file__).resolve().parents[1]
SMOKE = str(C.shipped_path("smoke.toml"))
# 16 chunks of 4 runs, each a few tens of milliseconds: kills can land
# between and during chunk writes.
SETS = ["experiment.restarts=16", "experiment.episodes=12", "env.max_steps=150"]


def expected():
    """The uninterrupted run, in memory: arrays and summary.csv text."""
    cfg = C.load(SMOKE)
    for item in SETS:
        k, v = item.split("=")
        cfg = C.set_value(cfg, k, C.parse_value(v))
    res = execute.run_experiment(cfg, chunk_runs=8)
    arrays = {f"smoke.{k}": v for k, v in res.arrays.items()}
    return arrays, files.csv_text(tables.summary_rows(res))


def check_folder(folder: Path, want_arrays, want_csv):
    """What a reader may see after a kill: a complete folder equal to the
    uninterrupted run, or one that every reader refuses."""
    if results.is_complete(folder):
        loaded = results.load(folder)
        assert sorted(loaded["arrays"]) == sorted(want_arrays)
        for k, v in want_arrays.items():
            np.testing.assert_array_equal(loaded["arrays"][k], v, err_msg=k)
        assert (folder / "summary.csv").read_text() == want_csv
        return True
    with pytest.raises(results.IncompleteResultsError):
        results.load(folder)
    # Every chunk on disk is whole (atomic writes): it loads, or it is not there.
    for p in (folder / "chunks").glob("*.npz") if (folder / "chunks").is_dir() else ():
        with np.load(p) as z:
            assert "steps" in z.files
    return False


def launch(folder: Path):
    resume = (folder / "manifest.json").exists()
    cmd = [sys.executable, "-m", "dmarl_jax.sweep", "--quiet"]
    if resume:
        cmd += ["--resume", str(folder)]
    else:
        cmd += ["--config", SMOKE, *[a for s in SETS for a in ("--set", s)], "--chunk-runs", "4", "--out", str(folder)]
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def n_chunks(folder: Path) -> int:
    d = folder / "chunks"
    return len(list(d.glob("*.npz"))) if d.is_dir() else 0


def wait_for_chunks(proc, folder: Path, n: int, timeout: float = 120.0):
    end = time.monotonic() + timeout
    while n_chunks(folder) < n and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.005)


def communicate(proc, timeout):
    """proc's (stdout, stderr); a process still running when ``timeout``
    expires is killed (and reaped) before the test fails."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume(tmp_path):
    """The kill moments come from a seed, printed (and named in any failure);
    DMARL_FAULT_SEED=<seed> replays the same choices."""
    want_arrays, want_csv = expected()
    folder = tmp_path / "sweep"
    seed = int(os.environ.get("DMARL_FAULT_SEED") or int.from_bytes(os.urandom(4), "little"))
    print(f"DMARL_FAULT_SEED={seed}")
    rng = random.Random(seed)
    kills = []
    # Three kills: one at a random moment of start-up (often before the
    # manifest exists), two at random moments while chunks are being saved.
    for k in range(3):
        proc = launch(folder)
        try:
            if k == 0:
                time.sleep(rng.uniform(0.3, 3.0))
            else:
                wait_for_chunks(proc, folder, n_chunks(folder) + rng.randint(1, 3))
                time.sleep(rng.uniform(0.0, 0.15))
        finally:
            proc.send_signal(signal.SIGKILL)
            communicate(proc, 60)
        kills.append((n_chunks(folder), results.is_complete(folder)))
        check_folder(folder, want_arrays, want_csv)
    proc = launch(folder)
    _, err = communicate(proc, 300)
    assert proc.returncode == 0, f"kills (chunks on disk, complete) {kills}, DMARL_FAULT_SEED={seed}: {err}"
    assert check_folder(folder, want_arrays, want_csv), f"kills {kills}, DMARL_FAULT_SEED={seed}"
    meta = results.load(folder)["meta"]
    assert meta["complete"] is True and meta["sessions"][-1]["state"] == "finished"
    assert not list(folder.rglob("*.tmp"))
    print("kills (chunks on disk, complete):", kills, f"DMARL_FAULT_SEED={seed}")


def test_a_crash_while_writing_the_final_files_leaves_the_folder_incomplete(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "crash"
    real = files.atomic_write_bytes

    def crash_on_results(path, data):
        if Path(path).name == "results.npz":
            real(path, data)  # written, but meta.json not yet
            raise KeyboardInterrupt
        return real(path, data)

    monkeypatch.setattr(files, "atomic_write_bytes", crash_on_results)
    argv = ["--config", SMOKE, "--chunk-runs", "4", "--out", str(folder), "--quiet"]
    assert sweep.main(argv) == 130
    assert (folder / "results.npz").exists() and (folder / "summary.csv").exists()
    assert not results.is_complete(folder)
    with pytest.raises(results.IncompleteResultsError):
        results.load(folder)
    monkeypatch.setattr(files, "atomic_write_bytes", real)
    assert sweep.main(["--resume", str(folder), "--quiet"]) == 0
    loaded = results.load(folder)
    ref = execute.run_experiment(C.load(SMOKE), chunk_runs=4)
    for k, v in ref.arrays.items():
        np.testing.assert_array_equal(loaded["arrays"][f"smoke.{k}"], v)
    capsys.readouterr()
