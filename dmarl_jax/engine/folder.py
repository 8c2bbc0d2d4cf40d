"""A sweep's results folder before and between runs: where a new sweep may
write, the manifest that makes it resumable, the checks a resume must pass
(same configs, same chunk plan, same numeric code), reading a finished
folder back, and merging the folders of a sweep split into shards.

The files themselves are written by :mod:`dmarl_jax.engine.store`.
"""

from __future__ import annotations

import datetime as dt
import difflib
from pathlib import Path

import numpy as np

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import store
from dmarl_jax.engine.execute import ExperimentResult, code_fingerprint
from dmarl_jax.engine.plan import Plan, shard_of

MANIFEST_VERSION = 1


class FolderError(ValueError):
    """A results folder cannot be written or resumed (one line)."""


def default_out() -> Path:
    """A new folder ``runs/sweep-<date>-<time>`` (suffixed if taken)."""
    base = Path("runs") / f"sweep-{dt.datetime.now():%Y%m%d-%H%M%S}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def manifest(p: Plan) -> dict:
    """What a resume needs to continue ``p``: its id, the code fingerprint,
    and each experiment's config file, hash and chunk layout."""
    return {
        "version": MANIFEST_VERSION,
        "plan_id": p.id,
        "code": code_fingerprint(),
        "experiments": [{"name": e.name, "hash": e.hash, "config": f"{e.name}.toml",
                         "settings": len(e.configs), "restarts": e.cfg["experiment"]["restarts"],
                         "groups": [{"group": g.index, "settings": len(g.settings), "runs": g.runs,
                                     "chunk_runs": g.chunk_runs, "chunks": g.n_chunks}
                                    for g in e.groups]}
                        for e in p.experiments],
        "chunks": p.n_chunks,
        "estimate": p.estimate,
        "shard": shard_text(p.experiments[0].shard) if p.experiments else None,
    }


def shard_text(shard: tuple | None) -> str | None:
    """``"K/N"`` of a shard, None for a whole sweep."""
    return None if shard is None else f"{shard[0]}/{shard[1]}"


def parse_shard(text: str | None) -> tuple | None:
    """``"K/N"`` as (K, N), 0 <= K < N.

    Raises:
      FolderError: not of that form.
    """
    if text is None:
        return None
    k, _, n = str(text).partition("/")
    if not (k.isdigit() and n.isdigit() and 0 <= int(k) < int(n)):
        raise FolderError(f"--shard {text!r}: expected K/N with 0 <= K < N, e.g. --shard 0/4")
    return int(k), int(n)


def read_manifest(out: Path) -> dict:
    """The manifest of a folder to resume.

    Raises:
      FolderError: none there, or one of another version.
    """
    m = store.read_json(out / "manifest.json")
    if m is None:
        raise FolderError(f"--resume {out}: no readable manifest.json there (not a sweep folder, or one "
                          f"killed before it planned anything: start it again with --out {out})")
    if m.get("version") != MANIFEST_VERSION or "experiments" not in m:
        raise FolderError(f"--resume {out}: manifest version {m.get('version')!r}; allowed: {MANIFEST_VERSION}")
    return m


def config_paths(out: Path, m: dict) -> list[str]:
    """The configs a resumed sweep runs: those saved in its folder."""
    return [str(out / e["config"]) for e in m["experiments"]]


def stored_shard(m: dict, asked: tuple | None, out: Path) -> tuple | None:
    """The shard a resumed sweep runs: its manifest's (a different --shard
    is refused)."""
    stored = parse_shard(m.get("shard"))
    if asked is not None and asked != stored:
        raise FolderError(f"--resume {out}: the sweep runs shard {shard_text(stored) or 'all'}, not "
                          f"{shard_text(asked)}; resume it without --shard")
    return stored


def stored_chunk_runs(m: dict) -> dict:
    """``{"<experiment>-<group>": chunk_runs}`` of a manifest, to plan the
    same chunks again."""
    return {f"{e['name']}-{g['group']}": g["chunk_runs"] for e in m["experiments"] for g in e["groups"]}


def check_new(out: Path, names: list[str]) -> None:
    """Refuses an ``--out`` that holds anything but what a sweep killed
    before its manifest leaves behind (its lock, temporaries and configs).

    Raises:
      FolderError: naming what to do instead.
    """
    if not out.exists():
        return
    if not out.is_dir():
        raise FolderError(f"--out {out} exists and is not a folder")
    own = {".lock"} | {f"{n}.toml" for n in names}
    others = [f.name for f in out.iterdir() if f.name not in own and not f.name.endswith(".tmp")]
    if others:
        hint = (f"it holds a sweep: continue it with --resume {out}" if "manifest.json" in others
                else "choose a new or empty folder")
        raise FolderError(f"--out {out} exists and is not empty ({hint})")


