"""A results folder's per-episode results as one long table: a row per
setting x restart x episode, as a dict of equal-length NumPy columns
(:func:`episode_table`); :mod:`dmarl_jax.report.episodes` writes it as CSV
or parquet and hands it to pandas.
"""

from __future__ import annotations

import json
import os

import numpy as np

from dmarl_jax.engine import folder, store
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.report import metrics

#: The columns every table starts with, and the per-restart column it ends with.
INDEX = ("experiment", "setting", "restart", "episode")
CONVERGENCE = "episodes_to_convergence"


class EpisodeTableError(ValueError):
    """The table cannot be built or written as asked (one line)."""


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
