"""Resuming a sweep: the configs it runs again (those saved in its folder,
restored from the manifest where edited), the sources a damaged manifest
is rebuilt from, the shard and chunk plan it keeps, and the checks it must
pass (same configs, same chunk plan, same numeric code), and the config
keys added since an older folder was written, which a resume fills with
their defaults where those change no number. The manifest itself is
:mod:`dmarl_jax.engine.folder`'s.
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path

import jax

from dmarl_jax import config as C
from dmarl_jax.config import schema
from dmarl_jax.engine import files, store
from dmarl_jax.engine.execute import code_fingerprint
from dmarl_jax.engine.folder import FolderError, config_file_text, own_config, parse_shard, shard_text
from dmarl_jax.engine.plan import ExperimentPlan, Plan, config_hash

#: Config keys added since results folders were first written, each with
#: the configs where its default changes no number (every config written
#: before the key existed): the pose goals' angle tolerance and scale read
#: by pose goals only.
ADDED_KEYS: dict[str, Callable[[dict], bool]] = {
    "env.angle_tolerance": lambda cfg: cfg["env"]["goal"] != "pose",
    "env.angle_scale": lambda cfg: cfg["env"]["goal"] != "pose",
}


def resume_config_paths(out: Path, m: dict, log=lambda *a: None) -> list[str]:
    """The configs a resumed sweep runs, those saved in its folder; one that
    is missing, damaged or edited is restored from the manifest's copy, and
    the file found in its place is kept beside it (:func:`keep_aside`), so
    that an edit of the user's is never lost."""
    paths = []
    n = len(m["experiments"])
    for i, e in enumerate(m["experiments"]):
        path = out / e["config"]
        want = config_file_text(i + 1, n, e["name"], e["text"])
        try:
            ok = path.read_bytes() == want.encode()
        except OSError:
            ok = False
        if not ok:
            kept = keep_aside(path)
            also = f"; the file found there is kept as {kept}" if kept else ""
            log(f"{path} is missing or not the config the sweep saved; restoring it from manifest.json{also}")
            files.atomic_write_text(path, want)
        paths.append(str(path))
    return paths


def keep_aside(path: Path) -> Path | None:
    """Renames the file at ``path`` to the first free ``<name>.found-<k>``
    beside it (none is ever replaced); None where nothing is there."""
    if not path.is_file():
        return None
    k = 1
    while True:
        aside = path.with_name(f"{path.name}.found-{k}")
        if os.path.lexists(aside):
            k += 1
            continue
        try:
            os.link(path, aside)  # fails where the name was taken meanwhile: nothing is replaced
        except FileExistsError:
            continue
        except OSError:  # a file system without hard links
            os.rename(path, aside)
            return aside
        os.unlink(path)
        return aside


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


