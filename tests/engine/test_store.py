"""The results store: atomic files, the chunk store of a resumable sweep,
the folder lock, and the loader's refusal of unfinished folders."""

import json
import os

import numpy as np
import pytest

from dmarl_jax.engine import store as store_mod


def test_atomic_writes_leave_whole_files_with_normal_permissions(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    store_mod.atomic_write_text(path, "one")
    store_mod.atomic_write_text(path, "two")
    assert path.read_text() == "two" and not list(tmp_path.rglob("*.tmp"))
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~store_mod._umask())
    store_mod.atomic_save_npz(tmp_path / "x.npz", {"a": np.arange(3)})
    with np.load(tmp_path / "x.npz") as z:
        np.testing.assert_array_equal(z["a"], np.arange(3))


def test_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "keep.txt"
    store_mod.atomic_write_text(path, "old")

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        store_mod.atomic_write_text(path, "new")
    assert path.read_text() == "old" and not list(tmp_path.glob(".*.tmp"))


def test_csv_rows_take_the_union_of_columns():
    text = store_mod.csv_text([{"a": 1, "b": 2}, {"b": 3, "c": 4}])
    assert text.splitlines() == ["a,b,c", "1,2,", ",3,4"]


def test_unfinished_folders_are_refused_unless_asked(tmp_path):
    with pytest.raises(store_mod.IncompleteResultsError, match="--resume"):
        store_mod.load(tmp_path)
    store_mod.atomic_write_text(tmp_path / "meta.json", json.dumps({"complete": False}))
    assert not store_mod.is_complete(tmp_path)
    assert store_mod.load(tmp_path, allow_incomplete=True) == {"summary": [], "arrays": {},
                                                               "meta": {"complete": False}}


def test_a_second_sweep_cannot_write_a_locked_folder(tmp_path):
    folder = tmp_path / "locked"
    with store_mod.FolderLock(folder):
        with pytest.raises(RuntimeError, match="another sweep"):
            store_mod.FolderLock(folder).acquire()
    with store_mod.FolderLock(folder):  # released: free again
        pass


def test_a_chunk_of_another_plan_is_computed_again(tmp_path):
    store = store_mod.FolderStore(tmp_path)
    store.save("e-0-0", "plan-a", {"steps": np.zeros((4, 3), np.int32)})
    assert store.load("e-0-0", "plan-a", 4) is not None
    assert store.load("e-0-0", "plan-b", 4) is None  # another plan
    assert store.load("e-0-0", "plan-a", 5) is None  # another chunk size
    store.path("e-0-1").write_bytes(b"PK\x03\x04 not a whole file")
    assert store.load("e-0-1", "plan-a", 4) is None


def test_damaged_final_files_are_named_with_what_to_do(tmp_path):
    store_mod.atomic_write_text(tmp_path / "meta.json", '{"complete": tr')  # truncated
    with pytest.raises(store_mod.CorruptResultsError, match=r"meta\.json is unreadable .*--resume"):
        store_mod.load(tmp_path)
    assert not store_mod.is_complete(tmp_path)
    assert store_mod.load(tmp_path, allow_incomplete=True)["meta"]["complete"] is False
    store_mod.atomic_write_text(tmp_path / "meta.json", json.dumps({"complete": True}))
    store_mod.atomic_save_npz(tmp_path / "results.npz", {"a": np.arange(1000)})
    store_mod.atomic_write_text(tmp_path / "summary.csv", "a\n1\n")
    assert store_mod.load(tmp_path)["summary"] == [{"a": 1}]
    data = (tmp_path / "results.npz").read_bytes()
    (tmp_path / "results.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(store_mod.CorruptResultsError, match=r"results\.npz is unreadable .*recomputes"):
        store_mod.load(tmp_path)
