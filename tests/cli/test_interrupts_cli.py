"""Ctrl-C and SIGTERM sent to the command lines other than the sweep's (its
own test is in test_results_folder.py): exit 130 or 143 with one line and
no traceback, whether the signal lands while the command loads JAX, traces
or compiles, or computes, and nothing half-written left behind."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dmarl_jax import config as C, sweep
from dmarl_jax.engine import owned, store

SMOKE = C.shipped_path("smoke.toml")
CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


def _catches(pid: int, sig: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next((line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), "0")
    return bool(int(caught, 16) & (1 << (sig - 1)))


def interrupt(args, sig, delay: float, after: str | Path | None = None) -> str:
    """Runs ``python -m <args>`` in the background of a shell (SIGINT ignored, as
    there), sends ``sig`` ``delay`` seconds after the command can catch it (or
    after it printed a line starting with ``after``, or once a PNG stands in
    the folder ``after``), and checks the exit: the signal's status, a line
    saying so, no traceback. Returns stderr."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    p = subprocess.Popen(
        ["sh", "-c", "trap '' INT; exec \"$@\"", "sh", sys.executable, "-m", *map(str, args)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Before the interpreter runs the package's first lines nothing can catch a signal (Linux shows
    # a caught one in /proc); from then on every moment counts.
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not _catches(p.pid, sig):
        time.sleep(0.01)
    if isinstance(after, Path):
        while time.monotonic() < deadline and not any(after.glob("*.png")):
            time.sleep(0.01)
    elif after is not None:
        assert p.stdout is not None
        for line in p.stdout:
            if line.startswith(after):
                break
    time.sleep(delay)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == CODES[sig], err
    assert "Traceback" not in err and "Exception ignored" not in err and "interrupted" in err, err
    return err


def leftovers(folder: Path) -> list[str]:
    """What an interrupted command left in ``folder``, less the empty lock
    file a writer holds (a folder with only that counts as empty)."""
    if not folder.exists():
        return []
    return sorted(p.name for p in folder.iterdir() if not (p.name == ".lock" and p.stat().st_size == 0))


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig,delay,after",
    [
        (signal.SIGINT, 0.3, None),  # while it loads JAX
        (signal.SIGINT, 1.0, "PPO on"),  # tracing or XLA's compiling
        (signal.SIGTERM, 1.0, "PPO on"),
    ],
)
def test_the_ppo_command_stops_at_any_moment(tmp_path, sig, delay, after):
    out = tmp_path / "ppo"
    args = ["dmarl_jax.baselines.ppo", "--seeds", "2", "--total-steps", "1024", "--set", "num_envs=4", "--out", out]
    err = interrupt(args, sig, delay, after)
    assert leftovers(out) == [], err


@pytest.mark.slow
@pytest.mark.parametrize("sig,delay", [(signal.SIGINT, 0.3), (signal.SIGTERM, 4.0)])
def test_the_control_command_stops_at_any_moment(tmp_path, sig, delay):
    saved = tmp_path / "ctl.npz"
    args = ["dmarl_jax.control", "--config", "paper_planar", "--set", "experiment.restarts=256", "--goals", "5"]
    interrupt([*args, "--save", saved], sig, delay)
    assert leftovers(tmp_path) == []


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("interrupts") / "run"
    assert sweep.main(["--config", str(SMOKE), "--set", "experiment.restarts=2", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig,delay,after", [(signal.SIGINT, 0.0, "first figure"), (signal.SIGTERM, 0.3, None)])
def test_the_plots_command_leaves_only_whole_figures(finished, tmp_path, sig, delay, after):
    figs = tmp_path / "figs"
    # At 300 dpi the next figure takes seconds to draw: a signal sent once the first is written lands
    # while the command draws, never in the interpreter's exit.
    args = ["dmarl_jax.plots", finished, "--out", figs, "--dpi", "300"]
    # The command prints the paths once all are written: the first figure's file, not its line, is the cue.
    interrupt(args, sig, delay, after and figs)
    names = leftovers(figs)
    pngs = [n for n in names if n.endswith(".png")]
    for name in pngs:
        assert (figs / name).read_bytes().endswith(b"IEND\xaeB`\x82"), name
    assert set(names) - set(pngs) <= {owned.LEDGER}, names  # no temporary file, nothing else
    if pngs:  # each figure written is recorded as the library's, in a whole, sealed ledger
        assert set(pngs) <= set(store.read_json(figs / owned.LEDGER, required=("files",))["files"])
    if after:
        assert pngs, "the signal came after the first figure was written"
