"""The one rule of every writer: a folder written only when new, empty or
the library's, a file replaced only when the ledger records its bytes, the
folder's lock held meanwhile."""

import json

import pytest

from dmarl_jax.engine import files, owned
from dmarl_jax.engine.paths import PathError


def test_a_new_or_empty_folder_is_written_and_its_files_recorded(tmp_path):
    out = tmp_path / "new"
    owned.check_folder(out, "--out")
    with owned.writing(out, "--out", new=True) as owner:
        path = owner.write_text("a.txt", "one")
    ledger = json.loads((out / owned.LEDGER).read_text())
    assert ledger["files"] == {"a.txt": [files.sha256_hex(b"one")]}
    assert ledger["sha256"] == files.seal({k: v for k, v in ledger.items() if k != "sha256"})
    # Its own file, replaced; again from a fresh hold (the ledger read back).
    with owned.writing(out, "--out", new=True) as owner:
        owner.write_text("a.txt", "two")
    assert path.read_text() == "two"


@pytest.mark.parametrize("edit", ["changed", "appended", "copied"])
def test_a_file_whose_bytes_match_no_record_is_the_users(tmp_path, edit):
    out = tmp_path / "out"
    owned.write_file(out / "a.txt", b"library")
    if edit == "copied":  # the library's bytes, under a name it never wrote
        (out / "b.txt").write_bytes(b"library")
        name = "b.txt"
    else:
        (out / "a.txt").write_bytes(b"mine" if edit == "changed" else b"library\nmine")
        name = "a.txt"
    before = (out / name).read_bytes()
    with pytest.raises(owned.NotOwnedError, match=rf"--out {out / name}: exists and is not a file dmarl_jax wrote"):
        owned.check_file(out / name, "--out")
    with pytest.raises(owned.NotOwnedError, match=name):
        owned.write_file(out / name, b"new")
    assert (out / name).read_bytes() == before


def test_a_folder_of_yours_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "x.png").write_text("mine")
    with pytest.raises(owned.NotOwnedError, match=r"did not write \('notes.txt' and 1 more\).*choose another --out"):
        owned.hold(out, "--out", new=True)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "x.png"]  # not even a lock
    (tmp_path / "file").write_text("")
    with pytest.raises(PathError, match="not a folder"):
        owned.check_folder(tmp_path / "file", "--out")


def test_an_edited_ledger_makes_no_file_the_librarys(tmp_path):
    out = tmp_path / "out"
    owned.write_file(out / "a.txt", b"library")
    ledger = json.loads((out / owned.LEDGER).read_text())
    ledger["files"]["notes.txt"] = [files.sha256_hex(b"mine")]
    (out / owned.LEDGER).write_text(json.dumps(ledger))
    (out / "notes.txt").write_bytes(b"mine")
    with pytest.raises(owned.NotOwnedError, match=rf"{owned.LEDGER}: is not the record dmarl_jax wrote"):
        owned.write_file(out / "notes.txt", b"new")
    with pytest.raises(owned.NotOwnedError, match="is not the record"):
        owned.check_folder(out)
    assert (out / "notes.txt").read_bytes() == b"mine"


@pytest.mark.parametrize("after", ["first record", "write"])
def test_a_writer_killed_while_replacing_a_file_leaves_one_still_recognised(tmp_path, monkeypatch, after):
    out = tmp_path / "out"
    owned.write_file(out / "a.txt", b"old")
    real_save, real_write = owned.Owner._save, files.atomic_write_bytes
    calls = []

    def save(self):
        calls.append("save")
        real_save(self)
        if after == "first record" and calls == ["save"]:
            raise KeyboardInterrupt

    def write(path, data):
        real_write(path, data)
        if after == "write" and path.name == "a.txt":
            raise KeyboardInterrupt

    monkeypatch.setattr(owned.Owner, "_save", save)
    monkeypatch.setattr(files, "atomic_write_bytes", write)
    with pytest.raises(KeyboardInterrupt):
        owned.write_file(out / "a.txt", b"new")
    monkeypatch.undo()
    assert (out / "a.txt").read_bytes() == (b"old" if after == "first record" else b"new")
    owned.write_file(out / "a.txt", b"newer")  # still the library's file
    assert (out / "a.txt").read_bytes() == b"newer"


def test_the_lock_is_held_while_a_writer_holds_the_folder_and_shared_in_one_process(tmp_path):
    out = tmp_path / "out"
    with owned.writing(out) as owner:
        with pytest.raises(RuntimeError, match="another dmarl_jax command is writing"):
            files.FolderLock(out).acquire()
        with owned.writing(out) as inner:  # the same process's writers share it
            assert inner is owner
            inner.write_text("a.txt", "x")
        with pytest.raises(RuntimeError):
            files.FolderLock(out).acquire()  # still held by the outer writer
    with files.FolderLock(out):
        with pytest.raises(owned.NotOwnedError, match="another dmarl_jax command is writing"):
            owned.hold(out)
