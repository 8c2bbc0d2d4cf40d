"""The results folder as a careless or hostile user meets it: a user's files
are never touched, shards of different experiments never merge, and every
file of a finished or interrupted folder, damaged in any of several ways,
is named when it is read, and ``--resume`` rebuilds the folder to the
arrays of an uninterrupted run, bit for bit."""

import os
import shutil
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from builders import assert_same, files_too_large

from dmarl_jax import config as C, sweep
from dmarl_jax.engine import execute, files, folder, owned, resume, store

SMOKE = C.shipped_path("smoke.toml")
ARGS = ["--config", str(SMOKE), "--chunk-runs", "4", "--quiet"]  # 4 settings x 2 restarts: 2 chunks


def main(*argv):
    return sweep.main([*map(str, argv)])


@pytest.fixture(scope="module", autouse=True)
def one_program():
    """Every run of this module counts as one program (the code fingerprint
    read once), as it is for a user between a run and its resume."""
    code = folder.code_fingerprint()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(folder, "code_fingerprint", lambda: code)
        mp.setattr(resume, "code_fingerprint", lambda: code)
        yield


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """(folder, arrays) of one uninterrupted run; tests copy the folder."""
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(*ARGS, "--out", out) == 0
    return out, store.load(out)["arrays"]


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory, finished):
    """A folder interrupted after its first chunk."""
    out = tmp_path_factory.mktemp("interrupted") / "run"
    real = execute.run_chunk
    calls = []

    def once(*a, **k):
        if calls:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*a, **k)

    execute.run_chunk = once
    try:
        assert main(*ARGS, "--out", out) == 130
    finally:
        execute.run_chunk = real
    assert len(list((out / "chunks").glob("*.npz"))) == 1 and not store.is_complete(out)
    return out


