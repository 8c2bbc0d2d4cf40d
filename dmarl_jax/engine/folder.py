"""A results folder before and between runs: which folders a sweep may write
(only new, empty or its own, :mod:`dmarl_jax.engine.owned`), the manifest that makes it resumable and the
saved configs it is rebuilt from (the checks a resume must pass:
:mod:`dmarl_jax.engine.resume`), and reading a finished folder back
(merging the folders of a sweep split into shards:
:mod:`dmarl_jax.engine.shards`).

The files themselves are written and checked by :mod:`dmarl_jax.engine.store`
(the chunks by :mod:`dmarl_jax.engine.chunks`).
"""

from __future__ import annotations

import datetime as dt
import re
import tomllib
from pathlib import Path
from typing import overload

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import files, owned, paths, store
from dmarl_jax.engine.execute import ExperimentResult, code_fingerprint
from dmarl_jax.engine.plan import Plan
from dmarl_jax.engine.settings import shard_of

MANIFEST_VERSION = 2
#: The first line of every config the library saves in a results folder:
#: the experiments' order (which files are its own, the ledger says,
#: :mod:`dmarl_jax.engine.owned`).
CONFIG_HEADER = "# dmarl_jax results folder: experiment {i} of {n}, {name}, as run; --resume reads this file\n"
_HEADER = re.compile(r"# dmarl_jax results folder: experiment (\d+) of (\d+), ")


class FolderError(ValueError):
    """A results folder cannot be written or resumed (one line)."""


class DamagedManifestError(FolderError):
    """manifest.json is there but damaged; ``--resume`` rebuilds it."""


def default_out() -> Path:
    """A new folder ``runs/sweep-<date>-<time>`` (suffixed if taken)."""
    base = Path("runs") / f"sweep-{dt.datetime.now():%Y%m%d-%H%M%S}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def manifest(p: Plan, texts: list[str], code: str | None = None) -> dict:
    """What a resume needs to continue ``p``: its id, the code fingerprint,
    and each experiment's config (file, hash and text) and chunk layout."""
    return {
        "version": MANIFEST_VERSION,
        "kind": "sweep",
        "plan_id": p.id,
        "code": code or code_fingerprint(),
        "experiments": [
            {
                "name": e.name,
                "hash": e.hash,
                "config": f"{e.name}.toml",
                "text": text,
                "settings": len(e.configs),
                "restarts": e.cfg["experiment"]["restarts"],
                "groups": [
                    {
                        "group": g.index,
                        "settings": len(g.settings),
                        "runs": g.runs,
                        "chunk_runs": g.chunk_runs,
                        "chunks": g.n_chunks,
                    }
                    for g in e.groups
                ],
            }
            for e, text in zip(p.experiments, texts)
        ],
        "chunks": p.n_chunks,
        "estimate": p.estimate,
        "shard": shard_text(p.experiments[0].shard) if p.experiments else None,
    }


@overload
def shard_text(shard: tuple) -> str: ...
@overload
def shard_text(shard: None) -> None: ...
@overload
def shard_text(shard: tuple | None) -> str | None: ...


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


# -- what the library owns ------------------------------------------------------


def config_file_text(i: int, n: int, name: str, text: str) -> str:
    """A config as saved in a results folder: :data:`CONFIG_HEADER`, then
    the TOML (experiment ``i`` of ``n``, counted from 1)."""
    return CONFIG_HEADER.format(i=i, n=n, name=name) + text


def own_config(path: Path) -> tuple[int, int, str] | None:
    """(i, n, TOML text) of a file under :data:`CONFIG_HEADER`, None for any
    other file (or one it cannot read). The header says which experiment a
    saved config is; whether the library may replace the file is the
    ledger's to say (:mod:`dmarl_jax.engine.owned`), never the header's."""
    try:
        with open(path, "rb") as f:
            first = f.readline(300).decode()
            rest = f.read().decode()
    except (OSError, UnicodeDecodeError):
        return None
    m = _HEADER.match(first)
    return (int(m.group(1)), int(m.group(2)), rest) if m else None


#: The files of a results folder besides its configs.
LAYOUT = ("manifest.json", "meta.json", "summary.csv", "results.npz")


def check_new(out: Path, names=()) -> None:
    """Refuses an ``--out`` that a new sweep may not write
    (:func:`dmarl_jax.engine.owned.check_folder`: not new, not empty, not
    a folder the library wrote), that holds a sweep already, or where one
    of ``names`` (the configs to save) or of :data:`LAYOUT` is a file the
    library did not write: no file of the user's is ever overwritten.

    Raises:
      FolderError: naming what to do instead.
    """
    try:
        owned.check_folder(out, "--out")
        if out.is_dir() and (out / "manifest.json").exists():
            raise FolderError(
                f"--out {out} holds a sweep: continue it with --resume {out}, or choose a new or empty folder"
            )
        owned.check_file_names(out, [*names, *LAYOUT], "--out")
    except (paths.PathError, owned.NotOwnedError) as err:
        raise FolderError(str(err)) from None


def write_configs(out: Path, names: list[str], texts: list[str]) -> None:
    """Saves each experiment's config in ``out``, under its header, each
    recorded in the folder's ledger."""
    try:
        with owned.writing(out) as owner:
            owner.check([f"{name}.toml" for name in names], "--out")
            for i, (name, text) in enumerate(zip(names, texts)):
                owner.write_text(f"{name}.toml", config_file_text(i + 1, len(names), name, text))
    except owned.NotOwnedError as err:
        raise FolderError(str(err)) from None


