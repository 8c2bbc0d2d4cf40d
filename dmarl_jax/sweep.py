"""The main job and the sweep engine's command line:
``python -m dmarl_jax.sweep [--config FILE ...] [--set k=v ...] [--out DIR]
[--resume DIR] [--quiet]``.

With no ``--config`` it runs the built-in default: the paper's two robots
on their five protocols (:data:`DEFAULT_CONFIGS`, shipped in the package:
the paper's, the authors'-code SCARA and the searched best ones), 1,000
restarts x 100 episodes each, and prints episodes to convergence beside the
paper's figures. With configs that have a [sweep] section it runs every
setting x restart in memory-sized chunks, sharded over all devices, saves
each chunk as it finishes (so an interrupted sweep continues with
``--resume DIR``), and ends with a results folder and a ranked table.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import sys
import time
from importlib import resources
from pathlib import Path

from dmarl_jax import config as C
from dmarl_jax.engine import execute, folder, plan as plan_mod, sharding, store
from dmarl_jax.report import tables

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


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped with the package (configs/ in the repo)."""
    return Path(str(resources.files("dmarl_jax") / "configs" / name))


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, no usage dump
        print(f"error: {message} (see python -m dmarl_jax.sweep --help)", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def _positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def parse_args(argv):
    p = _Parser(
        prog="python -m dmarl_jax.sweep",
        description="Train MA-SARSA agents for every setting x restart of the given configs "
                    "and report episodes to convergence.")
    p.add_argument("--config", action="append", metavar="FILE",
                   help="a TOML config (repeatable, one experiment each); default: the paper's two robots")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value in every config, e.g. --set agent.alpha=0.5, "
                        "--set sweep.chunk_runs=64 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="results folder, new or empty (default: runs/sweep-<time>)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue an interrupted sweep in DIR: compute only its missing chunks")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr; print only the final table")
    p.add_argument("--devices", type=_positive_int, metavar="N",
                   help="devices to shard the batch over (default: all; on a CPU one virtual device "
                        f"per core, at most {MAX_AUTO_CPU_DEVICES})")
    p.add_argument("--chunk-runs", type=_positive_int, metavar="N",
                   help="runs per compiled call (default: sweep.chunk_runs, else from the memory budget)")
    p.add_argument("--memory-gb", type=_positive_float, metavar="GB",
                   help="device memory a chunk may use, per device (default: sweep.memory_gb, else a "
                        "safe fraction of the device)")
    p.add_argument("--max-hours", type=_positive_float, metavar="H",
                   help="refuse a sweep whose worst case would take longer (default: sweep.max_hours, else 24)")
    p.add_argument("--force", action="store_true", help="run a sweep even if it exceeds the memory or time limits")
    p.add_argument("--shard", metavar="K/N",
                   help="run only shard K of N of every config's settings (every N-th from the K-th), "
                        "into its own folder; --merge puts the shards together")
    p.add_argument("--merge", nargs="+", metavar="DIR",
                   help="write --out from the complete folders of every shard of one sweep (no computing)")
    p.add_argument("--distributed", action="store_true",
                   help="several processes (hosts): start the same command in each; see docs/sweeps.md")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="--distributed: process 0's address (default: $JAX_COORDINATOR_ADDRESS)")
    p.add_argument("--num-processes", type=_positive_int, metavar="N",
                   help="--distributed: the number of processes (default: $JAX_NUM_PROCESSES)")
    p.add_argument("--process-id", type=int, metavar="I",
                   help="--distributed: this process's id, 0 to N - 1 (default: $JAX_PROCESS_ID)")
    p.add_argument("--timeout", type=_positive_int, metavar="S", default=sharding.DEFAULT_TIMEOUT_S,
                   help="--distributed: seconds after which a silent process counts as dead and the run "
                        f"stops (default {sharding.DEFAULT_TIMEOUT_S})")
    args = p.parse_args(argv)
    given = [f for f in ("coordinator", "num_processes", "process_id") if getattr(args, f) is not None]
    if given and not args.distributed:
        p.error(f"--{given[0].replace('_', '-')} applies to --distributed runs only")
    if args.resume and args.out:
        p.error("--resume DIR continues a sweep in DIR; --out cannot be given with it")
    if args.merge:
        bad = [f for f, v in (("--config", args.config), ("--set", args.set), ("--resume", args.resume),
                              ("--shard", args.shard), ("--distributed", args.distributed)) if v]
        if bad or not args.out:
            p.error(f"--merge DIR ... takes --out DIR{f' and no {bad[0]}' if bad else ''}")
    if args.chunk_runs == 1:
        p.error("--chunk-runs must be >= 2")
    return args


