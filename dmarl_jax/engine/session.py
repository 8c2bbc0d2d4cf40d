"""A results folder's life: a sweep prepared (configs read, plan made, the
folder checked) before anything is written, then run into its folder
(lock, configs, manifest, meta.json, chunks, the final files), resumed,
repaired, or merged from the folders of its shards.

The command line (:mod:`dmarl_jax.sweep`) parses flags into
:class:`Options`, calls :func:`prepare` and :func:`run` (or :func:`merge`),
and prints. Every failure before work is a :class:`SessionError`,
``config.ConfigError`` or ``plan.PlanError``; an interrupted session
re-raises ``KeyboardInterrupt`` after recording it in meta.json.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import os
import time
from pathlib import Path
from typing import Callable

from dmarl_jax import config as C
from dmarl_jax.engine import execute, files, folder, plan as plan_mod, store
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.folder import FolderError

#: The main job: the paper's two robots on their five protocols.
DEFAULT_CONFIGS = (
    "paper_planar.toml",
    "paper_scara.toml",
    "authors_scara.toml",
    "best_planar.toml",
    "best_scara.toml",
)


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped with the package (configs/ in the repo)."""
    return C.shipped_path(name)


@dataclasses.dataclass(frozen=True)
class Options:
    """What a sweep's command line asks for (see ``python -m dmarl_jax.sweep
    --help``)."""

    configs: tuple = ()
    sets: tuple = ()
    out: str | None = None
    resume: str | None = None
    devices: int | None = None
    chunk_runs: int | None = None
    memory_gb: float | None = None
    max_hours: float | None = None
    force: bool = False
    shard: str | None = None


@dataclasses.dataclass
class Prepared:
    """A sweep ready to run: nothing of it is written yet.

    Attributes:
      out: its folder.
      loaded: (validated config, TOML text) of each experiment.
      plan: the chunk plan.
      manifest: the manifest of a resumed sweep (None for a new one).
      rebuilt: the manifest was damaged and ``manifest`` is rebuilt from
        the saved configs; it is written again.
    """

    out: Path
    loaded: list
    plan: plan_mod.Plan
    manifest: dict | None = None
    rebuilt: bool = False


@dataclasses.dataclass
class MergeRepair:
    """A merged folder to write again (``--resume`` of it): its shards."""

    out: Path
    shards: list


def load_configs(paths, sets, log: Callable = lambda *a: None) -> list[tuple[dict, str]]:
    """(validated config, TOML text to save) for each config file; ``log``
    hears the progress of checking a large sweep."""
    overrides = C.parse_sets(list(sets))
    out = []
    for path in paths:
        cfg = C.apply_sets(C.load(path, progress=log), overrides, progress=log)
        out.append((cfg, C.dumps(cfg)))
    names = [c["experiment"]["name"] for c, _ in out]
    if len(set(names)) != len(names):
        raise C.ConfigError(f"experiment.name must differ between configs, got {names}")
    return out


def prepare(opts: Options, n_devices_here: int, platform: str, writer: bool = True,
            log: Callable = lambda *a: None) -> Prepared | MergeRepair:
    """Reads and checks everything a sweep needs, writing nothing (except
    restoring a resumed folder's saved configs from its manifest); only the
    process that writes (``writer``) checks that a new ``--out`` is free.

    Raises:
      config.ConfigError, plan.PlanError, folder.FolderError.
    """
    if opts.devices is not None and opts.devices > n_devices_here:
        raise FolderError(f"--devices {opts.devices}: only {n_devices_here} device(s) here ({platform}); "
                          f"allowed: 1 to {n_devices_here}")
    shard = folder.parse_shard(opts.shard)
    manifest: dict | None = None
    paths: list | None = None
    recorded: dict = {}
    rebuilt = False
    if opts.resume:
        out = Path(opts.resume)
        try:
            manifest = folder.read_manifest(out)
        except folder.DamagedManifestError as err:
            log(f"{err}; rebuilding it from the configs saved in {out}")
            paths, recorded = folder.rebuild_sources(out)
            rebuilt = True
        if manifest is not None and manifest["kind"] == "merge":
            if opts.configs or opts.sets or opts.shard:
                raise FolderError(f"--resume {out}: a merged folder is repaired from its shards; give no "
                                  f"--config, --set or --shard")
            return MergeRepair(out=out, shards=manifest["merged_from"])
        if manifest is not None:
            shard = folder.stored_shard(manifest, shard, out)
            if not opts.configs:
                paths = (folder.resume_config_paths(out, manifest, log) if writer
                         else [str(out / e["config"]) for e in manifest["experiments"]])
        else:
            shard = folder.stored_shard({"shard": recorded.get("shard")}, shard, out)
    else:
        out = Path(opts.out) if opts.out else folder.default_out()
    paths = list(opts.configs) or paths or [str(builtin_config_path(n)) for n in DEFAULT_CONFIGS]
    loaded = load_configs(paths, opts.sets, log)
    if not opts.resume and writer:
        folder.check_new(out)
    chunk_runs_of = folder.stored_chunk_runs(manifest) if manifest else recorded.get("chunk_runs")
    p = plan_mod.plan([c for c, _ in loaded], n_devices=opts.devices, chunk_runs=opts.chunk_runs,
                      memory_gb=opts.memory_gb, max_hours=opts.max_hours, force=opts.force or bool(opts.resume),
                      chunk_runs_of=chunk_runs_of, shard=shard, progress=log)
    texts = [text for _, text in loaded]
    if rebuilt:
        if recorded.get("plan_id") not in (None, p.id):
            log(f"{out}: the rebuilt plan differs from the one meta.json recorded; chunks of the old plan are "
                f"computed again")
        manifest = folder.manifest(p, texts, code=recorded.get("code"))
    if manifest is not None:
        folder.check_resume(out, p, manifest, texts, force=opts.force)
    return Prepared(out=out, loaded=loaded, plan=p, manifest=manifest, rebuilt=rebuilt)


