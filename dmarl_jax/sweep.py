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

import signal
import sys


def _interrupted_early(signum, frame):
    import os  # noqa: PLC0415

    print("\ninterrupted; nothing was written", file=sys.stderr, flush=True)
    os._exit(130 if signum == signal.SIGINT else 143)  # nothing to clean up yet


if __name__ == "__main__":  # Ctrl-C while the imports below load JAX: one line, exit 130
    for _sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_sig, _interrupted_early)

import os  # noqa: E402
from pathlib import Path  # noqa: E402

from dmarl_jax import config as C  # noqa: E402
from dmarl_jax.cli_common import OneLineParser, int_in, positive_float  # noqa: E402
from dmarl_jax.engine import execute, folder, plan as plan_mod, session, sharding, store  # noqa: E402
from dmarl_jax.engine.session import DEFAULT_CONFIGS, builtin_config_path  # noqa: E402

__all__ = ["DEFAULT_CONFIGS", "builtin_config_path", "main", "parse_args"]
#: Virtual CPU devices on a CPU-only machine when --devices is not given:
#: one per core, at most 8. XLA runs a CPU device's program mostly on one
#: thread, so one device leaves the other cores idle; on the 2-core machine
#: two devices ran sweeps 1.6 to 1.9 times faster (docs/sweeps.md, Devices).
MAX_AUTO_CPU_DEVICES = 8


