"""The results store: the chunk store of a resumable sweep, the checks of
the final files and of meta.json, and the loader's refusal of unfinished
folders."""

import io
import re

import numpy as np
import pytest

from dmarl_jax.engine import files, store as store_mod
from dmarl_jax.engine.chunks import SUMS, FolderStore


def test_unfinished_folders_are_refused_unless_asked(tmp_path):
    with pytest.raises(store_mod.IncompleteResultsError, match="--resume"):
        store_mod.load(tmp_path)
    files.atomic_write_text(tmp_path / "meta.json", files.json_text({"version": 2, "complete": False}))
    assert not store_mod.is_complete(tmp_path)
    assert store_mod.load(tmp_path, allow_incomplete=True) == {
        "summary": [],
        "arrays": {},
        "meta": {"version": 2, "complete": False},
    }


def test_a_chunk_of_another_plan_is_computed_again(tmp_path):
    store = FolderStore(tmp_path)
    store.save("e-0-0", "plan-a", {"steps": np.zeros((4, 3), np.int32)})
    assert store.load("e-0-0", "plan-a", 4) is not None
    assert store.load("e-0-0", "plan-b", 4) is None  # another plan
    assert store.load("e-0-0", "plan-a", 5) is None  # another chunk size
    store.path("e-0-1").write_bytes(b"PK\x03\x04 not a whole file")
    assert store.load("e-0-1", "plan-a", 4) is None


@pytest.mark.parametrize(
    "text, needle",
    [
        ('{"complete": tr', r"is unreadable \(JSONDecodeError"),  # truncated
        ("[1, 2]", "holds a JSON list, not the object"),
        ('"complete"', "holds a JSON str"),
        ('{"complete": true}', "is not the file the library wrote"),  # no seal: not its own
        (files.json_text({"version": 2, "complete": False}).replace("false", "true"), "is not the file"),  # edited
        (files.json_text({"complete": True}), "lacks the key 'version'"),
        (files.json_text({"version": 1, "complete": True}), "has version 1; this dmarl_jax reads version 2"),
    ],
)
def test_a_damaged_meta_json_is_named_never_read(tmp_path, text, needle):
    (tmp_path / "meta.json").write_text(text)
    with pytest.raises(store_mod.CorruptResultsError, match=rf"meta\.json {needle}.*--resume"):
        store_mod.load(tmp_path)
    assert not store_mod.is_complete(tmp_path)
    assert store_mod.load(tmp_path, allow_incomplete=True)["meta"]["complete"] is False


def _final_folder(path, rows, arrays, experiments):
    text = files.csv_text(rows)
    record, data = store_mod.final_record(text, arrays)
    files.atomic_write_text(path / "summary.csv", text)
    files.atomic_write_bytes(path / "results.npz", data)
    meta = {"version": store_mod.META_VERSION, "complete": True, "files": record, "experiments": experiments}
    files.atomic_write_text(path / "meta.json", files.json_text(meta))


def test_final_files_are_checked_against_their_record(tmp_path):
    rows = [{"experiment": "e", "setting": i, "mean": 1.5 * i} for i in range(3)]
    arrays = {"e.steps": np.arange(3 * 2 * 4, dtype=np.int32).reshape(3, 2, 4)}
    exps = [{"name": "e", "settings": [{}, {}, {}], "restarts": 2}]
    _final_folder(tmp_path, rows, arrays, exps)
    got = store_mod.load(tmp_path)
    assert got["summary"] == rows
    np.testing.assert_array_equal(got["arrays"]["e.steps"], arrays["e.steps"])
    good = {f: (tmp_path / f).read_bytes() for f in ("summary.csv", "results.npz")}

    def damaged(name, data, needle):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(store_mod.CorruptResultsError, match=rf"{re.escape(name)} {needle}.*--resume"):
            store_mod.load(tmp_path)
        (tmp_path / name).write_bytes(good[name])

    csv_lines = good["summary.csv"].split(b"\n")
    damaged("summary.csv", b"\n".join(csv_lines[:-2]) + b"\n", "is not the file the sweep wrote")  # cut at a line end
    damaged("summary.csv", good["summary.csv"][:-7], "is not the file")  # cut mid-line
    damaged("summary.csv", good["summary.csv"].replace(b"1.5", b"2.5"), "is not the file")  # edited in place
    buf = io.BytesIO()
    np.savez(buf, **{"e.steps": arrays["e.steps"][:2]})
    damaged("results.npz", buf.getvalue(), "is not the file")  # a valid npz of another shape
    damaged("results.npz", good["results.npz"][:100], "is not the file")
    (tmp_path / "results.npz").unlink()
    with pytest.raises(store_mod.CorruptResultsError, match=r"results\.npz is missing"):
        store_mod.load(tmp_path)


def test_a_record_that_disagrees_with_the_plan_is_refused(tmp_path):
    # A meta.json whose record matches its files but not its experiments' settings x restarts.
    rows = [{"experiment": "e", "setting": 0}]
    _final_folder(
        tmp_path, rows, {"e.steps": np.zeros((1, 2, 4), np.int32)}, [{"name": "e", "settings": [{}], "restarts": 3}]
    )
    with pytest.raises(store_mod.CorruptResultsError, match=r"array 'e\.steps' has shape \(1, 2, 4\)"):
        store_mod.load(tmp_path)
    _final_folder(
        tmp_path, rows, {"e.steps": np.zeros((2, 3, 4), np.int32)}, [{"name": "e", "settings": [{}, {}], "restarts": 3}]
    )
    with pytest.raises(store_mod.CorruptResultsError, match=r"summary\.csv has 1 rows .* the sweep wrote 2 rows"):
        store_mod.load(tmp_path)


def test_a_chunk_that_changed_or_was_never_recorded_is_computed_again(tmp_path):
    chunks = FolderStore(tmp_path)
    chunks.save("e-0-0", "plan", {"steps": np.arange(4, dtype=np.int32)})
    chunks.save("e-0-1", "plan", {"steps": np.arange(4, dtype=np.int32)})
    fresh = FolderStore(tmp_path)
    assert fresh.load("e-0-0", "plan", 4) is not None and fresh.load("e-0-1", "plan", 4) is not None
    # Edited in place: a valid npz with other numbers.
    files.atomic_save_npz(chunks.path("e-0-1"), {"steps": np.ones(4, np.int32), "_plan": np.asarray("plan")})
    fresh = FolderStore(tmp_path)
    assert fresh.load("e-0-1", "plan", 4) is None
    assert fresh.rejected == [("e-0-1", "changed since it was written (sha256 differs from chunks/SHA256SUMS)")]
    # A kill in the middle of appending its line: the cut line is ignored, the others kept.
    with open(tmp_path / "chunks" / SUMS, "a") as f:
        f.write("ab12")
    fresh = FolderStore(tmp_path)
    assert fresh.load("e-0-0", "plan", 4) is not None
    fresh.compact()
    assert (tmp_path / "chunks" / SUMS).read_text().count("\n") == 2
    assert "ab12" not in (tmp_path / "chunks" / SUMS).read_text()