def _dump(meta: dict) -> str:
    return files.json_text(meta)


def experiments_meta(all_results: list[ExperimentResult], out: Path) -> list[dict]:
    """meta.json's ``experiments``: each one's name, robot, settings,
    restarts, the sha256 of its saved config, and times."""
    rows = []
    for r in all_results:
        name = r.cfg["experiment"]["name"]
        rows.append({"name": name, "robot": r.cfg["robot"]["name"], "settings": r.overrides,
                     "restarts": r.cfg["experiment"]["restarts"], "episodes": r.cfg["experiment"]["episodes"],
                     "config_sha256": files.sha256_hex((out / f"{name}.toml").read_bytes()),
                     "compile_s": r.compile_s, "run_s": r.run_s, "run_steps": r.run_steps})
    return rows


@dataclasses.dataclass(frozen=True)
class Report:
    """What the final files say, from the layer above (:mod:`dmarl_jax.report`).

    Attributes:
      rows: an experiment's summary.csv rows (``report.tables.summary_rows``).
      figures: ``figures(plots_folder, experiment) -> paths written``; None
        for no figures.
    """

    rows: Callable[[ExperimentResult], list[dict]]
    figures: Callable[[Path, ExperimentResult], list[Path]] | None = None


def write_final(out: Path, all_results: list[ExperimentResult], meta: dict, report: Report,
                log: Callable) -> dict:
    """Writes summary.csv, results.npz and the plots, then meta.json with
    ``"complete": true`` and the files' record last (a reader that sees it
    may trust every other file, and checks each against the record)."""
    rows: list[dict] = []
    arrays: dict = {}
    plots: list[str] = []
    plot_errors: list[str] = []
    for res in all_results:
        name = res.cfg["experiment"]["name"]
        rows.extend(report.rows(res))
        for k, v in res.arrays.items():
            arrays[f"{name}.{k}"] = v
        if report.figures is None:
            continue
        try:
            plots.extend(str(p.relative_to(out)) for p in report.figures(out / "plots", res))
        except Exception as err:  # noqa: BLE001 - a failed figure must not lose the numbers
            plot_errors.append(f"{name}: {type(err).__name__}: {err}")
            log(f"[{name}] warning: plots failed: {err}")
    text = files.csv_text(rows)
    record, npz = store.final_record(text, arrays)
    files.atomic_write_text(out / "summary.csv", text)
    files.atomic_write_bytes(out / "results.npz", npz)
    meta = dict(meta, version=store.META_VERSION, complete=True, plots=plots, plot_errors=plot_errors,
                files=record, experiments=experiments_meta(all_results, out),
                finished=dt.datetime.now().isoformat(timespec="seconds"))
    files.atomic_write_text(out / "meta.json", _dump(meta))
    return meta


def _old_meta(out: Path, log: Callable) -> dict:
    try:
        return store.read_json(out / "meta.json") or {}
    except store.CorruptResultsError as err:
        log(f"{err}; writing it again")
        return {}


