"""The results folder's files: its layout, the record of its final files and
of the environment in meta.json, and a loader that checks every file it
reads against what was recorded when it was written. The chunk store that
makes a sweep resumable is :mod:`dmarl_jax.engine.chunks`.

Layout of a folder::

    <experiment>.toml   the config as run, under a header line naming it
    manifest.json       the plan: each config (hash and text) and its chunks
    chunks/<experiment>-<group>-<chunk>.npz   one file per finished chunk
    chunks/SHA256SUMS   each chunk's sha256, appended as it is written
                        (``sha256sum -c SHA256SUMS`` reads it too)
    summary.csv, results.npz, plots/*.png     written once every chunk is in
    meta.json           "complete": false until every other file is final;
                        rewritten last with "complete": true and the sha256,
                        rows and columns, arrays, shapes and dtypes of
                        summary.csv and results.npz
    .dmarl_jax-files.json   the ledger of the files written outside those
                        records (the configs; plots/ has its own):
                        :mod:`dmarl_jax.engine.owned`

Every file is written atomically (:mod:`dmarl_jax.engine.files`), so a
reader sees an old file or a whole new one, and a killed sweep leaves only
whole files behind.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np

from dmarl_jax.engine import files

#: Version of meta.json's layout (its "version" key).
META_VERSION = 2


def _git(folder: Path, *args: str) -> str | None:
    """The output of ``git -C folder ARGS`` (stripped), or None when git is
    missing or fails. Git's own environment variables are left out (a
    GIT_DIR set by a caller would name another repository), and git takes
    no optional lock (a concurrent commit in the checkout is not disturbed)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}
    env["GIT_OPTIONAL_LOCKS"] = "0"
    try:
        out = subprocess.run(
            ["git", "-C", str(folder), *args],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
            env=env,
            stdin=subprocess.DEVNULL,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_revision(package: Path | None = None) -> dict | None:
    """The revision of this project's own checkout that the package is
    imported from: ``{"commit": <40-hex sha of HEAD>, "dirty": <bool>}``,
    dirty when a tracked file differs from HEAD (untracked files do not
    count). None unless the package's folder sits at the top of a git work
    tree that tracks the package's ``__init__.py``: an installed package
    (a wheel in a virtual environment, even one inside another
    repository) records None, never another repository's revision; None
    too where git is missing or the checkout has no commit.

    Args:
      package: the package folder (default: dmarl_jax's own).
    """
    package = Path(__file__).resolve().parents[1] if package is None else Path(package)
    try:
        package = package.resolve(strict=True)
    except OSError:
        return None
    root = package.parent
    top = _git(root, "rev-parse", "--show-toplevel")
    if not top or Path(top).resolve() != root:
        return None
    if _git(root, "ls-files", "--error-unmatch", "--", f"{package.name}/__init__.py") is None:
        return None
    commit = _git(root, "rev-parse", "--verify", "--quiet", "HEAD^{commit}")
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    if not commit or status is None:
        return None
    return {"commit": commit, "dirty": bool(status)}


def _version() -> str:
    """dmarl_jax's version as installed (``0+unknown`` for a checkout on
    ``sys.path`` that was never installed)."""
    try:
        return metadata.version("dmarl_jax")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def environment_info() -> dict:
    """Versions and devices, for meta.json."""
    import jax  # noqa: PLC0415 (a results folder can be read without JAX)
    import jaxlib  # noqa: PLC0415

    return {
        "dmarl_jax": _version(),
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
    """A file of a results folder is there but is not what the library wrote
    (truncated, edited, replaced, by a copy or a disk error: the sweep writes
    every file atomically and records its checksum)."""


def resume_hint(folder) -> str:
    return f"python -m dmarl_jax.sweep --resume {folder}"


def read_json(path, required: tuple = (), version: int | None = None, hint: str = "") -> dict | None:
    """A JSON object the library wrote, checked: None when the file is
    missing.

    Args:
      path: the file.
      required: keys it must have.
      version: the value its ``"version"`` key must have (None: any).
      hint: what to do, appended to the error.
    Raises:
      OSError: it cannot be read (no permission, a name too long, a folder).
      CorruptResultsError: it is there but not readable JSON, not an
        object, its content does not match its ``"sha256"`` (see
        :func:`~dmarl_jax.engine.files.json_text`), lacks a key or has another version.
    """
    path = Path(path)
    try:
        value = json.loads(path.read_bytes())
    except FileNotFoundError:
        return None
    except ValueError as err:
        raise CorruptResultsError(f"{path} is unreadable ({type(err).__name__}: truncated or damaged){hint}") from None
    if not isinstance(value, dict):
        raise CorruptResultsError(
            f"{path} holds a JSON {type(value).__name__}, not the object the library writes{hint}"
        )
    sealed = value.pop("sha256", None)
    if sealed != files.seal(value):
        raise CorruptResultsError(
            f"{path} is not the file the library wrote (its sha256 does not match its content: edited or damaged){hint}"
        )
    missing = [k for k in required if k not in value]
    if missing:
        raise CorruptResultsError(f"{path} lacks the key {missing[0]!r}{hint}")
    if version is not None and value.get("version") != version:
        raise CorruptResultsError(
            f"{path} has version {value.get('version')!r}; this dmarl_jax reads version {version}{hint}"
        )
    return value


def read_meta(folder) -> dict | None:
    """A folder's meta.json, checked, or None when it is missing.

    Raises:
      CorruptResultsError: it is there but damaged.
    """
    return read_json(
        Path(folder) / "meta.json",
        ("version", "complete"),
        META_VERSION,
        f"; repair the folder with {resume_hint(folder)}",
    )


def is_complete(folder) -> bool:
    """True when ``folder``'s meta.json says every file in it is final."""
    try:
        meta = read_meta(folder)
    except (CorruptResultsError, OSError):
        return False
    return meta is not None and meta.get("complete") is True


def final_record(summary_text: str, arrays: dict) -> tuple[dict, bytes]:
    """(meta.json's ``files`` record, the bytes of results.npz) of the final
    files: the sha256 of each, summary.csv's row count and columns, and each
    array's shape and dtype."""
    data = files.npz_bytes(arrays)
    header, *body = list(csv.reader(io.StringIO(summary_text))) or [[]]
    record = {
        "summary.csv": {"sha256": files.sha256_hex(summary_text.encode()), "rows": len(body), "columns": header},
        "results.npz": {
            "sha256": files.sha256_hex(data),
            "arrays": {k: {"shape": list(np.shape(v)), "dtype": str(np.asarray(v).dtype)} for k, v in arrays.items()},
        },
    }
    return record, data


def load(folder, allow_incomplete: bool = False) -> dict:
    """Reads a results folder, checking every file against what meta.json
    recorded when it was written.

    Args:
      folder: the folder a sweep wrote.
      allow_incomplete: read the meta.json of a sweep that has not finished
        (``meta["complete"]`` is then False, ``summary`` and ``arrays``
        empty: they are written only at the end).

    Returns:
      dict with ``summary`` (list of row dicts from summary.csv, numbers
      parsed), ``arrays`` (name -> numpy array from results.npz) and ``meta``.

    Raises:
      IncompleteResultsError: the sweep has not finished (meta.json missing
        or not ``"complete": true``), unless ``allow_incomplete``.
      CorruptResultsError: meta.json, results.npz or summary.csv is damaged
        or is not the file the sweep wrote; ``--resume`` rewrites them.
    """
    folder = Path(folder)
    try:
        meta = read_meta(folder)
    except CorruptResultsError:
        if not allow_incomplete:
            raise
        meta = None
    if meta is None or meta.get("complete") is not True:
        if not allow_incomplete:
            raise IncompleteResultsError(
                f"{folder} is not a complete results folder (the sweep is running or was interrupted); "
                f"finish it with: {resume_hint(folder)}"
            )
        return {"summary": [], "arrays": {}, "meta": {**(meta or {}), "complete": False}}
    return {**read_final(folder, meta), "meta": meta}


def _damaged(path: Path, what: str, folder: Path) -> CorruptResultsError:
    return CorruptResultsError(
        f"{path} {what}; rewrite it with {resume_hint(folder)}, which also recomputes any chunk that does not verify"
    )


def read_final(folder: Path, meta: dict) -> dict:
    """summary.csv and results.npz of a complete folder, each checked
    against meta.json's ``files`` record and its experiments' settings and
    restarts."""
    record, experiments = meta.get("files"), meta.get("experiments")
    if not isinstance(record, dict) or not isinstance(experiments, list):
        raise CorruptResultsError(
            f"{folder / 'meta.json'} says complete but records no files or experiments; "
            f"repair the folder with {resume_hint(folder)}"
        )
    arrays = _read_npz_checked(folder, record.get("results.npz") or {}, experiments)
    rows = _read_csv_checked(folder, record.get("summary.csv") or {}, experiments)
    return {"summary": rows, "arrays": arrays}


def _read_verified(path: Path, rec: dict, folder: Path) -> bytes:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise _damaged(path, "is missing", folder) from None
    except OSError as err:
        raise _damaged(path, f"is unreadable ({err.strerror or err})", folder) from None
    if files.sha256_hex(data) != rec.get("sha256"):
        raise _damaged(
            path,
            "is not the file the sweep wrote (its sha256 differs from meta.json's record: "
            "truncated, edited or replaced)",
            folder,
        )
    return data


def _read_npz_checked(folder: Path, rec: dict, experiments: list) -> dict:
    path = folder / "results.npz"
    data = _read_verified(path, rec, folder)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise _damaged(path, f"is unreadable ({type(err).__name__})", folder) from None
    want = rec.get("arrays") or {}
    if set(arrays) != set(want):
        extra, lack = sorted(set(arrays) - set(want)), sorted(set(want) - set(arrays))
        raise _damaged(path, f"holds other arrays than recorded (missing {lack[:3]}, unexpected {extra[:3]})", folder)
    shape_of = {e.get("name"): (len(e.get("settings", [])), e.get("restarts")) for e in experiments}
    for k, v in arrays.items():
        w = want[k]
        name = max((n for n in shape_of if isinstance(n, str) and k.startswith(f"{n}.")), key=len, default=None)
        if list(v.shape) != w.get("shape") or str(v.dtype) != w.get("dtype") or v.shape[:2] != shape_of.get(name):
            raise _damaged(
                path,
                f"array {k!r} has shape {v.shape} and dtype {v.dtype}; the sweep wrote "
                f"{tuple(w.get('shape', ()))} {w.get('dtype')} (settings x restarts "
                f"{shape_of.get(name)})",
                folder,
            )
    return arrays


def _read_csv_checked(folder: Path, rec: dict, experiments: list) -> list[dict]:
    path = folder / "summary.csv"
    data = _read_verified(path, rec, folder)
    try:
        reader = csv.reader(io.StringIO(data.decode()))
        header = next(reader, [])
        body = list(reader)
    except (UnicodeDecodeError, csv.Error) as err:
        raise _damaged(path, f"is unreadable ({type(err).__name__})", folder) from None
    n_rows = sum(len(e.get("settings", [])) for e in experiments)
    if header != rec.get("columns") or len(body) != n_rows or any(len(r) != len(header) for r in body):
        raise _damaged(
            path,
            f"has {len(body)} rows of {len(header)} columns; the sweep wrote {n_rows} rows "
            f"(one per setting) of {len(rec.get('columns') or [])}",
            folder,
        )
    return [{k: _parse(v) for k, v in zip(header, r)} for r in body]


def _parse(v: str):
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v