def check_resume(
    out: Path,
    p: Plan,
    m: dict,
    texts: list[str],
    force: bool = False,
    log: Callable = lambda line: print(line, file=sys.stderr),
    writer: bool | None = None,
) -> None:
    """Refuses to resume ``m`` with plan ``p`` when the experiments, a
    config (``texts``: each config as TOML, in order), the chunk plan or,
    unless ``force``, the numeric code differ from the sweep's start.

    A config saved before keys of :data:`ADDED_KEYS` existed is resumed with
    their defaults where those change no number: ``p`` keeps the stored
    config's hash (its chunks stay valid), ``log`` hears one line, and the
    writing process (``writer``; None: JAX's process 0) records the keys
    filled in the manifest's entry of the experiment (``"filled_defaults"``).

    Raises:
      FolderError: naming the first difference.
    """
    names = [e.name for e in p.experiments]
    want = [e["name"] for e in m["experiments"]]
    if names != want:
        raise FolderError(f"--resume {out}: the sweep ran experiments {want}; the configs given are {names}")
    recorded = False
    for i, (e, rec, text) in enumerate(zip(p.experiments, m["experiments"], texts)):
        if e.hash == rec["hash"]:
            continue
        filled = filled_defaults(e, rec)
        if filled is None:
            raise FolderError(_differs(out, e, rec, text))
        p.experiments[i] = dataclasses.replace(e, hash=rec["hash"])
        listed = ", ".join(f"{k} = {v!r}" for k, v in filled.items())
        log(
            f"{out}: {e.name}'s config was saved before {', '.join(filled)} existed; "
            f"resuming with the defaults {listed}, which change no number"
        )
        if rec.get("filled_defaults") != filled:
            rec["filled_defaults"] = filled
            recorded = True
    if p.id != m["plan_id"]:
        raise FolderError(f"--resume {out}: the chunk plan differs from the stored one; start a new --out")
    if m.get("code") != code_fingerprint() and not force:
        raise FolderError(
            f"--resume {out}: the code that computes the numbers (dmarl_jax's numeric "
            f"modules, or jax, jaxlib, numpy) changed since the sweep started, so its "
            f"chunks would mix two programs; start a new --out, or --force to resume anyway"
        )
    if recorded and (jax.process_index() == 0 if writer is None else writer):
        files.atomic_write_text(out / "manifest.json", files.json_text(m))


def filled_defaults(e: ExperimentPlan, rec: dict) -> dict | None:
    """``{key: default}`` of the :data:`ADDED_KEYS` that the manifest's
    config ``rec`` lacks, when ``e`` without them is that config (the same
    hash) and their defaults change none of its numbers; None otherwise."""
    try:
        stored = tomllib.loads(rec["text"])
    except tomllib.TOMLDecodeError:
        return None
    filled, older = {}, {section: dict(body) for section, body in e.cfg.items()}
    for key, harmless in ADDED_KEYS.items():
        section, name = key.split(".")
        if name in stored.get(section, {}) or older.get(section, {}).get(name) is None:
            continue
        if older[section][name] != _default(key) or not harmless(e.cfg):
            return None
        filled[key] = older[section].pop(name)
    if not filled or config_hash(older, e.trace_episodes, e.return_q) != rec["hash"]:
        return None
    return filled


def _default(key: str):
    section, name = key.split(".")
    return schema.SCHEMA[section][name].default


def _value(cfg: dict, key: str):
    section, name = key.split(".")
    return cfg.get(section, {}).get(name)


def _differs(out: Path, e: ExperimentPlan, rec: dict, text: str) -> str:
    """The refusal of a config that differs from the stored one: the first
    differing line (keys added since the stored config was saved aside)
    and advice that works."""
    try:
        stored = tomllib.loads(rec["text"])
    except tomllib.TOMLDecodeError:
        stored = {}
    # Keys added since, at their defaults: lacking from the stored config, they are no difference.
    newer = [
        key
        for key in ADDED_KEYS
        if _value(stored, key) is None and _default(key) is not None and _value(e.cfg, key) == _default(key)
    ]
    older = {
        section: {k: v for k, v in body.items() if f"{section}.{k}" not in newer} for section, body in e.cfg.items()
    }
    older_text = C.dumps(older) if newer else text
    if newer and rec["text"].splitlines() == older_text.splitlines():
        return (
            f"--resume {out}: experiment {e.name}'s config was saved before {', '.join(newer)} existed, "
            f"and their defaults would change its numbers; resume it with the dmarl_jax version that "
            f"started it, or start a new --out"
        )
    return (
        f"--resume {out}: experiment {e.name}'s config differs from the one the sweep started with "
        f"(first difference: {first_difference(rec['text'], older_text)}); resume with the same config "
        f"and --set, or start a new --out"
    )


def first_difference(a: str, b: str) -> str:
    """The first line that differs between two texts."""
    for line in difflib.unified_diff(a.splitlines(), b.splitlines(), lineterm="", n=0):
        if line.startswith(("-", "+")) and not line.startswith(("---", "+++")):
            return line
    return "(the recorded settings differ)"