def run(prep: Prepared, command: list, environment: dict, report: Report, progress: Callable | None = None,
        log: Callable = lambda *a: None, stop: Callable[[], bool] = lambda: False
        ) -> tuple[list[ExperimentResult], bool]:
    """Process 0's part of a sweep: the folder's files around the chunks it
    computes (with the other processes, if any).

    ``stop`` is asked before each chunk and before the final files: True
    interrupts.

    Returns:
      (the experiments, whether the folder was complete already).
    Raises:
      FolderError: another sweep writes or started in the folder.
      OSError: a file could not be written (the chunks saved are whole).
      KeyboardInterrupt: after recording the interruption in meta.json.
    """
    out, p, manifest = prep.out, prep.plan, prep.manifest
    t0 = time.perf_counter()
    chunks = store.FolderStore(out)
    lock = _lock(out)
    meta: dict = {}
    try:
        if manifest is None and (out / "manifest.json").exists():  # another sweep got there first
            raise FolderError(f"--out {out}: another sweep started in this folder; continue it with "
                              f"--resume {out}")
        files.clean_temporaries(out)
        chunks.compact()  # whole lines only, before this session appends
        old_meta = _old_meta(out, log) if manifest is not None else {}
        complete = manifest is not None and old_meta.get("complete") is True and not prep.rebuilt
        if complete:
            try:
                folder.load_experiments(out)
            except store.ResultsError as err:  # a damaged final file: rewrite them all
                log(f"rewriting the final files: {err}")
                complete = False
        if not complete:
            meta = _start(prep, old_meta, command, environment)
        for e in p.experiments:
            log(f"[{e.name}] {e.cfg['robot']['name']}: {len(e.configs)} setting(s) x "
                f"{e.cfg['experiment']['restarts']} restarts x {e.cfg['experiment']['episodes']} episodes, "
                f"{sum(g.n_chunks for g in e.groups)} chunk(s) in {len(e.groups)} compiled group(s)")
        # One call on every path: on several hosts each process makes the same sharded calls.
        all_results, info = execute.execute(p, chunks, progress=progress, log=log, stop=stop)
        for name, reason in chunks.rejected:
            log(f"chunk {name}: {reason}; computed again")
        if complete and not info["chunks_run"]:
            return all_results, True
        if complete:  # a chunk did not verify: the final files are written again from the chunks
            meta = _start(prep, old_meta, command, environment)
        for res in all_results:
            log(f"[{res.cfg['experiment']['name']}] compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, "
                f"{res.run_steps / max(res.run_s, 1e-9):.3g} run-steps/s")
        sessions = meta["sessions"]
        sessions[-1].update(state="finished", wall_s=time.perf_counter() - t0, **info)
        meta.update(
            wall_s=sum(s.get("wall_s", 0.0) for s in sessions),
            compile_s=sum(s.get("compile_s", 0.0) for s in sessions),
            run_s=sum(r.run_s for r in all_results),
            resumed=len(sessions) - 1)
        if stop():
            raise KeyboardInterrupt
        write_final(out, all_results, meta, report, log)
    except KeyboardInterrupt:
        if meta.get("sessions"):
            meta["sessions"][-1].update(state="interrupted", wall_s=time.perf_counter() - t0)
            try:
                files.atomic_write_text(out / "meta.json", _dump(meta))
            except OSError:
                pass
        raise
    finally:
        lock.release()
    return all_results, False


def _start(prep: Prepared, old_meta: dict, command: list, environment: dict) -> dict:
    """A session's first writes: for a new sweep the configs and the
    manifest (from then on the folder can be resumed), then meta.json
    saying "incomplete" (until a meta.json says "complete": true, no reader
    takes the folder as final). Returns that meta.json."""
    out, p, manifest = prep.out, prep.plan, prep.manifest
    started = dt.datetime.now().isoformat(timespec="seconds")
    texts = [text for _, text in prep.loaded]
    if manifest is None:
        folder.write_configs(out, [c["experiment"]["name"] for c, _ in prep.loaded], texts)
    m = manifest if manifest is not None else folder.manifest(p, texts)
    if manifest is None or prep.rebuilt:
        files.atomic_write_text(out / "manifest.json", _dump(m))
    # Recorded now, so that a session that is killed still shows up.
    sessions = [*old_meta.get("sessions", []), {"started": started, "state": "running", "command": command}]
    meta = {"version": store.META_VERSION, "complete": False, "command": command,
            "started": old_meta.get("started", started), "plan_id": p.id, "chunks": p.n_chunks,
            "code": m["code"], "chunk_runs": {f"{g.experiment}-{g.index}": g.chunk_runs for g in p.groups},
            "shard": folder.shard_text(p.experiments[0].shard), "estimate": p.estimate,
            "environment": environment, "sessions": sessions}
    files.atomic_write_text(out / "meta.json", _dump(meta))
    return meta


def _lock(out: Path) -> files.FolderLock:
    lock = files.FolderLock(out)
    try:
        lock.acquire()
    except RuntimeError as err:
        raise FolderError(str(err)) from None
    return lock


def merge(out: Path, shards: list, command: list, report: Report, repair: bool = False,
          log: Callable = lambda *a: None) -> tuple[list[ExperimentResult], list[str]]:
    """One complete results folder ``out`` from the complete folders of
    every shard of a sweep (no computing); ``repair``: ``out`` is a merged
    folder being written again (``--resume``).

    Returns:
      (the merged experiments, the shards as ``K/N``).
    Raises:
      FolderError: the shards do not make one sweep, or ``out`` is taken.
      OSError: a file could not be written.
    """
    merged, shard_names = folder.merge(shards)
    if not repair:
        folder.check_new(out)
    lock = _lock(out)
    try:
        names = [r.cfg["experiment"]["name"] for r in merged]
        files.atomic_write_text(out / "manifest.json", _dump(folder.merge_manifest(shards, merged)))
        folder.write_configs(out, names, [C.dumps(r.cfg) for r in merged])
        meta = {"version": store.META_VERSION, "complete": False, "command": command,
                "merged_from": [os.path.abspath(f) for f in shards], "shards": shard_names,
                "compile_s": sum(r.compile_s for r in merged), "run_s": sum(r.run_s for r in merged)}
        files.atomic_write_text(out / "meta.json", _dump(meta))
        files.clean_temporaries(out)
        write_final(out, merged, meta, report, log)
    finally:
        lock.release()
    return merged, shard_names