def load_configs(args, paths=None) -> list[tuple[dict, str]]:
    """(validated config, TOML text to save) for each requested config."""
    paths = paths or args.config or [str(builtin_config_path(n)) for n in DEFAULT_CONFIGS]
    overrides = C.parse_sets(args.set)
    out = []
    for path in paths:
        cfg = C.apply_sets(C.load(path), overrides)
        out.append((cfg, C.dumps(cfg)))
    names = [c["experiment"]["name"] for c, _ in out]
    if len(set(names)) != len(names):
        raise C.ConfigError(f"experiment.name must differ between configs, got {names}")
    return out


def _experiments_meta(all_results) -> list[dict]:
    """meta.json's ``experiments``: each one's name, robot, settings and times."""
    return [{"name": r.cfg["experiment"]["name"], "robot": r.cfg["robot"]["name"], "settings": r.overrides,
             "compile_s": r.compile_s, "run_s": r.run_s, "run_steps": r.run_steps} for r in all_results]


def write_final(out: Path, all_results, meta: dict, log) -> dict:
    """Writes summary.csv, results.npz and the plots, then meta.json with
    ``"complete": true`` last (a reader that sees it may trust every other
    file)."""
    rows, arrays = [], {}
    plots, plot_errors = [], []
    for res in all_results:
        name = res.cfg["experiment"]["name"]
        rows.extend(tables.summary_rows(res))
        for k, v in res.arrays.items():
            arrays[f"{name}.{k}"] = v
        try:
            from dmarl_jax.report import figures  # noqa: PLC0415 (matplotlib only when drawing)

            plots.extend(str(p.relative_to(out)) for p in figures.write_experiment_figures(out / "plots", res))
        except Exception as err:  # noqa: BLE001 - a failed figure must not lose the numbers
            plot_errors.append(f"{name}: {type(err).__name__}: {err}")
            log(f"[{name}] warning: plots failed: {err}")
    store.atomic_write_text(out / "summary.csv", store.csv_text(rows))
    store.atomic_save_npz(out / "results.npz", arrays)
    meta = dict(meta, complete=True, plots=plots, plot_errors=plot_errors,
                finished=dt.datetime.now().isoformat(timespec="seconds"))
    store.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))
    return meta


