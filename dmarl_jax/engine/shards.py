"""A sweep split into shards (``--shard K/N``): the complete folders of
its shards put back together as the arrays of one unsharded sweep, and
written as one results folder whose manifest names the shards (so that
``--resume`` merges them again).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import files, final, folder, store
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.folder import (
    MANIFEST_VERSION,
    FolderError,
    experiments_of,
    parse_shard,
    shard_text,
)
from dmarl_jax.engine.resume import first_difference


def merge(folders) -> tuple[list[ExperimentResult], list[str]]:
    """The experiments of complete shard folders (``--shard K/N``, every K
    once, the same configs) put back together, settings in their sweep's
    order: the arrays one unsharded sweep gives, since a run's numbers do
    not depend on the other settings.

    Returns:
      (experiments, the shards as ``K/N``).
    Raises:
      FolderError: a folder is not a shard, shards are missing or repeated,
        or their experiments or configs differ.
    """
    parts = []
    for f in map(Path, folders):
        try:
            loaded = store.load(f)
            exps = experiments_of(f, loaded)
        except (store.ResultsError, C.ConfigError) as err:
            raise FolderError(f"--merge: {err}") from None
        shard = parse_shard(loaded["meta"].get("shard"))
        if shard is None:
            raise FolderError(f"--merge: {f} holds a whole sweep, not a shard (--shard K/N)")
        parts.append((shard, f, exps))
    n = {s[1] for s, _, _ in parts}
    ks = sorted(s[0] for s, _, _ in parts)
    if len(n) != 1 or ks != list(range(next(iter(n)))):
        raise FolderError(
            f"--merge: the shards are {[shard_text(s) for s, _, _ in parts]}; allowed: each of "
            f"0/N to N-1/N once, for one N"
        )
    N = next(iter(n))
    parts.sort(key=lambda t: t[0][0])
    names0 = [r.cfg["experiment"]["name"] for r in parts[0][2]]
    for _, f, exps in parts[1:]:
        names = [r.cfg["experiment"]["name"] for r in exps]
        if names != names0:
            only = [x for x in names0 if x not in names] or [x for x in names if x not in names0]
            raise FolderError(
                f"--merge: {parts[0][1]} holds experiments {names0}, {f} holds {names} (differing: "
                f"{only or 'the order'}); shards of one sweep hold the same experiments"
            )
    merged = []
    for e, first in enumerate(parts[0][2]):
        name = first.cfg["experiment"]["name"]
        text = C.dumps(first.cfg)
        results = []
        for _shard, f, exps in parts:
            if C.dumps(exps[e].cfg) != text:
                raise FolderError(
                    f"--merge: {f}'s experiment {name} has another config than "
                    f"{parts[0][1]}'s (first difference: "
                    f"{first_difference(text, C.dumps(exps[e].cfg))}); shards of one sweep share "
                    f"their configs"
                )
            results.append(exps[e])
        full = grids.expand(first.cfg)
        # As an unsharded sweep assembles them: an array whose trailing shape
        # differs between settings (groups of other bins) is not stacked.
        keys = [
            k
            for k in first.arrays
            if all(k in r.arrays and r.arrays[k].shape[1:] == first.arrays[k].shape[1:] for r in results)
        ]
        arrays = {}
        for k in keys:
            a = np.empty((len(full),) + first.arrays[k].shape[1:], first.arrays[k].dtype)
            for r_k, r in enumerate(results):
                a[r_k::N] = r.arrays[k]
            arrays[k] = a
        merged.append(
            ExperimentResult(
                cfg=first.cfg,
                overrides=full,
                arrays=arrays,
                compile_s=sum(r.compile_s for r in results),
                run_s=sum(r.run_s for r in results),
                run_steps=sum(r.run_steps for r in results),
            )
        )
    return merged, [shard_text(s) for s, _, _ in parts]


def merge_manifest(folders, merged: list[ExperimentResult]) -> dict:
    """The manifest of a merged folder: its shards' folders, so that
    ``--resume`` merges them again."""
    return {
        "version": MANIFEST_VERSION,
        "kind": "merge",
        "merged_from": [os.path.abspath(f) for f in folders],
        "experiments": [
            {
                "name": r.cfg["experiment"]["name"],
                "config": f"{r.cfg['experiment']['name']}.toml",
                "text": C.dumps(r.cfg),
            }
            for r in merged
        ],
    }


def merge_into(
    out: Path, folders: list, command: list, report: final.Report, repair: bool = False, log: Callable = lambda *a: None
) -> tuple[list[ExperimentResult], list[str]]:
    """One complete results folder ``out`` from the complete ``folders`` of
    every shard of a sweep (no computing); ``repair``: ``out`` is a merged
    folder being written again (``--resume``).

    Returns:
      (the merged experiments, the shards as ``K/N``).
    Raises:
      FolderError: the shards do not make one sweep, or ``out`` is taken.
      OSError: a file could not be written.
    """
    merged, shard_names = merge(folders)
    if not repair:
        folder.check_new(out)
    lock = folder.lock(out)
    try:
        names = [r.cfg["experiment"]["name"] for r in merged]
        files.atomic_write_text(out / "manifest.json", files.json_text(merge_manifest(folders, merged)))
        folder.write_configs(out, names, [C.dumps(r.cfg) for r in merged])
        meta = {
            "version": store.META_VERSION,
            "complete": False,
            "command": command,
            "merged_from": [os.path.abspath(f) for f in folders],
            "shards": shard_names,
            "compile_s": sum(r.compile_s for r in merged),
            "run_s": sum(r.run_s for r in merged),
        }
        files.atomic_write_text(out / "meta.json", files.json_text(meta))
        files.clean_temporaries(out)
        final.write_final(out, merged, meta, report, log)
    finally:
        lock.release()
    return merged, shard_names