def test_a_config_kept_in_the_out_folder_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    mine = out / "smoke.toml"
    mine.write_text("# my notes\n" + SMOKE.read_text())
    before = mine.read_bytes()
    assert main("--config", mine, "--set", "experiment.restarts=2", "--out", out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write ('smoke.toml')" in err[0] and "choose another --out" in err[0]
    assert mine.read_bytes() == before and sorted(p.name for p in out.iterdir()) == ["smoke.toml"]


def _edited_copy(saved: Path) -> str:
    """A saved config as a user edits a copy of it: the library's header
    line kept, a comment added and a value changed."""
    text = saved.read_text()
    head, _, body = text.partition("\n")
    assert folder.own_config(saved) is not None and "episodes = 5" in body
    return f"{head}\n# my variant\n{body.replace('episodes = 5', 'episodes = 6', 1)}"


def test_an_edited_copy_of_a_saved_config_is_never_overwritten(tmp_path, finished, capsys):
    # Alone in a folder of its own, run with --out on that folder.
    out = tmp_path / "variant"
    out.mkdir()
    mine = out / "smoke.toml"
    mine.write_text(_edited_copy(finished[0] / "smoke.toml"))
    before = mine.read_bytes()
    assert main("--config", mine, "--set", "experiment.restarts=2", "--out", out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not write ('smoke.toml')" in err[0]
    assert mine.read_bytes() == before and sorted(p.name for p in out.iterdir()) == ["smoke.toml"]
    # In a folder the library wrote (a sweep stopped before its manifest), edited there.
    early = tmp_path / "early"
    folder.write_configs(early, ["smoke"], [SMOKE.read_text()])
    ledger = (early / owned.LEDGER).read_bytes()
    (early / "smoke.toml").write_text(_edited_copy(early / "smoke.toml"))
    before = (early / "smoke.toml").read_bytes()
    assert main("--config", early / "smoke.toml", "--set", "experiment.restarts=2", "--out", early) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{early / 'smoke.toml'}: exists and is not a file dmarl_jax wrote" in err[0]
    assert (early / "smoke.toml").read_bytes() == before and (early / owned.LEDGER).read_bytes() == ledger
    assert not (early / "manifest.json").exists()


def test_a_folder_written_before_the_ledger_resumes_and_rewrites_its_plots(tmp_path, finished, capsys):
    out = tmp_path / "old"
    shutil.copytree(finished[0], out)
    for p in (out / owned.LEDGER, out / "plots" / owned.LEDGER):
        p.unlink()
    (out / "plots" / "notes.txt").write_text("mine")
    pngs = {p.name: p.read_bytes() for p in (out / "plots").glob("*.png")}
    assert pngs
    (out / "summary.csv").write_text("damaged")  # the final files are written again, plots too
    assert main("--resume", out, "--quiet") == 0
    capsys.readouterr()
    meta = store.load(out)["meta"]
    assert meta["plot_errors"] == [] and sorted(Path(p).name for p in meta["plots"]) == sorted(pngs)
    assert (out / "plots" / "notes.txt").read_text() == "mine"
    assert_same(store.load(out)["arrays"], finished[1])


def test_a_write_that_fails_names_the_file(tmp_path, finished, capsys, monkeypatch):
    out = tmp_path / "o"
    shutil.copytree(finished[0], out)
    (out / "summary.csv").write_text("damaged")  # the final files are written again
    files_too_large(monkeypatch, lambda path: path.name == "results.npz")
    assert main("--resume", out, "--quiet") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: cannot write {out / 'results.npz'}: File too large;")
    assert f"--resume {out}" in err[0]


def test_user_files_named_like_temporaries_survive_runs_and_resumes(tmp_path, interrupted, capsys):
    out = tmp_path / "run"
    shutil.copytree(interrupted, out)
    theirs = [out / "notes.tmp", out / ".draft.tmp", out / "chunks" / "mine.tmp", out / "README"]
    for p in theirs:
        p.write_text("keep me")
    assert main("--resume", out, "--quiet") == 0
    assert all(p.read_text() == "keep me" for p in theirs)
    capsys.readouterr()


def test_merge_refuses_shards_of_different_experiment_lists(tmp_path, capsys):
    other = tmp_path / "other.toml"
    other.write_text(SMOKE.read_text().replace('name = "smoke"', 'name = "other"'))
    assert 'name = "other"' in other.read_text()
    assert main(*ARGS, "--shard", "0/2", "--out", tmp_path / "s0") == 0
    assert main(*ARGS, "--config", other, "--shard", "1/2", "--out", tmp_path / "s1") == 0
    capsys.readouterr()
    assert main("--merge", tmp_path / "s0", tmp_path / "s1", "--out", tmp_path / "m") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "['smoke']" in err[0] and "['smoke', 'other']" in err[0] and "'other'" in err[0]
    assert not (tmp_path / "m").exists()


def test_a_merged_folder_is_repaired_by_resume(tmp_path, finished, capsys):
    for k in range(2):
        assert main(*ARGS, "--shard", f"{k}/2", "--out", tmp_path / f"s{k}") == 0
    m = tmp_path / "m"
    assert main("--merge", tmp_path / "s0", tmp_path / "s1", "--out", m, "--quiet") == 0
    data = (m / "results.npz").read_bytes()
    (m / "results.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(store.CorruptResultsError, match=rf"--resume {m}"):
        store.load(m)
    assert main("--resume", m, "--quiet") == 0
    assert_same(store.load(m)["arrays"], finished[1])
    capsys.readouterr()


# -- the corruption suite -------------------------------------------------------


def _truncate_random(path, rng):
    data = path.read_bytes()
    path.write_bytes(data[: int(rng.integers(0, len(data)))])


def _truncate_line_end(path, rng):
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[: int(rng.integers(1, max(len(lines) - 1, 2)))]))


def _another_shape(path, rng):
    """A valid file of the same kind with other content."""
    if path.suffix == ".npz":
        files.atomic_save_npz(path, {"steps": np.zeros((3, 2), np.int32), "_plan": np.asarray("x")})
    elif path.suffix == ".json":
        path.write_text('{"version": 2, "complete": true, "experiments": []}')
    elif path.suffix == ".csv":
        path.write_text("experiment,setting\nsmoke,0\n")
    elif path.suffix == ".toml":
        path.write_text(SMOKE.read_text().replace("restarts = 2", "restarts = 3"))
    else:
        path.write_text("0" * 64 + "  smoke-0-0.npz\n")


def _edit_in_place(path, rng):
    """One byte changed (a digit, where there is one: the file still parses)."""
    data = bytearray(path.read_bytes())
    digits = [i for i, b in enumerate(data) if chr(b).isdigit()]
    i = int(rng.choice(digits)) if digits else int(rng.integers(0, len(data)))
    data[i] = ord("7") if data[i] != ord("7") else ord("3")
    path.write_bytes(bytes(data))


DAMAGES = {
    "truncated": _truncate_random,
    "cut at a line end": _truncate_line_end,
    "another shape": _another_shape,
    "edited": _edit_in_place,
}
FINAL = ["summary.csv", "results.npz", "meta.json", "smoke.toml"]
#: What --resume says of each damaged file.
NAMED = {
    "summary.csv": "summary.csv",
    "results.npz": "results.npz",
    "meta.json": "meta.json",
    "smoke.toml": "smoke.toml is missing or not the config the sweep saved",
    "manifest.json": "manifest.json",
    "chunks/smoke-0-0.npz": "chunk smoke-0-0: ",
    "chunks/smoke-0-1.npz": "chunk smoke-0-1: ",
    "chunks/SHA256SUMS": "chunk smoke-0-",
}
WORKING = ["manifest.json", "chunks/smoke-0-0.npz", "chunks/smoke-0-1.npz", "chunks/SHA256SUMS"]


@pytest.mark.parametrize("damage", DAMAGES)
@pytest.mark.parametrize("name", FINAL + WORKING)
def test_a_damaged_finished_folder_is_named_and_resume_restores_it(tmp_path, finished, capsys, name, damage):
    src, want = finished
    out = tmp_path / "run"
    shutil.copytree(src, out)
    rng = np.random.default_rng(zlib.crc32(f"{name} {damage}".encode()))
    DAMAGES[damage](out / name, rng)
    if name in FINAL:  # the files a reader reads are checked there
        with pytest.raises(store.CorruptResultsError, match=rf"{os.path.basename(name)}.*--resume {out}"):
            folder.load_experiments(out)
    capsys.readouterr()
    assert main("--resume", out) == 0
    err = capsys.readouterr().err
    assert NAMED[name] in err, err
    assert_same(store.load(out)["arrays"], want)
    folder.load_experiments(out)


@pytest.mark.parametrize("damage", DAMAGES)
@pytest.mark.parametrize(
    "name", ["meta.json", "smoke.toml", "manifest.json", "chunks/smoke-0-0.npz", "chunks/SHA256SUMS"]
)
def test_a_damaged_interrupted_folder_resumes_to_the_same_arrays(tmp_path, finished, interrupted, capsys, name, damage):
    out = tmp_path / "run"
    shutil.copytree(interrupted, out)
    rng = np.random.default_rng(zlib.crc32(f"{name} {damage} interrupted".encode()))
    DAMAGES[damage](out / name, rng)
    with pytest.raises(store.ResultsError, match=rf"--resume {out}"):
        store.load(out)
    assert main("--resume", out, "--quiet") == 0
    assert_same(store.load(out)["arrays"], finished[1])
    capsys.readouterr()


def test_resume_keeps_your_edit_of_a_saved_config_beside_the_restored_one(tmp_path, finished, capsys):
    src, want = finished
    out = tmp_path / "run"
    shutil.copytree(src, out)
    (out / "smoke.toml.found-1").write_text("a file of yours\n")
    edited = (out / "smoke.toml").read_text().replace("\n", "\n# my note\n", 1).encode()
    (out / "smoke.toml").write_bytes(edited)
    capsys.readouterr()
    assert main("--resume", out) == 0
    err = capsys.readouterr().err
    assert f"kept as {out / 'smoke.toml.found-2'}" in err, err
    assert (out / "smoke.toml.found-2").read_bytes() == edited
    assert (out / "smoke.toml.found-1").read_text() == "a file of yours\n"
    assert (out / "smoke.toml").read_bytes() == (src / "smoke.toml").read_bytes()
    assert_same(store.load(out)["arrays"], want)


def test_a_folder_stopped_before_its_manifest_says_to_start_again(tmp_path, capsys):
    out = tmp_path / "early"
    out.mkdir()
    (out / ".lock").write_text("")
    folder.write_configs(out, ["smoke"], [SMOKE.read_text()])
    assert main("--resume", out) == 2
    err = capsys.readouterr().err
    assert f"start it again with --out {out}" in err
    assert main(*ARGS, "--out", out) == 0  # and that command works
    capsys.readouterr()


# -- interrupts -----------------------------------------------------------------------


def _catches_sigint(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next((line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), "0")
    return bool(int(caught, 16) & (1 << (signal.SIGINT - 1)))


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.5, 3.0])
def test_ctrl_c_at_any_moment_stops_with_exit_130(tmp_path, delay):
    out = tmp_path / "run"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    # Started in the background of a shell, where SIGINT is ignored by default. The run (1,024 restarts
    # in chunks of 4) lasts several seconds past the longest delay even on an idle machine, so that
    # every delay lands while it runs rather than in the interpreter's exit.
    cmd = [
        sys.executable,
        "-m",
        "dmarl_jax.sweep",
        "--config",
        str(SMOKE),
        "--set",
        "experiment.restarts=1024",
        "--set",
        "experiment.episodes=50",
        "--chunk-runs",
        "4",
        "--out",
        str(out),
        "--quiet",
    ]
    p = subprocess.Popen(
        ["sh", "-c", "trap '' INT; exec \"$@\"", "sh", *cmd],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Before the interpreter runs the command's first lines nothing can catch a signal; from then on
    # (Linux shows it in /proc: SIGINT, signal 2, in the caught mask) every moment counts.
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not _catches_sigint(p.pid):
        time.sleep(0.01)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    if (out / "manifest.json").exists():
        assert f"--resume {out}" in err
        assert not store.is_complete(out)
    else:
        assert "nothing was written" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["--resume", "{long}"],
        ["--config", "{long}.toml", "--out", "{tmp}/out"],
        ["--config", str(SMOKE), "--out", "{long}/out"],
        ["--merge", "{long}", "--out", "{tmp}/out"],
    ],
)
def test_a_name_longer_than_the_file_system_allows_is_one_line(tmp_path, capsys, argv):
    long = tmp_path / ("x" * 300)
    assert main(*[a.format(long=long, tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "x" * 300 in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == []
