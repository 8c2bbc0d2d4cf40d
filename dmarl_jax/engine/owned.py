"""Which files the library may replace, and where it may write: the one
rule every writer follows (the sweep, the plots, the export, the
controller and the PPO baseline).

* A folder given as ``--out DIR`` is written only when it is absent, empty
  (nothing but the library's lock and temporary files), or one the library
  wrote and recorded (it holds the library's ledger, :data:`LEDGER`).
* A file is replaced only when the ledger of its folder records its current
  bytes (their sha256): the library wrote it and nobody changed it since. A
  file whose bytes match no record is the user's, whatever it looks like
  (a copied header line or mark counts for nothing): it is refused in one
  line naming it, and nothing is written.
* Every writer holds the folder's lock (:class:`dmarl_jax.engine.files.FolderLock`)
  from its checks to its last write, so no other command of the library
  writes there meanwhile.

The ledger is a sealed JSON object (:func:`dmarl_jax.engine.files.json_text`)
mapping each file's name to the sha256 of the bytes the library wrote. A
name is recorded with both its old and its new sha256 while its file is
being replaced, so a writer killed at any moment leaves a file the ledger
still recognises.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from dmarl_jax.engine import files, paths

#: The ledger's name in each folder the library writes.
LEDGER = ".dmarl_jax-files.json"
#: The lock file of a folder (:class:`dmarl_jax.engine.files.FolderLock`).
LOCK = ".lock"
LEDGER_VERSION = 1


class NotOwnedError(ValueError):
    """A folder or file the library did not write and so leaves alone (one
    line naming it)."""


def _read_ledger(folder: Path) -> dict[str, list[str]] | None:
    """The ledger of ``folder`` (name -> the sha256 recorded), None where
    there is none.

    Raises:
      NotOwnedError: it is there but is not what the library wrote.
    """
    path = folder / LEDGER
    try:
        value = json.loads(path.read_bytes())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        value = None
    sealed = value.pop("sha256", None) if isinstance(value, dict) else None
    entries = value.get("files") if isinstance(value, dict) else None
    if (
        sealed is None
        or sealed != files.seal(value)
        or not isinstance(entries, dict)
        or not all(isinstance(v, list) and all(isinstance(s, str) for s in v) for v in entries.values())
    ):
        raise NotOwnedError(
            f"{path}: is not the record dmarl_jax wrote (edited or damaged), so no file of {folder} is taken "
            f"for the library's; remove the files it should replace, or choose another folder"
        )
    return entries


def _is_library_name(folder: Path, name: str) -> bool:
    """The ledger, an empty lock file, a temporary file of an atomic write."""
    if name == LEDGER or files.is_temporary(name):
        return True
    p = folder / name
    return name == LOCK and p.is_file() and p.stat().st_size == 0


def _sha_of(path: Path) -> str | None:
    try:
        return files.sha256_hex(path.read_bytes())
    except FileNotFoundError:
        return None
    except OSError:
        return ""  # unreadable: matches no record


def _more(names: list[str]) -> str:
    return f"{names[0]!r}" + (f" and {len(names) - 1} more" if len(names) > 1 else "")


class Owner:
    """The library's hold on one folder: its lock and its ledger. Get one
    with :func:`hold` (or :func:`writing`), which this process shares
    between the writers of the same folder.

    Attributes:
      folder: the folder.
      ledger: name -> the sha256 the library recorded.
    """

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.ledger: dict[str, list[str]] = {}
        self.recorded = False
        self._lock = files.FolderLock(self.folder)
        self._count = 0

    # -- what may be written -------------------------------------------------------

    def owns(self, name: str) -> bool:
        """``name`` is absent, or the ledger records its current bytes."""
        sha = _sha_of(self.folder / name)
        return sha is None or sha in self.ledger.get(name, ())

    def check(self, names, flag: str | None = None) -> None:
        """Refuses, before anything is written, any of ``names`` (files of the
        folder) that exists and is not the library's.

        Raises:
          NotOwnedError: naming the first such file.
        """
        for name in names:
            path = self.folder / name
            if _is_library_name(self.folder, name):
                continue
            if os.path.lexists(path) and (not path.is_file() or not self.owns(name)):
                label = f"{flag} {path}" if flag else str(path)
                raise NotOwnedError(
                    f"{label}: exists and is not a file dmarl_jax wrote (no record in {self.folder / LEDGER} "
                    f"matches its bytes); it is left as it is (remove it or choose another name)"
                )

    # -- writing -------------------------------------------------------------------

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Writes ``data`` as the folder's file ``name``, atomically, and
        records it in the ledger.

        Raises:
          NotOwnedError: the file there is not the library's.
          OSError: a write failed (its ``filename`` is the file).
        """
        self.check([name])
        path = self.folder / name
        sha = files.sha256_hex(data)
        old = _sha_of(path)
        # Both the old and the new bytes are recorded while the file is replaced.
        self.ledger[name] = [s for s in (old, sha) if s]
        self._save()
        files.atomic_write_bytes(path, data)
        self.ledger[name] = [sha]
        self._save()
        return path

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode())

    def adopt(self, names) -> None:
        """Records the current bytes of ``names`` as the library's, in a
        folder that has no ledger yet: the files that dmarl_jax wrote before
        it kept one, as a sealed record of the library names them."""
        if self.recorded:
            return
        for name in names:
            sha = _sha_of(self.folder / name)
            if sha:
                self.ledger[name] = [sha]
        if self.ledger:
            self._save()

    def _save(self) -> None:
        files.atomic_write_text(
            self.folder / LEDGER,
            files.json_text({"version": LEDGER_VERSION, "files": dict(sorted(self.ledger.items()))}),
        )
        self.recorded = True

    # -- the lock ------------------------------------------------------------------

    def _acquire(self) -> None:
        if self._count == 0:
            try:
                self._lock.acquire()
            except RuntimeError as err:
                raise NotOwnedError(str(err)) from None
            try:
                ledger = _read_ledger(self.folder)
            except BaseException:
                self._lock.release()
                raise
            self.ledger, self.recorded = dict(ledger or {}), ledger is not None
        self._count += 1

    def release(self) -> None:
        """Lets the folder go (once every :func:`hold` of it in this process has)."""
        if self._count <= 0:
            return
        self._count -= 1
        if self._count == 0:
            self._lock.release()
            _HELD.pop(_key(self.folder), None)


