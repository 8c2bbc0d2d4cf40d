"""A results folder's per-episode results as one long table: a row per
setting x restart x episode, as a dict of equal-length NumPy columns
(:func:`episode_table`), written as CSV or parquet
(:func:`write_episode_table`) or handed to pandas (:func:`to_pandas`).

Neither pandas nor pyarrow is a dependency: CSV needs neither, parquet
needs pyarrow and :func:`to_pandas` pandas, each imported only when asked
for. ``python -m dmarl_jax.export DIR`` is the command line.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
from pathlib import Path

import numpy as np

from dmarl_jax.engine import files, folder, store
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.paths import PathError, check_new_file
from dmarl_jax.report import metrics

#: The formats :func:`write_episode_table` writes, by name and by file suffix.
FORMATS = ("csv", "parquet")
SUFFIXES = {".csv": "csv", ".parquet": "parquet"}
#: The columns every table starts with, and the per-restart column it ends with.
INDEX = ("experiment", "setting", "restart", "episode")
CONVERGENCE = "episodes_to_convergence"
#: The key and value of the parquet schema metadata that marks a table this
#: module wrote (an existing parquet file is replaced only when it has it).
PARQUET_MARK = (b"dmarl_jax", b"episode table")
#: Rows formatted at a time when writing CSV (bounds the memory of the text).
CSV_ROWS = 65536


class EpisodeTableError(ValueError):
    """The table cannot be built or written as asked (one line)."""


# -- the table -----------------------------------------------------------------------


def episode_table(results, definition: str | None = None) -> dict[str, np.ndarray]:
    """Every episode of a results folder as a long table, one row per
    experiment x setting x restart x episode in that order (the order of
    results.npz's ``[settings, restarts, episodes]`` arrays, flattened).

    Columns, in order:

    - ``experiment`` (str): the experiment's name.
    - ``setting`` (int64): the setting's index within its experiment, as
      summary.csv's ``setting``.
    - one column per swept key (``agent.alpha``, ``reward.beta``, ...), in
      the order first met: the setting's value, float64 when every value of
      the column is a number, int64 when every one is an integer, bool when
      every one is a bool, else str (a list as JSON). A row whose setting
      does not set the key (another experiment's key, or a ``settings``
      sweep that sets it in some settings only) is missing there, as in
      summary.csv: NaN in a numeric column (an int or bool column with a
      missing value becomes float64), ``""`` in a str one.
    - ``restart``, ``episode`` (int64): 0-based.
    - every per-episode array of results.npz (``[settings, restarts,
      episodes]``), with its stored dtype: ``success`` (bool) and ``steps``
      (int32) first, then the others as stored (``final_distance``,
      ``returns``, ``start_distance``: float32). A column some experiment
      lacks is missing there, as above. Per-run arrays (``total_steps``,
      the sum of ``steps``) and traces are left out.
    - ``episodes_to_convergence`` (int64): the restart's first converged
      episode (0-based) under ``definition``, the same on each of its rows;
      -1 (:data:`dmarl_jax.report.metrics.NEVER`) if it never converged.

    Args:
      results: a results folder (a path, read with
        :func:`dmarl_jax.engine.folder.load_experiments`, every file
        checked), what :func:`dmarl_jax.engine.store.load` returns, an
        :class:`~dmarl_jax.engine.execute.ExperimentResult` or a list of
        them.
      definition: the convergence definition (a key of
        :data:`dmarl_jax.report.metrics.DEFINITIONS`); None: each
        experiment's headline one (its config's ``metrics.definition``,
        summary.csv's ``definition``).

    Returns:
      ``{column: 1-D array}``, every array of the same length.

    Raises:
      store.ResultsError: a folder that is not complete or is damaged.
      EpisodeTableError: an experiment lacks ``steps`` or ``success`` of
        shape [settings, restarts, episodes], or ``definition`` is unknown.
    """
    if definition is not None and definition not in metrics.DEFINITIONS:
        raise EpisodeTableError(f"definition {definition!r} is unknown; allowed: {', '.join(metrics.DEFINITIONS)}")
    parts = [
        _part(name, overrides, arrays, definition or own) for name, overrides, arrays, own in _experiments(results)
    ]
    swept = _union(p["swept"] for p in parts)
    measures = _union(p["measures"] for p in parts)
    per_part = [np.full(len(p["overrides"]), p["per_setting"], np.int64) for p in parts]
    counts = np.concatenate(per_part) if per_part else np.zeros(0, np.int64)
    table = {
        "experiment": _strings([np.full(p["rows"], p["name"]) for p in parts]),
        "setting": _concat([p["setting"] for p in parts], np.int64),
    }
    for key in swept:
        table[key] = np.repeat(_typed([ov.get(key, _MISSING) for p in parts for ov in p["overrides"]]), counts)
    table["restart"] = _concat([p["restart"] for p in parts], np.int64)
    table["episode"] = _concat([p["episode"] for p in parts], np.int64)
    for key in measures:
        table[key] = _join([p["measures"].get(key) for p in parts], [p["rows"] for p in parts])
    table[CONVERGENCE] = _concat([p["convergence"] for p in parts], np.int64)
    return table


def _experiments(results):
    """(name, overrides, arrays, headline definition) of each experiment."""
    if isinstance(results, (str, os.PathLike)):
        results = folder.load_experiments(results)
    if isinstance(results, ExperimentResult):
        results = [results]
    if isinstance(results, dict) and {"arrays", "meta"} <= set(results):
        return _from_store(results)
    if isinstance(results, (list, tuple)) and all(isinstance(r, ExperimentResult) for r in results):
        return [
            (r.cfg["experiment"]["name"], list(r.overrides), r.arrays, r.cfg["metrics"]["definition"]) for r in results
        ]
    raise EpisodeTableError(
        f"expected a results folder, what store.load returns or ExperimentResults; got {type(results).__name__}"
    )


def _from_store(loaded: dict):
    """The experiments of a :func:`dmarl_jax.engine.store.load` dict: swept
    values from meta.json, arrays by the longest experiment name that
    prefixes them (as the store checks them), the headline definition from
    summary.csv."""
    meta = loaded["meta"]
    if meta.get("complete") is not True:
        raise store.IncompleteResultsError(
            "the results are not complete (read with allow_incomplete=True): there are no per-episode arrays yet"
        )
    exps = meta.get("experiments") or []
    names = [e["name"] for e in exps]
    arrays: dict[str, dict] = {n: {} for n in names}
    for k, v in loaded["arrays"].items():
        owner = max((n for n in names if k.startswith(f"{n}.")), key=len, default=None)
        if owner is not None:
            arrays[owner][k[len(owner) + 1 :]] = v
    heads: dict = {}
    for row in loaded.get("summary") or []:
        heads.setdefault(row.get("experiment"), row.get("definition"))
    return [
        (
            e["name"],
            list(e.get("settings", [{}])),
            arrays[e["name"]],
            heads.get(e["name"]) or metrics.DEFAULT_DEFINITION,
        )
        for e in exps
    ]


def _part(name: str, overrides: list, arrays: dict, definition: str) -> dict:
    """One experiment's columns."""
    where = f"experiment {name}"
    for k in ("success", "steps"):
        if k not in arrays:
            raise EpisodeTableError(f"{where} has no {k} array, so it has no per-episode results")
    shape = np.shape(arrays["steps"])
    if len(shape) != 3 or np.shape(arrays["success"]) != shape or shape[0] != len(overrides):
        raise EpisodeTableError(
            f"{where}: steps {shape} and success {np.shape(arrays['success'])} must both be "
            f"[{len(overrides)} settings, restarts, episodes]"
        )
    if definition not in metrics.DEFINITIONS:
        raise EpisodeTableError(
            f"{where}: convergence definition {definition!r} is unknown; allowed: {', '.join(metrics.DEFINITIONS)}"
        )
    S, R, K = shape
    order = ["success", "steps"] + [k for k in arrays if k not in ("success", "steps")]
    measures = {}
    for k in order:
        a = np.asarray(arrays[k])
        if a.shape == shape and (a.dtype == bool or np.issubdtype(a.dtype, np.number)) and not k.startswith("_"):
            if k in INDEX or k == CONVERGENCE:
                raise EpisodeTableError(f"{where}: its array {k!r} has the name of a column of the table")
            measures[k] = a.reshape(-1)
    conv = metrics.episodes_to_convergence(arrays["success"], arrays["steps"], definition)
    return {
        "name": name,
        "overrides": overrides,
        "rows": S * R * K,
        "per_setting": R * K,
        "swept": list(dict.fromkeys(k for ov in overrides for k in ov)),
        "measures": measures,
        "setting": np.repeat(np.arange(S), R * K),
        "restart": np.tile(np.repeat(np.arange(R), K), S),
        "episode": np.tile(np.arange(K), S * R),
        "convergence": np.repeat(np.asarray(conv).reshape(-1), K),
    }


def _union(lists) -> list:
    return list(dict.fromkeys(k for keys in lists for k in keys))


def _concat(pieces: list, dtype) -> np.ndarray:
    return np.concatenate(pieces).astype(dtype, copy=False) if pieces else np.zeros(0, dtype)


def _strings(pieces: list) -> np.ndarray:
    return np.concatenate(pieces).astype(str) if pieces else np.zeros(0, str)


class _Missing:
    def __repr__(self):
        return "<missing>"


_MISSING = _Missing()


def _typed(values: list) -> np.ndarray:
    """Swept values as one typed column (see :func:`episode_table`)."""
    present = [v for v in values if v is not _MISSING]
    missing = len(present) < len(values)
    if present and all(isinstance(v, (bool, np.bool_)) for v in present) and not missing:
        return np.array(values, bool)
    if (
        present
        and all(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in present)
        and not missing
    ):
        return np.array(values, np.int64)
    if present and all(isinstance(v, (int, float, np.integer, np.floating)) for v in present):
        return np.array([np.nan if v is _MISSING else float(v) for v in values], np.float64)
    return np.array(
        ["" if v is _MISSING else json.dumps(v) if isinstance(v, (list, dict)) else str(v) for v in values], str
    )


def _join(pieces: list, rows: list) -> np.ndarray:
    """One measure's column over the experiments; a missing piece is NaN
    (the column then float64)."""
    if all(p is not None for p in pieces):
        return np.concatenate(pieces) if pieces else np.zeros(0)
    return np.concatenate([np.full(n, np.nan) if p is None else p.astype(np.float64) for p, n in zip(pieces, rows)])


def _as_table(table_or_results) -> dict[str, np.ndarray]:
    """A table given as one, or built from results."""
    if isinstance(table_or_results, dict) and not {"arrays", "meta"} <= set(table_or_results):
        cols = {str(k): np.asarray(v) for k, v in table_or_results.items()}
        lengths = {v.shape for v in cols.values()}
        if len(lengths) > 1 or any(len(s) != 1 for s in lengths):
            raise EpisodeTableError(f"a table is a dict of 1-D columns of one length; got shapes {sorted(lengths)[:3]}")
        return cols
    return episode_table(table_or_results)


def n_rows(table: dict) -> int:
    return len(next(iter(table.values()))) if table else 0


# -- writing -----------------------------------------------------------------------


def table_format(path=None, format: str | None = None, flag: str | None = None) -> str:
    """The format a table is written in: ``format`` when given, else the
    suffix of ``path`` (``.csv``, ``.parquet``); CSV for no path (stdout).

    Args:
      path: the file, or None.
      format: ``"csv"``, ``"parquet"`` or None.
      flag: the command-line flag that gave ``path`` (``"--out"``), for the
        message.

    Raises:
      EpisodeTableError: the format or the suffix is unknown, or ``format``
        contradicts a known suffix (one line naming the allowed values).
    """
    suffix = Path(path).suffix.lower() if path is not None else ""
    label = f"{flag} {path}" if flag else str(path)
    if format is not None:
        if format not in FORMATS:
            raise EpisodeTableError(f"format {format!r} is unknown; allowed: {', '.join(FORMATS)}")
        if suffix in SUFFIXES and SUFFIXES[suffix] != format:
            raise EpisodeTableError(
                f"{label} is a {suffix} name but the format asked is {format}; give a name ending in .{format}"
            )
        return format
    if path is None:
        return "csv"
    if suffix not in SUFFIXES:
        what = f"the suffix {suffix!r}" if suffix else "a name without a suffix"
        raise EpisodeTableError(
            f"{label}: cannot tell the format from {what}; allowed suffixes: "
            f"{', '.join(SUFFIXES)} (or give the format: {', '.join(FORMATS)})"
        )
    return SUFFIXES[suffix]


def _pyarrow():
    """pyarrow and pyarrow.parquet, or a one-line error saying how to get them."""
    try:
        import pyarrow  # noqa: PLC0415 (optional: imported only when asked for)
        import pyarrow.parquet  # noqa: PLC0415
    except ImportError:
        raise EpisodeTableError(
            "parquet needs pyarrow, which is not installed: pip install pyarrow (or write CSV)"
        ) from None
    return pyarrow, pyarrow.parquet


def require(format: str) -> None:
    """Refuses, before any work, a format whose writer is not installed.

    Raises:
      EpisodeTableError: parquet without pyarrow (naming ``pip install pyarrow``).
    """
    if format == "parquet":
        _pyarrow()


def is_episode_table(path) -> bool:
    """True when ``path`` is a table this module writes, so that it may be
    replaced: a parquet file whose schema metadata has
    :data:`PARQUET_MARK` (read with pyarrow), or a CSV whose header line is
    one :func:`csv_chunks` writes (it begins with ``experiment,setting``,
    holds ``restart,episode`` and ends with ``episodes_to_convergence``).
    Only the header or footer is read."""
    try:
        with open(path, "rb") as f:
            head = f.read(4)
            if head == b"PAR1":
                try:
                    _, pq = _pyarrow()
                    metadata = pq.read_schema(path).metadata or {}
                except Exception:  # noqa: BLE001 (any unreadable footer: not ours)
                    return False
                return metadata.get(PARQUET_MARK[0]) == PARQUET_MARK[1]
            line = (head + f.readline(1 << 20)).decode()
    except (OSError, UnicodeDecodeError):
        return False
    try:
        header = next(csv.reader([line]), [])
    except csv.Error:
        return False
    pairs = list(itertools.pairwise(header))
    return header[:2] == ["experiment", "setting"] and ("restart", "episode") in pairs and header[-1] == CONVERGENCE


def check_target(path, flag: str | None = None) -> Path:
    """Refuses, before any work, a file that cannot be written
    (:func:`dmarl_jax.engine.paths.check_new_file`) or that exists and is
    not a table this module wrote (:func:`is_episode_table`): the library
    never replaces a file of yours.

    Raises:
      PathError: one line naming the path (and flag) and why.
    """
    p = check_new_file(path, flag)
    if os.path.lexists(p) and not is_episode_table(p):
        label = f"{flag} {path}" if flag else str(path)
        raise PathError(
            f"{label}: exists and is not an episode table written by dmarl_jax; it is left as it is "
            f"(remove it or choose another name)"
        )
    return p


def _cell_text(column: np.ndarray) -> list[str]:
    """A column's CSV fields: bools as True/False, numbers in their
    shortest round-trip form (float32 as float32), NaN as nan."""
    return column.astype(str).tolist()


def csv_chunks(table: dict, rows: int = CSV_ROWS):
    """The CSV text of ``table`` in pieces: the header, then ``rows`` rows at
    a time (so a large table is never one string)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(table))
    yield buf.getvalue()
    n = n_rows(table)
    for start in range(0, n, rows):
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerows(zip(*(_cell_text(col[start : start + rows]) for col in table.values())))
        yield buf.getvalue()


def csv_text(table_or_results) -> str:
    """The whole CSV of a table (or of results) as one string."""
    return "".join(csv_chunks(_as_table(table_or_results)))


def parquet_bytes(table_or_results) -> bytes:
    """The parquet file of a table (or of results), marked with
    :data:`PARQUET_MARK`; the columns keep their dtypes.

    Raises:
      EpisodeTableError: pyarrow is not installed.
    """
    table = _as_table(table_or_results)
    pa, pq = _pyarrow()
    t = pa.table({k: pa.array(v) for k, v in table.items()}).replace_schema_metadata(dict([PARQUET_MARK]))
    buf = io.BytesIO()
    pq.write_table(t, buf)
    return buf.getvalue()


def write_episode_table(path, table_or_results, format: str | None = None) -> Path:
    """Writes a table (or the table of results, see :func:`episode_table`)
    to ``path``, atomically (:func:`dmarl_jax.engine.files.atomic_write_bytes`:
    a reader sees the old file or the whole new one). CSV: a header line,
    bools as ``True``/``False`` (pandas reads them back as bool), numbers
    in their shortest round-trip form, NaN as ``nan``, a missing string as
    an empty field. Parquet: the columns' dtypes as they are.

    Args:
      path: the file; an existing file is replaced only when it is a table
        this module wrote (:func:`is_episode_table`).
      table_or_results: a table, or anything :func:`episode_table` takes.
      format: ``"csv"`` or ``"parquet"``; None: from the suffix of ``path``
        (``.csv``, ``.parquet``).

    Returns:
      ``path`` as a Path.

    Raises:
      EpisodeTableError: an unknown format or suffix, parquet without
        pyarrow, or results the table cannot be built from.
      PathError: ``path`` cannot be written, or holds a file this module
        did not write.
      OSError: the write failed (the old file, if any, is left as it was).
    """
    p = check_target(path)
    fmt = table_format(path, format)
    require(fmt)
    table = _as_table(table_or_results)
    data = parquet_bytes(table) if fmt == "parquet" else csv_text(table).encode()
    check_target(p)  # it may have become someone's file meanwhile
    files.atomic_write_bytes(p, data)
    return p


def to_pandas(table_or_results):
    """A pandas DataFrame of a table (or of results), a column per column,
    dtypes as in :func:`episode_table`.

    Raises:
      EpisodeTableError: pandas is not installed.
    """
    table = _as_table(table_or_results)
    try:
        import pandas as pd  # noqa: PLC0415 (optional: imported only when asked for)
    except ImportError:
        raise EpisodeTableError("to_pandas needs pandas, which is not installed: pip install pandas") from None
    return pd.DataFrame(table)
