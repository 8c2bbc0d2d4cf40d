"""Resuming a sweep: the configs it runs again (those saved in its folder,
restored from the manifest where edited), the sources a damaged manifest
is rebuilt from, the shard and chunk plan it keeps, and the checks it must
pass (same configs, same chunk plan, same numeric code). The manifest
itself is :mod:`dmarl_jax.engine.folder`'s.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from dmarl_jax.engine import files, store
from dmarl_jax.engine.execute import code_fingerprint
from dmarl_jax.engine.folder import FolderError, config_file_text, own_config, parse_shard, shard_text
from dmarl_jax.engine.plan import Plan


def resume_config_paths(out: Path, m: dict, log=lambda *a: None) -> list[str]:
    """The configs a resumed sweep runs, those saved in its folder; one that
    is missing, damaged or edited is restored from the manifest's copy."""
    paths = []
    n = len(m["experiments"])
    for i, e in enumerate(m["experiments"]):
        path = out / e["config"]
        want = config_file_text(i + 1, n, e["name"], e["text"])
        try:
            ok = path.read_text() == want
        except (OSError, UnicodeDecodeError):
            ok = False
        if not ok:
            log(f"{path} is missing or not the config the sweep saved; restoring it from manifest.json")
            files.atomic_write_text(path, want)
        paths.append(str(path))
    return paths


def rebuild_sources(out: Path) -> tuple[list[str], dict]:
    """For a damaged manifest: the configs saved in the folder, in their
    experiments' order, and what meta.json recorded of the plan (its
    ``plan_id``, ``code``, ``shard`` and ``chunk_runs``, where readable).

    Raises:
      FolderError: the saved configs do not make a whole sweep.
    """
    found: dict[int, dict[int, str]] = {}
    for f in sorted(out.glob("*.toml")):
        own = own_config(f)
        if own is not None:
            found.setdefault(own[1], {})[own[0]] = str(f)
    n = max(found, key=lambda k: len(found[k]), default=0)
    if not n or sorted(found[n]) != list(range(1, n + 1)):
        raise FolderError(
            f"--resume {out}: manifest.json is damaged and the configs saved beside it do not make "
            f"a whole sweep, so it cannot be rebuilt; start again with a new --out"
        )
    try:
        meta = store.read_json(out / "meta.json") or {}
    except store.CorruptResultsError:
        meta = {}
    plan = {k: meta[k] for k in ("plan_id", "code", "shard", "chunk_runs") if k in meta}
    return [found[n][i] for i in range(1, n + 1)], plan


def stored_shard(m: dict, asked: tuple | None, out: Path) -> tuple | None:
    """The shard a resumed sweep runs: its manifest's (a different --shard
    is refused)."""
    stored = parse_shard(m.get("shard"))
    if asked is not None and asked != stored:
        raise FolderError(
            f"--resume {out}: the sweep runs shard {shard_text(stored) or 'all'}, not "
            f"{shard_text(asked)}; resume it without --shard"
        )
    return stored


def stored_chunk_runs(m: dict) -> dict:
    """``{"<experiment>-<group>": chunk_runs}`` of a manifest, to plan the
    same chunks again."""
    return {f"{e['name']}-{g['group']}": g["chunk_runs"] for e in m["experiments"] for g in e["groups"]}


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
            raise FolderError(
                f"--resume {out}: experiment {e.name}'s config differs from the one the "
                f"sweep started with (first difference: {first_difference(rec['text'], text)}); "
                f"resume with the same config and --set, or start a new --out"
            )
    if p.id != m["plan_id"]:
        raise FolderError(f"--resume {out}: the chunk plan differs from the stored one; start a new --out")
    if m.get("code") != code_fingerprint() and not force:
        raise FolderError(
            f"--resume {out}: the code that computes the numbers (dmarl_jax's numeric "
            f"modules, or jax, jaxlib, numpy) changed since the sweep started, so its "
            f"chunks would mix two programs; start a new --out, or --force to resume anyway"
        )


def first_difference(a: str, b: str) -> str:
    """The first line that differs between two texts."""
    for line in difflib.unified_diff(a.splitlines(), b.splitlines(), lineterm="", n=0):
        if line.startswith(("-", "+")) and not line.startswith(("---", "+++")):
            return line
    return "(the recorded settings differ)"
