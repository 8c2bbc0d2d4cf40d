"""Checks of the paths a command will write, made before any work: a file
or folder that cannot be written (its folder missing, not a folder or
read-only, a name longer than the file system allows, a folder where a file
should go) is refused in one line while nothing is lost yet, instead of
failing after the compute.

The checks read the file system and change nothing. They cannot promise a
write will succeed (a disk may fill up, a folder may vanish meanwhile); the
writers stay atomic for that (:func:`dmarl_jax.engine.files.atomic_write_bytes`).
"""

from __future__ import annotations

import os
from pathlib import Path

#: Bytes a file's name may have where the file system does not say.
DEFAULT_NAME_MAX = 255
#: Bytes a whole path may have where the file system does not say.
DEFAULT_PATH_MAX = 4096


class PathError(ValueError):
    """A path cannot be written (one line: the path and the reason)."""


def _limit(folder: Path, name: str, default: int) -> int:
    try:
        value = os.pathconf(folder, name)
    except (OSError, ValueError):
        return default
    return int(value) if value and value > 0 else default


def _label(text: str, flag: str | None) -> str:
    if not text:
        raise PathError(f"{flag + ' ' if flag else ''}'': an empty path")
    return f"{flag} {text}" if flag else text


def _check_names(p: Path, label: str) -> None:
    """Refuses a component longer than its file system allows (the limit of
    the deepest existing folder above it), and a path longer than the
    whole-path limit. Nothing is looked up past a missing folder."""
    cur = Path(p.anchor) if p.is_absolute() else Path(".")
    name_max = _limit(cur, "PC_NAME_MAX", DEFAULT_NAME_MAX)
    path_max = _limit(cur, "PC_PATH_MAX", DEFAULT_PATH_MAX)
    parts = p.parts[1:] if p.is_absolute() else p.parts
    found = True
    for part in parts:
        n = len(os.fsencode(part))
        if n > name_max:
            short = part if len(part) <= 24 else part[:20] + "..."
            raise PathError(
                f"{label}: cannot be written: the name {short!r} has {n} bytes, more than "
                f"the {name_max} its file system allows"
            )
        if found and os.path.isdir(cur / part):
            cur = cur / part
            name_max = _limit(cur, "PC_NAME_MAX", name_max)
        else:
            found = False
    n = len(os.fsencode(os.path.abspath(p)))
    if n >= path_max:
        raise PathError(f"{label}: cannot be written: the path has {n} bytes, more than the {path_max - 1} allowed")


def _named(path, flag: str | None) -> tuple[str, str, Path]:
    """(text, label for messages, Path) of ``path``, its names checked."""
    text = os.fspath(path)
    label = _label(text, flag)
    p = Path(text)
    _check_names(p, label)
    return text, label, p


def _nearest_existing(p: Path) -> Path:
    """The deepest of ``p``'s parents that exists (``.`` at worst)."""
    for q in p.parents:
        if os.path.lexists(q):
            return q
    return Path(".")


def _writable_folder(folder: Path, label: str) -> None:
    if not os.path.isdir(folder):
        raise PathError(f"{label}: cannot be written: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PathError(f"{label}: cannot be written: no permission to write in {folder}")


def check_new_file(path, flag: str | None = None) -> Path:
    """Checks, before any work, that ``path`` can be written as a file:
    its folder exists, is a folder and may be written in; the path is not
    a folder nor anything but a regular file (a device, a pipe); no name
    in it is longer than its file system allows (``PC_NAME_MAX``, 255 on
    most), and the whole path is not longer than ``PC_PATH_MAX``. (The
    temporary file of an atomic write is named within those limits
    wherever its target is, :func:`dmarl_jax.engine.files.atomic_write_bytes`.)

    Whether an existing file there may be replaced is the caller's
    decision (the library replaces only files it wrote).

    Args:
      path: the file to write.
      flag: the command-line flag that gave it (``"--save"``), for the
        message; None names the path alone.

    Returns:
      ``path`` as a Path.

    Raises:
      PathError: one line naming the path (and flag) and the reason.
    """
    text, label, p = _named(path, flag)
    if text.endswith(("/", os.sep)) or os.path.isdir(p):
        raise PathError(f"{label}: cannot be written: it is a folder; give a file name")
    if os.path.lexists(p) and not os.path.isfile(p):
        raise PathError(f"{label}: cannot be written: it exists and is not a regular file")
    parent = p.parent
    if not os.path.isdir(parent):
        above = _nearest_existing(p)
        if os.path.isdir(above):
            raise PathError(f"{label}: cannot be written: the folder {parent} does not exist")
        raise PathError(f"{label}: cannot be written: {above} is not a folder")
    _writable_folder(parent, label)
    return p


def check_folder(path, flag: str | None = None) -> Path:
    """Checks, before any work, that files can be written into the folder
    ``path``: it is a folder that may be written in, or it does not exist
    yet and the deepest folder above it that exists may be written in (it
    is then created with its parents); no name in it is longer than its
    file system allows.

    Args:
      path: the folder.
      flag: the command-line flag that gave it (``"--out"``), for the
        message; None names the path alone.

    Returns:
      ``path`` as a Path.

    Raises:
      PathError: one line naming the path (and flag) and the reason.
    """
    _, label, p = _named(path, flag)
    if os.path.lexists(p):
        if not os.path.isdir(p):
            raise PathError(f"{label}: cannot be written: it exists and is not a folder")
        _writable_folder(p, label)
        return p
    _writable_folder(_nearest_existing(p), label)
    return p
