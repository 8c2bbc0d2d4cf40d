"""A results folder's life: a sweep prepared (configs read, plan made, the
folder checked) before anything is written, then run into its folder
(lock, configs, manifest, meta.json, chunks, the final files), resumed or
repaired. The folder of a sweep merged from its shards is written by
:func:`dmarl_jax.engine.shards.merge_into`.

The command line (:mod:`dmarl_jax.sweep`) parses flags into
:class:`Options`, calls :func:`prepare_all` and :func:`run` (or
``shards.merge_into``), and prints. Every failure before work is a
:class:`SessionError` from :func:`prepare_all` (``config.ConfigError``,
``plan.PlanError`` or ``folder.FolderError`` from :func:`prepare`); an
interrupted session re-raises ``KeyboardInterrupt`` after recording it in
meta.json.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import os
import time
from collections.abc import Callable
from pathlib import Path

import jax

from dmarl_jax import config as C
from dmarl_jax.engine import execute, files, final, folder, plan as plan_mod, resume, sharding, store
from dmarl_jax.engine.chunks import FolderStore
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
#: Virtual CPU devices on a CPU-only machine when --devices is not given:
#: one per core, at most 8. XLA runs a CPU device's program mostly on one
#: thread, so one device leaves the other cores idle; on the 2-core machine
#: two devices ran sweeps 1.6 to 1.9 times faster (docs/sweeps.md, Devices).
MAX_AUTO_CPU_DEVICES = 8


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
    distributed: bool = False
    coordinator: str | None = None
    num_processes: int | None = None
    process_id: int | None = None
    timeout: int = sharding.DEFAULT_TIMEOUT_S


class SessionError(ValueError):
    """A sweep refused before any work, by this process or another (one line)."""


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
      writer: this process writes the folder (process 0); the others only
        take part in the sharded calls (:func:`take_part`).
    """

    out: Path
    loaded: list
    plan: plan_mod.Plan
    manifest: dict | None = None
    rebuilt: bool = False
    writer: bool = True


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


def config_names(loaded: list) -> list[str]:
    """The file names the configs of ``loaded`` are saved under."""
    return [f"{c['experiment']['name']}.toml" for c, _ in loaded]


def prepare(
    opts: Options, n_devices_here: int, platform: str, writer: bool = True, log: Callable = lambda *a: None
) -> Prepared | MergeRepair:
    """Reads and checks everything a sweep needs, writing nothing (except
    restoring a resumed folder's saved configs from its manifest); only the
    process that writes (``writer``) checks that a new ``--out`` is free.

    Raises:
      config.ConfigError, plan.PlanError, folder.FolderError.
    """
    if opts.devices is not None and opts.devices > n_devices_here:
        raise FolderError(
            f"--devices {opts.devices}: only {n_devices_here} device(s) here ({platform}); "
            f"allowed: 1 to {n_devices_here}"
        )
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
            paths, recorded = resume.rebuild_sources(out)
            rebuilt = True
        if manifest is not None and manifest["kind"] == "merge":
            if opts.configs or opts.sets or opts.shard:
                raise FolderError(
                    f"--resume {out}: a merged folder is repaired from its shards; give no --config, --set or --shard"
                )
            return MergeRepair(out=out, shards=manifest["merged_from"])
        if manifest is not None:
            shard = resume.stored_shard(manifest, shard, out)
            if not opts.configs:
                paths = (
                    resume.resume_config_paths(out, manifest, log)
                    if writer
                    else [str(out / e["config"]) for e in manifest["experiments"]]
                )
        else:
            shard = resume.stored_shard({"shard": recorded.get("shard")}, shard, out)
    else:
        out = Path(opts.out) if opts.out else folder.default_out()
    paths = list(opts.configs) or paths or [str(C.shipped_path(n)) for n in DEFAULT_CONFIGS]
    loaded = load_configs(paths, opts.sets, log)
    if not opts.resume and writer:
        folder.check_new(out, config_names(loaded))
    chunk_runs_of = resume.stored_chunk_runs(manifest) if manifest else recorded.get("chunk_runs")
    p = plan_mod.plan(
        [c for c, _ in loaded],
        plan_mod.PlanOptions(
            n_devices=opts.devices,
            chunk_runs=opts.chunk_runs,
            memory_gb=opts.memory_gb,
            max_hours=opts.max_hours,
            force=opts.force or bool(opts.resume),
            chunk_runs_of=chunk_runs_of,
            shard=shard,
            progress=log,
        ),
    )
    texts = [text for _, text in loaded]
    if rebuilt:
        if recorded.get("plan_id") not in (None, p.id):
            log(
                f"{out}: the rebuilt plan differs from the one meta.json recorded; chunks of the old plan are "
                f"computed again"
            )
        manifest = folder.manifest(p, texts, code=recorded.get("code"))
    if manifest is not None:
        resume.check_resume(out, p, manifest, texts, force=opts.force)
    return Prepared(out=out, loaded=loaded, plan=p, manifest=manifest, rebuilt=rebuilt, writer=writer)


