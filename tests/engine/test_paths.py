"""Checks of the paths a command will write, before any work: what can be
written is accepted untouched, everything else is one line naming the path
and the reason."""

import os

import pytest

from dmarl_jax.engine import files
from dmarl_jax.engine.paths import PathError, check_folder, check_new_file


def name_max(folder) -> int:
    return os.pathconf(folder, "PC_NAME_MAX")


def listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def refused(fn, path, *args, match=None):
    with pytest.raises(PathError) as err:
        fn(path, *args)
    msg = str(err.value)
    assert len(msg.splitlines()) == 1 and str(path) in msg
    if match:
        assert match in msg, msg
    return msg


@pytest.fixture
def deny_writes(monkeypatch):
    """os.access answering "no" for writes into the given folders (the
    checks ask it; as root a chmod would not stop a write)."""
    denied = set()
    real = os.access

    def access(path, mode, *args, **kw):
        if mode & os.W_OK and os.path.abspath(path) in denied:
            return False
        return real(path, mode, *args, **kw)

    monkeypatch.setattr(os, "access", access)
    return lambda folder: denied.add(os.path.abspath(folder))


def test_a_new_file_in_a_writable_folder_is_accepted_and_nothing_is_written(tmp_path):
    (tmp_path / "old.npz").write_bytes(b"x")
    for target in (tmp_path / "new.npz", tmp_path / "old.npz", str(tmp_path / "new.gif")):
        assert check_new_file(target, "--save") == tmp_path / os.path.basename(target)
    assert listing(tmp_path) == ["old.npz"]


def test_a_relative_file_in_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert str(check_new_file("arm.gif")) == "arm.gif"
    refused(check_new_file, "missing/arm.gif", match="the folder missing does not exist")


def test_a_missing_folder_a_file_above_and_a_folder_in_its_place_are_refused(tmp_path):
    msg = refused(check_new_file, tmp_path / "no" / "x.gif", "--gif", match="does not exist")
    assert msg.startswith(f"--gif {tmp_path / 'no' / 'x.gif'}: ")
    (tmp_path / "f.txt").write_text("user")
    refused(check_new_file, tmp_path / "f.txt" / "x.gif", match=f"{tmp_path / 'f.txt'} is not a folder")
    refused(check_new_file, tmp_path / "f.txt" / "a" / "x.gif", match=f"{tmp_path / 'f.txt'} is not a folder")
    (tmp_path / "d").mkdir()
    refused(check_new_file, tmp_path / "d", match="it is a folder")
    refused(check_new_file, f"{tmp_path / 'e'}/", match="it is a folder")
    refused(check_new_file, "", match="an empty path")
    assert listing(tmp_path) == ["d", "f.txt"]


def test_something_that_is_not_a_regular_file_is_refused(tmp_path):
    os.mkfifo(tmp_path / "pipe")
    refused(check_new_file, tmp_path / "pipe", match="not a regular file")
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    refused(check_new_file, tmp_path / "link", match="not a regular file")


def test_names_longer_than_the_file_system_allows_are_refused(tmp_path):
    n = name_max(tmp_path)
    assert check_new_file(tmp_path / ("a" * n))
    refused(check_new_file, tmp_path / ("a" * (n + 1)), match=f"has {n + 1} bytes, more than the {n}")
    # A folder name too long, even where its folder does not exist: the name is the reason.
    refused(check_new_file, tmp_path / ("b" * (n + 1)) / "x.gif", match=f"has {n + 1} bytes")
    refused(check_new_file, tmp_path / "missing" / ("b" * (n + 1)) / "x.gif", match=f"has {n + 1} bytes")
    # Bytes, not characters: a name of n // 2 + 1 two-byte characters is too long.
    refused(check_new_file, tmp_path / ("é" * (n // 2 + 1)), match=f"has {2 * (n // 2 + 1)} bytes")
    assert listing(tmp_path) == []


def test_a_file_of_the_longest_name_is_written_atomically(tmp_path):
    # The atomic writer's temporary file beside it fits too.
    target = check_new_file(tmp_path / ("a" * (name_max(tmp_path) - 4) + ".npz"))
    files.atomic_write_bytes(target, b"data")
    assert listing(tmp_path) == [target.name] and target.read_bytes() == b"data"


def test_a_path_longer_than_the_file_system_allows_is_refused(tmp_path):
    limit = os.pathconf(tmp_path, "PC_PATH_MAX")
    deep = tmp_path.joinpath(*["c" * 200] * (limit // 200 + 1), "x.gif")
    refused(check_new_file, deep, match="the path has")


def test_a_folder_without_write_permission_is_refused(tmp_path, deny_writes):
    deny_writes(tmp_path)
    refused(check_new_file, tmp_path / "x.npz", "--save", match=f"no permission to write in {tmp_path}")
    refused(check_folder, tmp_path / "plots", "--out", match=f"no permission to write in {tmp_path}")
    refused(check_folder, tmp_path, "--out", match="no permission")
    assert listing(tmp_path) == []


def test_check_folder(tmp_path):
    assert check_folder(tmp_path) == tmp_path
    assert check_folder(tmp_path / "a" / "b") == tmp_path / "a" / "b"  # created later with its parents
    (tmp_path / "f").write_text("user")
    refused(check_folder, tmp_path / "f", "--out", match="exists and is not a folder")
    refused(check_folder, tmp_path / "f" / "plots", match=f"{tmp_path / 'f'} is not a folder")
    refused(check_folder, tmp_path / ("d" * (name_max(tmp_path) + 1)), match="bytes, more than")
    assert listing(tmp_path) == ["f"]
    assert (tmp_path / "f").read_text() == "user"
