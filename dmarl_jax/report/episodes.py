"""A results folder's per-episode results as one long table: a row per
setting x restart x episode, as a dict of equal-length NumPy columns
(:func:`episode_table`, built in :mod:`dmarl_jax.report.long_table`),
written as CSV or parquet (:func:`write_episode_table`) or handed to pandas
(:func:`to_pandas`).

Neither pandas nor pyarrow is a dependency: CSV needs neither, parquet
needs pyarrow and :func:`to_pandas` pandas, each imported only when asked
for. ``python -m dmarl_jax.export DIR`` is the command line.
"""

from __future__ import annotations

import csv
import io
import itertools
from pathlib import Path

import numpy as np

from dmarl_jax.engine import owned
from dmarl_jax.report.long_table import CONVERGENCE, EpisodeTableError, episode_table

__all__ = [
    "CSV_ROWS",
    "FORMATS",
    "PARQUET_MARK",
    "SUFFIXES",
    "EpisodeTableError",
    "check_target",
    "csv_chunks",
    "csv_text",
    "episode_table",
    "is_episode_table",
    "n_rows",
    "parquet_bytes",
    "require",
    "table_format",
    "to_pandas",
    "write_episode_table",
]

#: The formats :func:`write_episode_table` writes, by name and by file suffix.
FORMATS = ("csv", "parquet")
SUFFIXES = {".csv": "csv", ".parquet": "parquet"}
#: The key and value of the parquet schema metadata that marks a table this
#: module wrote (an existing parquet file is replaced only when it has it).
PARQUET_MARK = (b"dmarl_jax", b"episode table")
#: Rows formatted at a time when writing CSV (bounds the memory of the text).
CSV_ROWS = 65536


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
    """True when ``path`` looks like a table this module writes (whether
    it may be replaced is its folder's ledger's to say, :func:`check_target`): a parquet file whose schema metadata has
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
    not a file the library wrote there (:func:`dmarl_jax.engine.owned.check_file`:
    its folder's ledger does not record its bytes): the library never
    replaces a file of yours.

    Raises:
      PathError, owned.NotOwnedError: one line naming the path (and flag) and why.
    """
    return owned.check_file(path, flag)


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
      path: the file; an existing file is replaced only when the library
        wrote it there (:func:`check_target`).
      table_or_results: a table, or anything :func:`episode_table` takes.
      format: ``"csv"`` or ``"parquet"``; None: from the suffix of ``path``
        (``.csv``, ``.parquet``).

    Returns:
      ``path`` as a Path.

    Raises:
      EpisodeTableError: an unknown format or suffix, parquet without
        pyarrow, or results the table cannot be built from.
      PathError: ``path`` cannot be written.
      owned.NotOwnedError: it holds a file the library did not write.
      OSError: the write failed (the old file, if any, is left as it was).
    """
    p = check_target(path)
    fmt = table_format(path, format)
    require(fmt)
    table = _as_table(table_or_results)
    data = parquet_bytes(table) if fmt == "parquet" else csv_text(table).encode()
    return owned.write_file(p, data)  # checked again: it may have become someone's file meanwhile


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