_HELD: dict[str, Owner] = {}


def _key(folder: Path) -> str:
    return os.path.realpath(folder)


def check_folder(folder, flag: str | None = None) -> None:
    """The folder rule, read-only: ``folder`` can be written (see
    :func:`dmarl_jax.engine.paths.check_folder`) and is absent, empty
    (the library's lock and temporaries only) or holds the library's
    ledger.

    Raises:
      NotOwnedError, paths.PathError: one line naming the folder (and flag).
    """
    folder = paths.check_folder(folder, flag)
    if not folder.is_dir():
        return
    label = f"{flag} {folder}" if flag else str(folder)
    if _read_ledger(folder) is not None:
        return
    foreign = sorted(e.name for e in folder.iterdir() if not _is_library_name(folder, e.name))
    if foreign:
        raise NotOwnedError(
            f"{label}: holds files that dmarl_jax did not write ({_more(foreign)}); it writes only into a "
            f"new or empty folder or one it wrote: choose another {flag or 'folder'}"
        )


def hold(folder, flag: str | None = None, new: bool = False) -> Owner:
    """This process's hold on ``folder`` (created if absent): its lock,
    taken now, and its ledger; release it with :meth:`Owner.release`. A
    folder this process holds already is shared (its lock is taken once).

    Args:
      folder: the folder.
      flag: the flag that named it, for messages.
      new: apply the folder rule (:func:`check_folder`), for an ``--out DIR``.

    Raises:
      NotOwnedError: another command of the library holds the lock, or
        (``new``) the folder is not one the library may write.
      paths.PathError: it cannot be written.
    """
    folder = Path(folder)
    if new:
        check_folder(folder, flag)  # before the folder is created
    owner = _HELD.get(_key(folder)) if folder.exists() else None
    if owner is None:
        paths.check_folder(folder, flag)
        owner = Owner(folder)
        owner._acquire()
        _HELD[_key(folder)] = owner
    else:
        owner._acquire()
    if new:
        try:
            check_folder(folder, flag)  # again, under the lock
        except BaseException:
            owner.release()
            raise
    return owner


@contextlib.contextmanager
def writing(folder, flag: str | None = None, new: bool = False):
    """:func:`hold` as a context manager: ``with writing(d) as owner: ...``."""
    owner = hold(folder, flag, new)
    try:
        yield owner
    finally:
        owner.release()


def check_file_names(folder, names, flag: str | None = None) -> None:
    """The file rule, read-only, for files ``names`` of ``folder``: each is
    absent or a file the folder's ledger records as it is.

    Raises:
      NotOwnedError: naming the first file that is not the library's.
    """
    folder = Path(folder)
    owner = _HELD.get(_key(folder)) if folder.exists() else None
    if owner is None:
        owner = Owner(folder)
        owner.ledger = (_read_ledger(folder) if folder.is_dir() else None) or {}
    owner.check(names, flag)


def check_file(path, flag: str | None = None) -> Path:
    """The file rule, read-only: ``path`` can be written
    (:func:`dmarl_jax.engine.paths.check_new_file`) and is absent or a file
    its folder's ledger records as it is.

    Raises:
      NotOwnedError, paths.PathError: one line naming the file (and flag).
    """
    p = paths.check_new_file(path, flag)
    check_file_names(p.parent, [p.name], flag)
    return p


def write_file(path, data: bytes) -> Path:
    """Writes the file ``path`` under the file rule, holding its folder's
    lock meanwhile (shared with a hold this process has already)."""
    path = Path(path)
    path.parent.mkdir(exist_ok=True)
    with writing(path.parent) as owner:
        return owner.write_bytes(path.name, data)