def adopt_plots(out: Path) -> None:
    """The figures that a results folder's sealed meta.json lists
    (``plots``) recorded as the library's in ``out/plots``, where that
    folder has no ledger yet (a folder written before the library kept
    one). Files meta.json does not list stay the user's."""
    plots = out / "plots"
    if not plots.is_dir() or (plots / owned.LEDGER).exists():
        return
    try:
        meta = store.read_json(out / "meta.json") or {}
    except (store.CorruptResultsError, OSError):
        return
    listed = meta.get("plots")
    if not isinstance(listed, list):
        return
    names = [Path(p).name for p in listed if isinstance(p, str) and Path(p).parent == Path("plots")]
    if names:
        with owned.writing(plots) as owner:
            owner.adopt(names)


def lock(out: Path) -> owned.Owner:
    """This process's hold on ``out`` (its lock), until released; the
    figures of a folder written before the library kept a ledger are
    adopted (:func:`adopt_plots`).

    Raises:
      FolderError: another command of the library holds it.
    """
    try:
        held = owned.hold(out)
    except (owned.NotOwnedError, paths.PathError) as err:
        raise FolderError(str(err)) from None
    try:
        adopt_plots(out)
    except owned.NotOwnedError as err:
        held.release()
        raise FolderError(str(err)) from None
    except BaseException:
        held.release()
        raise
    return held


# -- the manifest of a folder to resume -----------------------------------------


def read_manifest(out: Path) -> dict:
    """The manifest of a folder to resume, checked.

    Raises:
      DamagedManifestError: it is there but damaged (``--resume`` rebuilds
        it from the saved configs).
      FolderError: there is none.
    """
    try:
        m = store.read_json(out / "manifest.json", ("version", "kind", "experiments"), MANIFEST_VERSION)
    except store.CorruptResultsError as err:
        raise DamagedManifestError(str(err)) from None
    if m is None:
        if out.is_dir() and _only_library_files(out):
            raise FolderError(
                f"--resume {out}: the sweep there was stopped before it planned anything; start "
                f"it again with --out {out}"
            )
        raise FolderError(
            f"--resume {out}: no manifest.json there, so it is not a dmarl_jax results folder "
            f"(a sweep writes one with --out DIR)"
        )
    need = ("plan_id", "code", "shard") if m["kind"] == "sweep" else ("merged_from",)
    exps = m["experiments"]
    if (
        m["kind"] not in ("sweep", "merge")
        or any(k not in m for k in need)
        or not isinstance(exps, list)
        or not all(
            isinstance(e, dict)
            and {"name", "config", "text"} <= set(e)
            and (m["kind"] == "merge" or {"hash", "groups"} <= set(e))
            for e in exps
        )
    ):
        raise DamagedManifestError(f"{out / 'manifest.json'} lacks entries the library writes")
    return m


def _only_library_files(out: Path) -> bool:
    """Every file of ``out`` is the library's: its lock, temporaries and
    ledger, and files the ledger records as they are."""
    try:
        owned.check_folder(out)
        owned.check_file_names(out, [f.name for f in out.iterdir()])
    except (owned.NotOwnedError, paths.PathError):
        return False
    return True


# -- reading finished folders ---------------------------------------------------


def load_experiments(folder) -> list[ExperimentResult]:
    """The experiments of a complete results folder (``python -m
    dmarl_jax.sweep --out DIR``): each experiment's config from
    ``<name>.toml``, its arrays from results.npz (a shard's settings only,
    for a folder of one shard: its ``meta["shard"]``), every file checked.

    Raises:
      store.ResultsError: the sweep has not finished, or a file is damaged.
    """
    folder = Path(folder)
    return experiments_of(folder, store.load(folder))


def experiments_of(folder: Path, loaded: dict) -> list[ExperimentResult]:
    """:func:`load_experiments` of a folder already read by ``store.load``."""
    meta = loaded["meta"]
    try:
        shard = parse_shard(meta.get("shard"))
    except FolderError:
        raise store.CorruptResultsError(
            f"{folder / 'meta.json'} records the shard {meta.get('shard')!r}; repair "
            f"the folder with {store.resume_hint(folder)}"
        ) from None
    out = []
    for exp in meta["experiments"]:
        name = exp["name"]
        path = folder / f"{name}.toml"
        try:
            data = path.read_bytes()
        except OSError:
            data = b""
        own = own_config(path)
        if own is None or files.sha256_hex(data) != exp.get("config_sha256"):
            raise store.CorruptResultsError(
                f"{path} is missing or not the config the sweep saved; repair the "
                f"folder with {store.resume_hint(folder)}"
            )
        try:
            cfg = C.validate(tomllib.loads(own[2]), str(path))
        except tomllib.TOMLDecodeError as err:
            raise store.CorruptResultsError(
                f"{path} is not valid TOML ({err}); repair the folder with {store.resume_hint(folder)}"
            ) from None
        prefix = f"{name}."
        arrays = {k[len(prefix) :]: v for k, v in loaded["arrays"].items() if k.startswith(prefix)}
        overrides = shard_of(grids.expand(cfg), shard)
        if len(overrides) != len(exp.get("settings", ())):
            raise store.CorruptResultsError(
                f"{folder / 'meta.json'} records {len(exp.get('settings', ()))} "
                f"settings of {name}; its config has {len(overrides)}; repair the "
                f"folder with {store.resume_hint(folder)}"
            )
        out.append(
            ExperimentResult(
                cfg=cfg,
                overrides=overrides,
                arrays=arrays,
                compile_s=float(exp.get("compile_s", 0.0)),
                run_s=float(exp.get("run_s", 0.0)),
                run_steps=int(exp.get("run_steps", 0)),
            )
        )
    return out
