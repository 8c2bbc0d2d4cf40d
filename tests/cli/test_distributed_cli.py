"""``python -m dmarl_jax.sweep --distributed`` on two local processes (the
coordinator on 127.0.0.1, a free port; only loopback traffic): the results
of one process, bit for bit; only process 0 writes; a run interrupted on
two processes resumes on one; a process that dies stops the other within
the heartbeat timeout; settings that are missing or inconsistent are one
line, exit 2, nothing written."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from builders import assert_same

from dmarl_jax import config as C
from dmarl_jax.engine import execute, store

ROOT = Path(__file__).resolve().parents[2]
SMOKE = str(C.shipped_path("smoke.toml"))
# 16 chunks of 4 runs (as the fault test): a run can be stopped between them.
LONG = ["--set", "experiment.restarts=16", "--set", "experiment.episodes=12", "--set", "env.max_steps=150"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(i: int, n: int, port: int, out: Path, *extra, env_extra=None):
    env = dict(os.environ, JAX_PLATFORMS="cpu", **(env_extra or {}))
    cmd = [
        sys.executable,
        "-m",
        "dmarl_jax.sweep",
        "--config",
        SMOKE,
        "--chunk-runs",
        "4",
        "--quiet",
        "--distributed",
        "--coordinator",
        f"127.0.0.1:{port}",
        "--num-processes",
        str(n),
        "--process-id",
        str(i),
        "--out",
        str(out),
        *extra,
    ]
    return subprocess.Popen(cmd, cwd=out.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(procs, timeout=120):
    """(returncode, stderr) of each process; any still running at the
    timeout is killed first."""
    outs = []
    for p in procs:
        try:
            _, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
        outs.append((p.returncode, err))
    return outs


def one_process(*sets):
    cfg = C.load(SMOKE)
    for i in range(0, len(sets), 2):
        k, v = sets[i + 1].split("=")
        cfg = C.set_value(cfg, k, C.parse_value(v))
    return {f"smoke.{k}": v for k, v in execute.run_experiment(cfg, chunk_runs=4).arrays.items()}


@pytest.mark.slow
def test_two_processes_give_one_process_results_and_only_process_0_writes(tmp_path):
    port = free_port()
    out0, out1 = tmp_path / "out", tmp_path / "other"  # process 1 is given its own --out: it must stay empty
    procs = [launch(0, 2, port, out0), launch(1, 2, port, out1)]
    (rc0, err0), (rc1, err1) = finish(procs)
    assert rc0 == 0 and rc1 == 0, (err0[-2000:], err1[-2000:])
    assert not out1.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    loaded = store.load(out0)
    assert loaded["meta"]["environment"]["process_count"] == 2
    assert_same(loaded["arrays"], one_process())


@pytest.mark.slow
def test_a_run_stopped_on_two_processes_resumes_on_one(tmp_path):
    port = free_port()
    out = tmp_path / "out"
    procs = [launch(0, 2, port, out, *LONG), launch(1, 2, port, tmp_path / "other", *LONG)]
    end = time.monotonic() + 120
    chunks = out / "chunks"
    while time.monotonic() < end and procs[0].poll() is None:
        if chunks.is_dir() and len(list(chunks.glob("*.npz"))) >= 3:
            break
        time.sleep(0.02)
    for p in procs:
        p.send_signal(signal.SIGKILL)
    finish(procs)
    saved = len(list(chunks.glob("*.npz")))
    assert 3 <= saved < 16 and not store.is_complete(out)
    p = subprocess.run(
        [sys.executable, "-m", "dmarl_jax.sweep", "--resume", str(out), "--quiet"],
        cwd=tmp_path,
        env=dict(os.environ, JAX_PLATFORMS="cpu"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert_same(store.load(out)["arrays"], one_process(*LONG))


@pytest.mark.slow
def test_a_process_that_dies_stops_the_other_within_the_timeout(tmp_path):
    port = free_port()
    out = tmp_path / "out"
    procs = [
        launch(0, 2, port, out, *LONG, "--timeout", "5"),
        launch(1, 2, port, tmp_path / "other", *LONG, "--timeout", "5"),
    ]
    end = time.monotonic() + 120
    while time.monotonic() < end and not (out / "chunks").is_dir():
        time.sleep(0.02)
    procs[1].send_signal(signal.SIGKILL)
    t0 = time.monotonic()
    (rc0, _), _ = finish(procs, timeout=60)
    assert rc0 != 0 and time.monotonic() - t0 < 45  # stopped, well before finish()'s own timeout
    assert not store.is_complete(out)


def test_missing_or_inconsistent_settings_are_one_line_and_write_nothing(tmp_path):
    cases = [
        (["--distributed", "--coordinator", "127.0.0.1:1234"], {}, "--num-processes (or JAX_NUM_PROCESSES)"),
        (["--distributed"], {"JAX_COORDINATOR_ADDRESS": "127.0.0.1:1234"}, "missing"),
        (["--distributed", "--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"], {}, "HOST:PORT"),
        (
            ["--distributed", "--coordinator", "127.0.0.1:1234", "--num-processes", "2", "--process-id", "2"],
            {},
            "process id 2 is not one of the 2 processes",
        ),
        (["--coordinator", "127.0.0.1:1234"], {}, "applies to --distributed runs only"),
    ]
    for args, env, needle in cases:
        out = tmp_path / "never"
        base = {
            k: v
            for k, v in os.environ.items()
            if k not in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")
        }
        env = dict(base, JAX_PLATFORMS="cpu", **env)
        p = subprocess.run(
            [sys.executable, "-m", "dmarl_jax.sweep", "--config", SMOKE, "--out", str(out), *args],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr, (
            args,
            p.stderr,
        )
        assert not out.exists()
