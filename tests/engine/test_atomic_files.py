"""Files as the library writes them: atomic writes with normal permissions,
the old file kept when a write fails, CSV columns, the folder lock, and the
removal of the library's own temporary files only."""

import errno
import os

import numpy as np
import pytest

from dmarl_jax.engine import files


def test_atomic_writes_leave_whole_files_with_normal_permissions(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    files.atomic_write_text(path, "one")
    files.atomic_write_text(path, "two")
    assert path.read_text() == "two" and not list(tmp_path.rglob("*.tmp"))
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~files._umask())
    files.atomic_save_npz(tmp_path / "x.npz", {"a": np.arange(3)})
    with np.load(tmp_path / "x.npz") as z:
        np.testing.assert_array_equal(z["a"], np.arange(3))


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "keep.txt"
    files.atomic_write_text(path, "old")

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        files.atomic_write_text(path, "new")
    assert path.read_text() == "old" and not list(tmp_path.glob(".*.tmp"))


def test_csv_rows_take_the_union_of_columns():
    text = files.csv_text([{"a": 1, "b": 2}, {"b": 3, "c": 4}])
    assert text.splitlines() == ["a,b,c", "1,2,", ",3,4"]


def test_a_second_sweep_cannot_write_a_locked_folder(tmp_path):
    folder = tmp_path / "locked"
    with files.FolderLock(folder):
        with pytest.raises(RuntimeError, match="another dmarl_jax command is writing"):
            files.FolderLock(folder).acquire()
    with files.FolderLock(folder):  # released: free again
        pass


def test_temporaries_cleaned_are_only_the_librarys_own(tmp_path):
    (tmp_path / "chunks").mkdir()
    theirs = [tmp_path / "notes.tmp", tmp_path / ".meta.json.123.tmp", tmp_path / "chunks" / "x.tmp"]
    for p in theirs:
        p.write_text("mine")
    ours = [tmp_path / f"{files.TEMP_PREFIX}a", tmp_path / "chunks" / f"{files.TEMP_PREFIX}b"]
    for p in ours:
        p.write_text("")
    files.clean_temporaries(tmp_path)
    assert all(p.read_text() == "mine" for p in theirs) and not any(p.exists() for p in ours)


@pytest.mark.parametrize("err", [errno.EFBIG, errno.ENOSPC])
def test_a_failed_write_names_the_file_not_the_folder(tmp_path, monkeypatch, err):
    path = tmp_path / "o" / "results.npz"
    path.parent.mkdir()
    real = os.fsync

    def fail(fd):
        raise OSError(err, os.strerror(err))

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(OSError) as caught:
        files.atomic_write_bytes(path, b"data")
    monkeypatch.setattr(os, "fsync", real)
    assert caught.value.errno == err and caught.value.filename == str(path)
    assert f"{path}" in str(caught.value) and os.strerror(err) in str(caught.value)
    assert list(path.parent.iterdir()) == []  # no temporary file left
