"""``python -m dmarl_jax.export RESULTS_DIR``: the per-episode table on
stdout or in a file, a user's file never replaced, and a damaged folder
one line on stderr."""

import csv
import io
import shutil
import subprocess
import sys

import numpy as np
import pytest
from builders import smoke

from dmarl_jax import config as C, export, sweep
from dmarl_jax.engine import owned
from dmarl_jax.report import episodes


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A complete folder of the smoke grid: 4 settings x 2 restarts x 3 episodes."""
    base = tmp_path_factory.mktemp("export")
    cfg_path = base / "smoke.toml"
    cfg_path.write_text(C.dumps(C.with_overrides(smoke(), {"experiment.restarts": 2, "experiment.episodes": 3})))
    out = base / "run"
    assert sweep.main(["--config", str(cfg_path), "--out", str(out), "--quiet", "--devices", "1"]) == 0
    return out


@pytest.fixture
def results(finished, tmp_path):
    """A copy of the finished folder to damage."""
    copy = tmp_path / "run"
    shutil.copytree(finished, copy)
    return copy


def main(*argv):
    return export.main([str(a) for a in argv])


def one_error_line(capsys, *names):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in captured.err, captured.err
    assert captured.out == ""
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


def npz_rows(folder):
    with np.load(folder / "results.npz") as z:
        return z["smoke.steps"], z["smoke.success"]


def test_without_out_the_table_is_csv_on_stdout(finished, capsys):
    assert main(finished) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    rows = list(csv.DictReader(io.StringIO(captured.out)))
    steps, success = npz_rows(finished)
    assert len(rows) == steps.size == 4 * 2 * 3
    for row in rows:
        s, r, k = int(row["setting"]), int(row["restart"]), int(row["episode"])
        assert row["experiment"] == "smoke"
        assert int(row["steps"]) == steps[s, r, k] and (row["success"] == "True") == success[s, r, k]
    assert [(int(x["setting"]), int(x["restart"]), int(x["episode"])) for x in rows] == [
        (s, r, k) for s in range(4) for r in range(2) for k in range(3)
    ]
    assert {(x["agent.alpha"], x["reward.n"]) for x in rows} == {
        ("0.1", "1.0"),
        ("0.1", "2.0"),
        ("0.5", "1.0"),
        ("0.5", "2.0"),
    }
    assert captured.out == episodes.csv_text(episodes.episode_table(finished))


def test_out_writes_the_file_and_replaces_only_its_own(finished, tmp_path, capsys):
    target = tmp_path / "episodes.csv"
    assert main(finished, "--out", target) == 0
    assert capsys.readouterr().out.strip() == str(target)
    # No temporary file left; the folder's lock and the ledger that records the table.
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([".lock", owned.LEDGER, "episodes.csv"])
    text = target.read_text()
    assert text == episodes.csv_text(episodes.episode_table(finished)) and len(text.splitlines()) == 1 + 24
    assert main(finished, "--out", target) == 0  # its own file, replaced
    assert target.read_text() == text
    capsys.readouterr()
    # Edited by the user, its header kept: no longer the library's.
    target.write_text(text.splitlines()[0] + "\n" + "smoke,0,edited\n")
    edited = target.read_bytes()
    assert main(finished, "--out", target) == 2
    one_error_line(capsys, "--out", target, "not a file dmarl_jax wrote")
    assert target.read_bytes() == edited
    other = tmp_path / "table.dat"
    assert main(finished, "--out", other, "--format", "csv") == 0 and other.read_text() == text
    capsys.readouterr()


def test_out_parquet(finished, tmp_path, capsys):
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    target = tmp_path / "episodes.parquet"
    assert main(finished, "--out", target) == 0
    capsys.readouterr()
    back = pq.read_table(target)
    steps, _ = npz_rows(finished)
    assert back.num_rows == steps.size
    np.testing.assert_array_equal(back.column("steps").to_numpy(), steps.reshape(-1))
    assert main(finished, "--out", target, "--format", "parquet") == 0  # its own file, replaced
    capsys.readouterr()


def test_parquet_without_pyarrow_is_one_line(finished, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    assert main(finished, "--out", tmp_path / "e.parquet") == 2
    one_error_line(capsys, "pip install pyarrow")
    assert list(tmp_path.iterdir()) == []


def test_a_file_the_library_did_not_write_is_left_as_it_is(finished, tmp_path, capsys):
    mine = tmp_path / "notes.csv"
    mine.write_text("experiment,setting,note\nsmoke,0,keep me\n")
    before = mine.read_bytes()
    assert main(finished, "--out", mine) == 2
    one_error_line(capsys, "--out", mine, "not a file dmarl_jax wrote")
    assert mine.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["notes.csv"]
    # A table of the library's copied into another folder: the copy is the user's there.
    written = tmp_path / "written"
    written.mkdir()
    assert main(finished, "--out", written / "e.csv") == 0
    capsys.readouterr()
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(written / "e.csv", copy / "e.csv")
    assert main(finished, "--out", copy / "e.csv") == 2
    one_error_line(capsys, copy / "e.csv", "not a file dmarl_jax wrote")
    assert [p.name for p in copy.iterdir()] == ["e.csv"]
    assert main(finished, "--out", tmp_path) == 2
    one_error_line(capsys, "--out", "a folder")
    assert main(finished, "--out", tmp_path / "missing" / "e.csv") == 2
    one_error_line(capsys, "--out", "does not exist")


@pytest.mark.parametrize(
    "argv, names",
    [
        (["--out", "e.txt"], ["--out e.txt", ".csv, .parquet"]),
        (["--out", "e.csv", "--format", "parquet"], ["--out e.csv", "parquet"]),
        (["--format", "xlsx"], ["--format", "csv", "parquet"]),
        (["--format", "parquet"], ["--out FILE.parquet"]),
        (["--colour", "red"], ["--colour"]),
    ],
)
def test_argument_errors_are_one_line(finished, capsys, argv, names):
    assert main(finished, *argv) == 2
    one_error_line(capsys, *names)


def test_a_damaged_or_unfinished_folder_is_one_line(results, tmp_path, capsys):
    target = tmp_path / "e.csv"
    npz = results / "results.npz"
    data = npz.read_bytes()
    npz.write_bytes(data[: len(data) // 2])
    assert main(results, "--out", target) == 2
    one_error_line(capsys, npz, "--resume")
    npz.write_bytes(data)
    (results / "meta.json").write_text(
        (results / "meta.json").read_text().replace('"complete": true', '"complete": false')
    )
    assert main(results) == 2
    one_error_line(capsys, results / "meta.json", "--resume")
    only = tmp_path / "only"
    only.mkdir()
    assert main(only) == 2
    one_error_line(capsys, only, "not a complete results folder")
    assert not target.exists()


def test_ctrl_c_is_exit_130(finished, capsys, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(episodes, "episode_table", interrupted)
    assert main(finished) == 130
    assert capsys.readouterr().err.strip() == "error: interrupted; an --out file is written whole or not at all"


@pytest.mark.slow
def test_the_module_redirected_to_a_file(finished, tmp_path):
    target = tmp_path / "episodes.csv"
    with open(target, "w") as f:
        done = subprocess.run(
            [sys.executable, "-m", "dmarl_jax.export", str(finished)],
            stdout=f,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            check=False,
        )
    assert done.returncode == 0 and done.stderr == ""
    assert target.read_text() == episodes.csv_text(episodes.episode_table(finished))
