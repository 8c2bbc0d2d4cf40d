"""Files as the library writes them: atomically (a temporary file
``.dmarl_jax-tmp.*`` in the same folder, fsync, rename, so that a reader sees
the old file or the whole new one), with their sha256, JSON objects that
carry a sha256 of their own content, the removal of the library's own
temporary files (and of no other file), and the advisory lock of a results
folder."""

from __future__ import annotations

import csv
import errno
import fcntl
import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

#: Prefix of the library's temporary files; no other file is ever removed.
TEMP_PREFIX = ".dmarl_jax-tmp."


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> str:
    """Writes ``data`` to ``path`` so that a reader sees the old file or the
    complete new one, never a part: a temporary file in the same folder,
    flushed to disk, then renamed over the target. The folder is created if
    its parent exists.

    Returns:
      The sha256 of ``data`` (hex).
    Raises:
      OSError: the write failed (no space, no permission, the folder gone);
        its ``filename`` is ``path`` (not the temporary file, not the
        folder); the old file, if any, is left as it was.
    """
    path = Path(path)
    try:
        _write(path, data)
    except OSError as err:
        raise OSError(err.errno, err.strerror or str(err), str(path)) from err
    return sha256_hex(data)


def _write(path: Path, data: bytes) -> None:
    # The folder itself, not its parents: a results folder removed while a
    # sweep runs is an error, not something to create again.
    path.parent.mkdir(exist_ok=True)
    # The target's name, cut to 100 bytes: a temporary name is never too long where its target is not.
    stem = os.fsencode(path.name)[:100].decode(errors="ignore")
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{stem}.", dir=path.parent)
    try:
        # mkstemp makes the file private (0600); a results file gets the
        # permissions of any new file (0666 less the umask).
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_folder(path.parent)


def _fsync_folder(folder: Path) -> None:
    """The rename itself reaches the disk only with the folder's entry."""
    try:
        dfd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:  # some file systems cannot fsync a folder
        pass
    finally:
        os.close(dfd)


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def _umask() -> int:
    return _UMASK


def atomic_write_text(path: Path, text: str) -> str:
    return atomic_write_bytes(path, text.encode())


def npz_bytes(arrays: dict, compress: bool = False) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    return buf.getvalue()


def atomic_save_npz(path: Path, arrays: dict, compress: bool = False) -> str:
    """An .npz written atomically; returns its sha256. Uncompressed by
    default: zlib takes longer than a big sweep's statistics and plots
    together (15 s for the 60 MB of a 1,000-setting grid), for a file that
    is read far more often than it is moved."""
    return atomic_write_bytes(path, npz_bytes(arrays, compress))


def is_temporary(name: str) -> bool:
    """A name that only the library's atomic writes use."""
    return name.startswith(TEMP_PREFIX)


def clean_temporaries(folder) -> None:
    """Removes the temporary files that a killed write left in ``folder``
    and its ``chunks/`` (only names of :data:`TEMP_PREFIX`)."""
    folder = Path(folder)
    for d in (folder, folder / "chunks"):
        for p in d.glob(f"{TEMP_PREFIX}*") if d.is_dir() else ():
            p.unlink(missing_ok=True)


def csv_text(rows: list[dict]) -> str:
    """CSV of dict rows; the columns are the union of keys in first-seen order."""
    cols: list[str] = []
    for r in rows:
        cols.extend(k for k in r if k not in cols)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def seal(value: dict) -> str:
    """The sha256 :func:`json_text` stores in a JSON object (of its other keys)."""
    return sha256_hex(json.dumps(value, sort_keys=True, default=str).encode())


def json_text(value: dict) -> str:
    """A JSON object as the library writes it: with a ``"sha256"`` of its
    other keys, so that :func:`dmarl_jax.engine.store.read_json` tells an edited file
    from its own."""
    body = {k: v for k, v in value.items() if k != "sha256"}
    return json.dumps({**body, "sha256": seal(body)}, indent=2, default=str)


class FolderLock:
    """An exclusive advisory lock on a folder the library writes
    (``<folder>/.lock``), so two of its commands never write one folder at
    once (:mod:`dmarl_jax.engine.owned`). The kernel drops it when the
    process dies, so a killed sweep leaves no stale lock."""

    def __init__(self, folder):
        self.path = Path(folder) / ".lock"
        self._f = None

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = open(self.path, "a")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            f.close()
            if err.errno in (errno.EAGAIN, errno.EACCES):
                raise RuntimeError(
                    f"{self.path.parent}: another dmarl_jax command is writing this folder; wait for it to "
                    f"finish or choose another folder"
                ) from None
            raise
        self._f = f

    def release(self) -> None:
        if self._f is not None:
            fcntl.flock(self._f.fileno(), fcntl.LOCK_UN)
            self._f.close()
            self._f = None

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()
