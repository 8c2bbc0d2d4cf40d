"""The results folder: atomic writes of configs, summary.csv, results.npz,
plots and meta.json, the chunk store that makes a sweep resumable, and a
loader for notebooks and plot scripts.

Layout of a folder::

    <experiment>.toml   the config as run (written first)
    manifest.json       the planned chunks and a hash of each config
    chunks/<experiment>-<group>-<chunk>.npz   one file per finished chunk
    summary.csv, results.npz, plots/*.png     written once every chunk is in
    meta.json           "complete": false until every other file is final;
                        rewritten with "complete": true last

Every file is written atomically (a temporary file in the same folder,
fsync, rename), so a reader sees an old file or a whole new one, and a
killed sweep leaves only whole chunk files behind.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

import dmarl_jax


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` so that a reader sees the old file or the
    complete new one, never a part: a temporary file in the same folder,
    flushed to disk, then renamed over the target. The folder is created if
    its parent exists.

    Raises:
      OSError: the write failed (no space, no permission, the folder gone);
        the old file, if any, is left as it was.
    """
    path = Path(path)
    # The folder itself, not its parents: a results folder removed while a
    # sweep runs is an error, not something to create again.
    path.parent.mkdir(exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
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
    # The rename itself reaches the disk only with the folder's entry.
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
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


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_save_npz(path: Path, arrays: dict, compress: bool = False) -> None:
    """An .npz written atomically. Uncompressed by default: zlib takes
    longer than a big sweep's statistics and plots together (15 s for the
    60 MB of a 1,000-setting grid), for a file that is read far more often
    than it is moved."""
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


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


def git_revision() -> str | None:
    """The checkout's commit, or None outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def environment_info() -> dict:
    """Versions and devices, for meta.json."""
    import jax  # noqa: PLC0415 (a results folder can be read without JAX)
    import jaxlib  # noqa: PLC0415
    return {
        "dmarl_jax": dmarl_jax.__version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
        "git_revision": git_revision(),
    }


class ResultsError(RuntimeError):
    """A results folder cannot be read as final results (one line, naming
    the file and what to do)."""


class IncompleteResultsError(ResultsError):
    """A results folder whose sweep has not finished (or was interrupted)."""


class CorruptResultsError(ResultsError):
    """A file of a results folder is there but cannot be read (truncated or
    damaged, by a copy or a disk error: the sweep writes every file
    atomically)."""


def _resume_hint(folder) -> str:
    return f"python -m dmarl_jax.sweep --resume {folder}"


def read_meta(folder) -> dict | None:
    """A folder's meta.json, or None when it is missing.

    Raises:
      CorruptResultsError: it is there but not readable JSON.
    """
    path = Path(folder) / "meta.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as err:
        raise CorruptResultsError(
            f"{path} is unreadable ({type(err).__name__}): the folder is not known to be complete; "
            f"repair it with {_resume_hint(folder)}") from None


def is_complete(folder) -> bool:
    """True when ``folder``'s meta.json says every file in it is final."""
    try:
        meta = read_meta(folder)
    except CorruptResultsError:
        return False
    return meta is not None and meta.get("complete") is True


def load(folder, allow_incomplete: bool = False) -> dict:
    """Reads a results folder.

    Args:
      folder: the folder a sweep wrote.
      allow_incomplete: read what is there even when the sweep has not
        finished (``meta["complete"]`` is then False, and summary.csv and
        results.npz may be missing: they are written only at the end).

    Returns:
      dict with ``summary`` (list of row dicts from summary.csv, numbers
      parsed), ``arrays`` (name -> numpy array from results.npz) and ``meta``.

    Raises:
      IncompleteResultsError: the sweep has not finished (meta.json missing
        or not ``"complete": true``), unless ``allow_incomplete``.
      CorruptResultsError: meta.json, results.npz or summary.csv is there
        but unreadable; ``--resume`` rewrites them.
    """
    folder = Path(folder)
    try:
        meta = read_meta(folder)
    except CorruptResultsError:
        if not allow_incomplete:
            raise
        meta = None
    meta = meta if meta is not None else {"complete": False}
    if meta.get("complete") is not True:
        if not allow_incomplete:
            raise IncompleteResultsError(
                f"{folder} is not a complete results folder (the sweep is running or was interrupted); "
                f"finish it with: {_resume_hint(folder)}")
        meta["complete"] = False
        out = {"summary": [], "arrays": {}, "meta": meta}
        if (folder / "summary.csv").is_file() and (folder / "results.npz").is_file():
            out.update(_read_final(folder))
        return out
    return {**_read_final(folder), "meta": meta}


def _read_final(folder: Path) -> dict:
    path = folder / "results.npz"
    try:
        with open(path, "rb") as f, np.load(f) as z:
            arrays = {k: z[k] for k in z.files}
        path = folder / "summary.csv"
        rows = []
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                rows.append({k: _parse(v) for k, v in r.items()})
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise CorruptResultsError(
            f"{path} is unreadable ({type(err).__name__}: truncated or damaged); rewrite it with "
            f"{_resume_hint(folder)}, which recomputes any unreadable chunk") from None
    return {"summary": rows, "arrays": arrays}


def _parse(v: str):
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


# -- the sweep's working files -------------------------------------------------

class FolderStore:
    """Chunk results as ``<folder>/chunks/<name>.npz``, each tagged with the
    plan it belongs to, so that a resumed sweep reuses exactly the chunks of
    its own plan (runner.execute's store interface)."""

    def __init__(self, folder):
        self.dir = Path(folder) / "chunks"

    def path(self, name: str) -> Path:
        return self.dir / f"{name}.npz"

    def load(self, name: str, plan_id: str, runs: int) -> dict | None:
        """The chunk's arrays, or None when it is missing or not a chunk of
        this plan with ``runs`` runs (then it is computed again)."""
        p = self.path(name)
        if not p.is_file():
            return None
        try:
            # Our own file object: np.load leaks the one it opens when the
            # file is not a zip.
            with open(p, "rb") as f, np.load(f) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):  # not a whole npz (copied by hand, disk error)
            return None
        if str(arrays.pop("_plan", "")) != plan_id:
            return None
        if any(not k.startswith("_") and v.shape[:1] != (runs,) for k, v in arrays.items()):
            return None
        return arrays

    def save(self, name: str, plan_id: str, arrays: dict) -> None:
        atomic_save_npz(self.path(name), {**arrays, "_plan": np.asarray(plan_id)})

    def clean_temporaries(self) -> None:
        """Removes temporary files that a killed write left behind."""
        for d in (self.dir, self.dir.parent):
            for p in d.glob(".*.tmp") if d.is_dir() else ():
                p.unlink(missing_ok=True)


class FolderLock:
    """An exclusive advisory lock on a results folder (``<folder>/.lock``),
    so two sweeps never write one folder. The kernel drops it when the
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
                raise RuntimeError(f"another sweep is writing {self.path.parent}") from None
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


def read_json(path) -> dict | None:
    """A JSON file's content, or None when it is missing or unreadable
    (the manifest, and the meta.json a resumed sweep extends)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