def parse_args(argv):
    p = OneLineParser(
        prog="python -m dmarl_jax.sweep",
        description="Train MA-SARSA agents for every setting x restart of the given configs "
                    "and report episodes to convergence.")
    p.add_argument("--config", action="append", metavar="FILE|NAME",
                   help="a TOML config file, or a shipped config's name (see --list-configs); repeatable, one "
                        "experiment each; default: the paper's two robots")
    p.add_argument("--list-configs", action="store_true",
                   help="print the shipped configs' names (one a line, with experiment and robot) and exit")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value in every config, e.g. --set agent.alpha=0.5, "
                        "--set sweep.chunk_runs=64 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="results folder, new or empty (default: runs/sweep-<time>)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue an interrupted sweep in DIR: compute only its missing chunks")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr; print only the final table")
    p.add_argument("--devices", type=int_in(1), metavar="N",
                   help="devices to shard the batch over (default: all; on a CPU one virtual device "
                        f"per core, at most {MAX_AUTO_CPU_DEVICES})")
    p.add_argument("--chunk-runs", type=int_in(1), metavar="N",
                   help="runs per compiled call (default: sweep.chunk_runs, else from the memory budget)")
    p.add_argument("--memory-gb", type=positive_float, metavar="GB",
                   help="device memory a chunk may use, per device (default: sweep.memory_gb, else a "
                        "safe fraction of the device)")
    p.add_argument("--max-hours", type=positive_float, metavar="H",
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
    p.add_argument("--num-processes", type=int_in(1), metavar="N",
                   help="--distributed: the number of processes (default: $JAX_NUM_PROCESSES)")
    p.add_argument("--process-id", type=int, metavar="I",
                   help="--distributed: this process's id, 0 to N - 1 (default: $JAX_PROCESS_ID)")
    p.add_argument("--timeout", type=int_in(1), metavar="S", default=sharding.DEFAULT_TIMEOUT_S,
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


def _options(args) -> session.Options:
    return session.Options(configs=tuple(args.config or ()), sets=tuple(args.set), out=args.out,
                           resume=args.resume, devices=args.devices, chunk_runs=args.chunk_runs,
                           memory_gb=args.memory_gb, max_hours=args.max_hours, force=args.force,
                           shard=args.shard)


def _progress(quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm  # noqa: PLC0415

    return lambda total: tqdm(total=total, unit="chunk", desc="sweep", file=sys.stderr, dynamic_ncols=True,
                              smoothing=0.1)


def _report() -> session.Report:
    """The final files' rows and figures (matplotlib loaded only to draw)."""
    from dmarl_jax.report import tables  # noqa: PLC0415

    def figures(folder, res):
        from dmarl_jax.report import writers  # noqa: PLC0415

        return writers.write_experiment_figures(folder, res)

    return session.Report(rows=tables.summary_rows, figures=figures)


def _environment(p: plan_mod.Plan) -> dict:
    import jax  # noqa: PLC0415

    env = store.environment_info()
    env["devices_used"] = [str(d) for d in jax.devices()[:p.n_devices]]
    env["process_count"] = jax.process_count()
    env["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return env


#: The signals that asked the running sweep to stop (empty: none yet).
_SIGNALLED: list = []


def _on_signal(signum, frame):
    _SIGNALLED.append(signum)
    raise KeyboardInterrupt


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    if args.list_configs:
        print("\n".join(C.shipped_listing()))
        return 0
    # Ctrl-C and SIGTERM interrupt at any moment, even where the parent
    # process asked to ignore them (a job started in the background).
    _SIGNALLED.clear()
    handlers = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            handlers[sig] = signal.signal(sig, _on_signal)
        except ValueError:  # not the main thread
            pass
    where: dict = {}
    try:
        return _main(args, argv, where)
    except KeyboardInterrupt:
        out = where.get("out")
        hint = (f"the finished chunks are saved; continue with: python -m dmarl_jax.sweep --resume {out}"
                if out is not None and (out / "manifest.json").exists() else "nothing was written")
        print(f"\ninterrupted; {hint}", file=sys.stderr)
        return 143 if signal.SIGTERM in _SIGNALLED else 130
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def _main(args, argv, where: dict) -> int:
    """main's work; ``where["out"]`` is the results folder once it is known."""
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    command = ["python", "-m", "dmarl_jax.sweep", *argv]
    if args.merge:
        where["out"] = Path(args.out)
        return _merge(where["out"], args.merge, command, log)
    # Before anything starts JAX's backends: virtual CPU devices, one per
    # core (a no-op on accelerators and when XLA_FLAGS already chose); never
    # more than the cores, so that --devices beyond them is refused below.
    cores = os.cpu_count() or 1
    sharding.configure_cpu_devices(min(args.devices or MAX_AUTO_CPU_DEVICES, cores))
    if args.distributed:
        try:
            settings = sharding.distributed_settings(args.coordinator, args.num_processes, args.process_id)
            sharding.initialize_distributed(settings, args.timeout)
        except sharding.DistributedError as err:
            return _error(str(err))
    import jax  # noqa: PLC0415

    # Process 0 is the only one that writes the results folder; every
    # process checks the configs and the plan, and none starts while another
    # has refused the run.
    writer = jax.process_index() == 0
    error = None
    devices = jax.devices()
    try:
        prep = session.prepare(_options(args), len(devices), devices[0].platform, writer, log)
    except (C.ConfigError, plan_mod.PlanError, folder.FolderError, store.ResultsError) as err:
        error = str(err)
    except OSError as err:
        error = f"{err.filename or args.resume or args.out}: {err.strerror or err}"
    if not sharding.agree(error is None):
        return _error(error or "another process refused the run (its message says why)")
    where["out"] = prep.out
    if isinstance(prep, session.MergeRepair):
        return _merge(prep.out, prep.shards, command, log, repair=True)
    if not writer:
        execute.execute(prep.plan, store.FolderStore(prep.out), writer=False)
        return 0
    out = prep.out
    try:
        results, was_complete = session.run(prep, command, _environment(prep.plan), _report(),
                                            _progress(args.quiet), log, stop=lambda: bool(_SIGNALLED))
    except folder.FolderError as err:
        return _error(str(err))
    except OSError as err:
        saved = (out / "manifest.json").exists()
        then = (f"the chunks already saved are whole: once that is mended, finish with "
                f"python -m dmarl_jax.sweep --resume {out}" if saved else "nothing was saved")
        return _error(f"cannot write {err.filename or out}: {err.strerror or err}; {then}")
    from dmarl_jax.report import tables  # noqa: PLC0415

    if was_complete:
        log(f"{out} is complete; nothing to compute")
    tables.print_table(results)
    print(f"results {'in' if was_complete else 'written to'} {out}")
    return 0


def _merge(out: Path, shards, command, log, repair: bool = False) -> int:
    """``--merge DIR ... --out DIR`` (or ``--resume`` of a merged folder)."""
    try:
        merged, shard_names = session.merge(out, shards, command, _report(), repair=repair, log=log)
    except (folder.FolderError, C.ConfigError) as err:
        return _error(str(err))
    except OSError as err:
        return _error(f"{err.filename or out}: {err.strerror or err}")
    from dmarl_jax.report import tables  # noqa: PLC0415

    tables.print_table(merged)
    print(f"merged {len(shard_names)} shards into {out}")
    return 0


def console_main() -> int:
    """The command (``python -m dmarl_jax.sweep`` and ``dmarl-sweep``): :func:`main`'s exit status."""
    code = main()
    if code in (130, 143):
        # An interrupted XLA computation may still be running on its threads, and the interpreter's
        # shutdown can crash under it: the folder is consistent now, so leave without it.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(console_main())