def _progress(quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm  # noqa: PLC0415

    return lambda total: tqdm(total=total, unit="chunk", desc="sweep", file=sys.stderr, dynamic_ncols=True,
                              smoothing=0.1)


def prepare(args, writer: bool = True):
    """Reads and checks everything a sweep needs, writing nothing; only the
    process that writes (``writer``) checks that a new ``--out`` is free.

    Returns:
      (out folder, loaded configs, plan, manifest of a resumed sweep or None).
    Raises:
      config.ConfigError, plan.PlanError, folder.FolderError.
    """
    manifest, paths = None, None
    shard = folder.parse_shard(args.shard)
    if args.resume:
        out = Path(args.resume)
        manifest = folder.read_manifest(out)
        shard = folder.stored_shard(manifest, shard, out)
        if not args.config:
            paths = folder.config_paths(out, manifest)
    else:
        out = Path(args.out) if args.out else folder.default_out()
    loaded = load_configs(args, paths)
    if manifest is None and writer:
        folder.check_new(out, [c["experiment"]["name"] for c, _ in loaded])
    n_dev = args.devices
    if n_dev is not None and n_dev > len(_devices()):
        raise folder.FolderError(f"--devices {n_dev}: only {len(_devices())} device(s) here "
                                 f"({_devices()[0].platform}); allowed: 1 to {len(_devices())}")
    p = plan_mod.plan([c for c, _ in loaded], n_devices=n_dev, chunk_runs=args.chunk_runs,
                      memory_gb=args.memory_gb, max_hours=args.max_hours,
                      force=args.force or manifest is not None,
                      chunk_runs_of=folder.stored_chunk_runs(manifest) if manifest else None, shard=shard)
    if manifest is not None:
        folder.check_resume(out, p, manifest, [text for _, text in loaded], force=args.force)
    return out, loaded, p, manifest


def _devices():
    import jax  # noqa: PLC0415

    return jax.devices()


def _environment(p: plan_mod.Plan) -> dict:
    import jax  # noqa: PLC0415

    env = store.environment_info()
    env["devices_used"] = [str(d) for d in jax.devices()[:p.n_devices]]
    env["process_count"] = jax.process_count()
    env["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return env


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    if args.merge:
        return merge_folders(args, argv, log)
    # Before anything starts JAX's backends: virtual CPU devices, one per
    # core (a no-op on accelerators and when XLA_FLAGS already chose).
    sharding.configure_cpu_devices(args.devices or min(os.cpu_count() or 1, MAX_AUTO_CPU_DEVICES))
    if args.distributed:
        try:
            settings = sharding.distributed_settings(args.coordinator, args.num_processes, args.process_id)
            sharding.initialize_distributed(settings, args.timeout)
        except sharding.DistributedError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    import jax  # noqa: PLC0415

    # Process 0 is the only one that writes the results folder; every
    # process checks the configs and the plan, and none starts while another
    # has refused the run.
    writer = jax.process_index() == 0
    error = None
    try:
        out, loaded, p, manifest = prepare(args, writer)
    except (C.ConfigError, plan_mod.PlanError, folder.FolderError, store.ResultsError) as err:
        error = str(err)
    if not sharding.agree(error is None):
        print(f"error: {error or 'another process refused the run (its message says why)'}", file=sys.stderr)
        return 2
    if not writer:
        execute.execute(p, store.FolderStore(out), writer=False)
        return 0
    try:
        return run_folder(args, argv, out, loaded, p, manifest, log)
    except OSError as err:
        where = err.filename or out
        print(f"error: cannot write {where}: {err.strerror or err}; the chunks already saved are whole: once "
              f"that is mended, finish with python -m dmarl_jax.sweep --resume {out}", file=sys.stderr)
        return 2


def merge_folders(args, argv, log) -> int:
    """``--merge DIR ... --out DIR``: one complete results folder from the
    folders of every shard of a sweep."""
    out = Path(args.out)
    try:
        merged, shards = folder.merge(args.merge)
        folder.check_new(out, [r.cfg["experiment"]["name"] for r in merged])
    except (folder.FolderError, C.ConfigError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    lock = store.FolderLock(out)
    try:
        lock.acquire()
        for res in merged:
            store.atomic_write_text(out / f"{res.cfg['experiment']['name']}.toml", C.dumps(res.cfg))
        meta = {"complete": False, "command": ["python", "-m", "dmarl_jax.sweep", *argv],
                "merged_from": [str(f) for f in args.merge], "shards": shards,
                "compile_s": sum(r.compile_s for r in merged), "run_s": sum(r.run_s for r in merged),
                "experiments": _experiments_meta(merged)}
        write_final(out, merged, meta, log)
    except OSError as err:
        print(f"error: cannot write {err.filename or out}: {err.strerror or err}", file=sys.stderr)
        return 2
    finally:
        lock.release()
    tables.print_table(merged)
    print(f"merged {len(shards)} shards into {out}")
    return 0


def run_folder(args, argv, out: Path, loaded, p, manifest, log) -> int:
    """Process 0's part of a sweep: the folder's files around the chunks it
    computes (with the other processes, if any)."""
    started = dt.datetime.now().isoformat(timespec="seconds")
    t0 = time.perf_counter()
    chunks = store.FolderStore(out)
    lock = store.FolderLock(out)
    try:
        lock.acquire()
    except RuntimeError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if manifest is None and (out / "manifest.json").exists():  # another sweep got there first
        lock.release()
        print(f"error: --out {out}: another sweep started in this folder; continue it with "
              f"--resume {out}", file=sys.stderr)
        return 2
    meta: dict = {}
    try:
        old_meta = store.read_json(out / "meta.json") or {}
        if manifest is not None and old_meta.get("complete") is True:
            try:
                store.load(out)
            except store.ResultsError as err:  # a damaged final file: rewrite them all
                log(f"{err}; rewriting the final files")
            else:
                res, _ = execute.execute(p, chunks)  # every chunk is there: assembles only
                log(f"{out} is complete; nothing to compute")
                tables.print_table(res)
                print(f"results in {out}")
                return 0
        sessions = old_meta.get("sessions", [])
        # Recorded now, so that a session that is killed still shows up.
        sessions.append({"started": started, "state": "running", "command": argv})
        meta = {"complete": False, "command": ["python", "-m", "dmarl_jax.sweep", *argv],
                "started": old_meta.get("started", started), "plan_id": p.id, "chunks": p.n_chunks,
                "shard": folder.shard_text(p.experiments[0].shard), "estimate": p.estimate,
                "environment": _environment(p), "sessions": sessions}
        # The configs, then the manifest (from then on the folder can be
        # resumed), then meta.json saying "incomplete". Until a meta.json
        # says "complete": true, no reader takes the folder as final.
        if manifest is None:
            for cfg, text in loaded:
                store.atomic_write_text(out / f"{cfg['experiment']['name']}.toml", text)
            store.atomic_write_text(out / "manifest.json", json.dumps(folder.manifest(p), indent=2))
        store.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))
        chunks.clean_temporaries()
        for e in p.experiments:
            log(f"[{e.name}] {e.cfg['robot']['name']}: {len(e.configs)} setting(s) x "
                f"{e.cfg['experiment']['restarts']} restarts x {e.cfg['experiment']['episodes']} episodes, "
                f"{sum(g.n_chunks for g in e.groups)} chunk(s) in {len(e.groups)} compiled group(s)")
        all_results, info = execute.execute(p, chunks, progress=_progress(args.quiet), log=log)
        for res in all_results:
            log(f"[{res.cfg['experiment']['name']}] compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, "
                f"{res.run_steps / max(res.run_s, 1e-9):.3g} run-steps/s")
        sessions[-1].update(state="finished", wall_s=time.perf_counter() - t0, **info)
        meta.update(
            wall_s=sum(s.get("wall_s", 0.0) for s in sessions),
            compile_s=sum(s.get("compile_s", 0.0) for s in sessions),
            run_s=sum(r.run_s for r in all_results),
            resumed=len(sessions) - 1,
            experiments=_experiments_meta(all_results))
        write_final(out, all_results, meta, log)
    except KeyboardInterrupt:
        if meta.get("sessions"):
            sessions[-1].update(state="interrupted", wall_s=time.perf_counter() - t0)
            store.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))
        print(f"\ninterrupted; the finished chunks are saved. Continue with: "
              f"python -m dmarl_jax.sweep --resume {out}", file=sys.stderr)
        return 130
    finally:
        lock.release()
    tables.print_table(all_results)
    print(f"results written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