def check_resume(out: Path, p: Plan, m: dict, texts: list[str], force: bool = False) -> None:
    """Refuses to resume ``m`` with plan ``p`` when the experiments, a
    config (``texts``: each config as TOML, in order), the chunk plan or,
    unless ``force``, the numeric code differ from the sweep's start.

    Raises:
      FolderError: naming the first difference.
    """
    names = [e.name for e in p.experiments]
    want = [e["name"] for e in m["experiments"]]
    if names != want:
        raise FolderError(f"--resume {out}: the sweep ran experiments {want}; the configs given are {names}")
    for e, rec, text in zip(p.experiments, m["experiments"], texts):
        if e.hash != rec["hash"]:
            saved = (out / rec["config"]).read_text() if (out / rec["config"]).is_file() else ""
            raise FolderError(f"--resume {out}: experiment {e.name}'s config differs from the one the "
                              f"sweep started with (first difference: {first_difference(saved, text)}); "
                              f"resume with the same config and --set, or start a new --out")
    if p.id != m["plan_id"]:
        raise FolderError(f"--resume {out}: the chunk plan differs from the stored one; start a new --out")
    if m.get("code") != code_fingerprint() and not force:
        raise FolderError(f"--resume {out}: the code that computes the numbers (dmarl_jax's numeric "
                          f"modules, or jax, jaxlib, numpy) changed since the sweep started, so its "
                          f"chunks would mix two programs; start a new --out, or --force to resume anyway")


def first_difference(a: str, b: str) -> str:
    """The first line that differs between two texts."""
    for line in difflib.unified_diff(a.splitlines(), b.splitlines(), lineterm="", n=0):
        if line.startswith(("-", "+")) and not line.startswith(("---", "+++")):
            return line
    return "(the recorded settings differ)"


def load_experiments(folder) -> list[ExperimentResult]:
    """The experiments of a complete results folder (``python -m
    dmarl_jax.sweep --out DIR``): each experiment's config from
    ``<name>.toml``, its arrays from results.npz (a shard's settings only,
    for a folder of one shard: its ``meta["shard"]``).

    Raises:
      store.ResultsError: the sweep has not finished, or a file is damaged.
    """
    folder = Path(folder)
    return _experiments(folder, store.load(folder))


def _experiments(folder: Path, loaded: dict) -> list[ExperimentResult]:
    """:func:`load_experiments` of a folder already read by store.load."""
    shard = parse_shard(loaded["meta"].get("shard"))
    out = []
    for exp in loaded["meta"]["experiments"]:
        name = exp["name"]
        cfg = C.load(folder / f"{name}.toml")
        prefix = f"{name}."
        arrays = {k[len(prefix):]: v for k, v in loaded["arrays"].items() if k.startswith(prefix)}
        out.append(ExperimentResult(cfg=cfg, overrides=shard_of(grids.expand(cfg), shard), arrays=arrays,
                                    compile_s=float(exp.get("compile_s", 0.0)),
                                    run_s=float(exp.get("run_s", 0.0)),
                                    run_steps=int(exp.get("run_steps", 0))))
    return out


def merge(folders) -> tuple[list[ExperimentResult], list[str]]:
    """The experiments of complete shard folders (``--shard K/N``, every K
    once, the same configs) put back together, settings in their sweep's
    order: the arrays one unsharded sweep gives, since a run's numbers do
    not depend on the other settings.

    Returns:
      (experiments, the shards as ``K/N``).
    Raises:
      FolderError: a folder is not a shard, shards are missing or repeated,
        or the configs differ.
    """
    parts = []
    for f in map(Path, folders):
        try:
            loaded = store.load(f)
        except store.ResultsError as err:
            raise FolderError(f"--merge: {err}") from None
        shard = parse_shard(loaded["meta"].get("shard"))
        if shard is None:
            raise FolderError(f"--merge: {f} holds a whole sweep, not a shard (--shard K/N)")
        parts.append((shard, f, _experiments(f, loaded)))
    n = {s[1] for s, _, _ in parts}
    ks = sorted(s[0] for s, _, _ in parts)
    if len(n) != 1 or ks != list(range(next(iter(n)))):
        raise FolderError(f"--merge: the shards are {[shard_text(s) for s, _, _ in parts]}; allowed: each of "
                          f"0/N to N-1/N once, for one N")
    N = next(iter(n))
    parts.sort(key=lambda t: t[0][0])
    merged = []
    for e, first in enumerate(parts[0][2]):
        name = first.cfg["experiment"]["name"]
        text = C.dumps(first.cfg)
        results = []
        for shard, f, exps in parts:
            if e >= len(exps) or C.dumps(exps[e].cfg) != text:
                raise FolderError(f"--merge: {f}'s experiment {name} has another config than "
                                  f"{parts[0][1]}'s; shards of one sweep share their configs")
            results.append(exps[e])
        full = grids.expand(first.cfg)
        keys = [k for k in first.arrays if all(k in r.arrays and r.arrays[k].shape[1:] == first.arrays[k].shape[1:]
                                               for r in results)]
        arrays = {}
        for k in keys:
            a = np.empty((len(full),) + first.arrays[k].shape[1:], first.arrays[k].dtype)
            for r_k, r in enumerate(results):
                a[r_k::N] = r.arrays[k]
            arrays[k] = a
        merged.append(ExperimentResult(cfg=first.cfg, overrides=full, arrays=arrays,
                                       compile_s=sum(r.compile_s for r in results),
                                       run_s=sum(r.run_s for r in results),
                                       run_steps=sum(r.run_steps for r in results)))
    return merged, [shard_text(s) for s, _, _ in parts]