def prepare_all(opts: Options, log: Callable = lambda *a: None) -> Prepared | MergeRepair:
    """Starts this process's devices (and, with ``opts.distributed``, joins
    the run's other processes), then :func:`prepare` on every process:
    process 0 is the only one that writes the results folder; every process
    checks the configs and the plan, and none starts while another has
    refused the run.

    Raises:
      SessionError: this process or another refused, with its message.
    """
    # Before anything starts JAX's backends: virtual CPU devices, one per
    # core (a no-op on accelerators and when XLA_FLAGS already chose); never
    # more than the cores, so that --devices beyond them is refused below.
    cores = os.cpu_count() or 1
    sharding.configure_cpu_devices(min(opts.devices or MAX_AUTO_CPU_DEVICES, cores))
    if opts.distributed:
        try:
            settings = sharding.distributed_settings(opts.coordinator, opts.num_processes, opts.process_id)
            sharding.initialize_distributed(settings, opts.timeout)
        except sharding.DistributedError as err:
            raise SessionError(str(err)) from None
    error = None
    devices = jax.devices()
    try:
        prep = prepare(opts, len(devices), devices[0].platform, jax.process_index() == 0, log)
    except (C.ConfigError, plan_mod.PlanError, FolderError, store.ResultsError) as err:
        error = str(err)
    except OSError as err:
        error = f"{err.filename or opts.resume or opts.out}: {err.strerror or err}"
    if not sharding.agree(error is None):
        raise SessionError(error or "another process refused the run (its message says why)")
    return prep


def _dump(meta: dict) -> str:
    return files.json_text(meta)


def _old_meta(out: Path, log: Callable) -> dict:
    try:
        return store.read_json(out / "meta.json") or {}
    except store.CorruptResultsError as err:
        log(f"{err}; writing it again")
        return {}


def environment_of(p: plan_mod.Plan) -> dict:
    """meta.json's ``environment``: versions, the devices ``p`` runs on,
    the processes and XLA_FLAGS."""
    env = store.environment_info()
    env["devices_used"] = [str(d) for d in jax.devices()[: p.n_devices]]
    env["process_count"] = jax.process_count()
    env["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return env


def run(
    prep: Prepared,
    command: list,
    report: final.Report,
    progress: Callable | None = None,
    log: Callable = lambda *a: None,
    stop: Callable[[], bool] = lambda: False,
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
    environment = environment_of(p)
    t0 = time.perf_counter()
    chunks = FolderStore(out)
    lock = folder.lock(out)
    meta: dict = {}
    try:
        if manifest is None and (out / "manifest.json").exists():  # another sweep got there first
            raise FolderError(f"--out {out}: another sweep started in this folder; continue it with --resume {out}")
        if manifest is None:  # again under the lock: a file may have appeared since prepare
            folder.check_new(out, config_names(prep.loaded))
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
            log(
                f"[{e.name}] {e.cfg['robot']['name']}: {len(e.configs)} setting(s) x "
                f"{e.cfg['experiment']['restarts']} restarts x {e.cfg['experiment']['episodes']} episodes, "
                f"{sum(g.n_chunks for g in e.groups)} chunk(s) in {len(e.groups)} compiled group(s)"
            )
        # One call on every path: on several hosts each process makes the same sharded calls.
        all_results, info = execute.execute(p, chunks, progress=progress, log=log, stop=stop)
        for name, reason in chunks.rejected:
            log(f"chunk {name}: {reason}; computed again")
        if complete and not info["chunks_run"]:
            return all_results, True
        if complete:  # a chunk did not verify: the final files are written again from the chunks
            meta = _start(prep, old_meta, command, environment)
        for res in all_results:
            log(
                f"[{res.cfg['experiment']['name']}] compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, "
                f"{res.run_steps / max(res.run_s, 1e-9):.3g} run-steps/s"
            )
        sessions = meta["sessions"]
        sessions[-1].update(state="finished", wall_s=time.perf_counter() - t0, **info)
        meta.update(
            wall_s=sum(s.get("wall_s", 0.0) for s in sessions),
            compile_s=sum(s.get("compile_s", 0.0) for s in sessions),
            run_s=sum(r.run_s for r in all_results),
            resumed=len(sessions) - 1,
        )
        if stop():
            raise KeyboardInterrupt
        final.write_final(out, all_results, meta, report, log)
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


def take_part(prep: Prepared) -> None:
    """Another process's part of a sweep (not process 0): the same sharded
    calls as process 0's :func:`run`, writing nothing."""
    execute.execute(prep.plan, FolderStore(prep.out), writer=False)


def write_failure(err: OSError, out: Path) -> str:
    """The message of a file that :func:`run` could not write in ``out``,
    and how to finish the sweep."""
    saved = (out / "manifest.json").exists()
    then = (
        f"the chunks already saved are whole: once that is mended, finish with python -m dmarl_jax.sweep --resume {out}"
        if saved
        else "nothing was saved"
    )
    return f"cannot write {err.filename or out}: {err.strerror or err}; {then}"


def interrupted(out: Path | None) -> str:
    """What an interrupted sweep left in ``out`` (None: no folder known yet)."""
    if out is not None and (out / "manifest.json").exists():
        return f"the finished chunks are saved; continue with: python -m dmarl_jax.sweep --resume {out}"
    return "nothing was written"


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
    meta = {
        "version": store.META_VERSION,
        "complete": False,
        "command": command,
        "started": old_meta.get("started", started),
        "plan_id": p.id,
        "chunks": p.n_chunks,
        "code": m["code"],
        "chunk_runs": {f"{g.experiment}-{g.index}": g.chunk_runs for g in p.groups},
        "shard": folder.shard_text(p.experiments[0].shard),
        "estimate": p.estimate,
        "environment": environment,
        "sessions": sessions,
    }
    files.atomic_write_text(out / "meta.json", _dump(meta))
    return meta
