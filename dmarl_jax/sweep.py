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

from pathlib import Path  # noqa: E402

from dmarl_jax import config as C  # noqa: E402
from dmarl_jax.cli_common import OneLineParser, int_in, positive_float  # noqa: E402
from dmarl_jax.engine import execute, final, folder, interrupts, session, sharding, shards  # noqa: E402
from dmarl_jax.engine.session import DEFAULT_CONFIGS, MAX_AUTO_CPU_DEVICES, builtin_config_path  # noqa: E402
from dmarl_jax.report import tables  # noqa: E402

__all__ = ["DEFAULT_CONFIGS", "builtin_config_path", "main", "parse_args"]


def parse_args(argv):
    p = OneLineParser(
        prog="python -m dmarl_jax.sweep",
        description="Train MA-SARSA agents for every setting x restart of the given configs "
        "and report episodes to convergence.",
    )
    p.add_argument(
        "--config",
        action="append",
        metavar="FILE|NAME",
        help="a TOML config file, or a shipped config's name (see --list-configs); repeatable, one "
        "experiment each; default: the paper's two robots",
    )
    p.add_argument(
        "--list-configs",
        action="store_true",
        help="print the shipped configs' names (one a line, with experiment and robot) and exit",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value in every config, e.g. --set agent.alpha=0.5, "
        "--set sweep.chunk_runs=64 (repeatable)",
    )
    p.add_argument("--out", metavar="DIR", help="results folder, new or empty (default: runs/sweep-<time>)")
    p.add_argument(
        "--resume", metavar="DIR", help="continue an interrupted sweep in DIR: compute only its missing chunks"
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr; print only the final table")
    p.add_argument(
        "--devices",
        type=int_in(1),
        metavar="N",
        help="devices to shard the batch over (default: all; on a CPU one virtual device "
        f"per core, at most {MAX_AUTO_CPU_DEVICES})",
    )
    p.add_argument(
        "--chunk-runs",
        type=int_in(1),
        metavar="N",
        help="runs per compiled call (default: sweep.chunk_runs, else from the memory budget)",
    )
    p.add_argument(
        "--memory-gb",
        type=positive_float,
        metavar="GB",
        help="device memory a chunk may use, per device (default: sweep.memory_gb, else a safe fraction of the device)",
    )
    p.add_argument(
        "--max-hours",
        type=positive_float,
        metavar="H",
        help="refuse a sweep whose worst case would take longer (default: sweep.max_hours, else 24)",
    )
    p.add_argument("--force", action="store_true", help="run a sweep even if it exceeds the memory or time limits")
    p.add_argument(
        "--shard",
        metavar="K/N",
        help="run only shard K of N of every config's settings (every N-th from the K-th), "
        "into its own folder; --merge puts the shards together",
    )
    p.add_argument(
        "--merge",
        nargs="+",
        metavar="DIR",
        help="write --out from the complete folders of every shard of one sweep (no computing)",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="several processes (hosts): start the same command in each; see docs/sweeps.md",
    )
    p.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="--distributed: process 0's address (default: $JAX_COORDINATOR_ADDRESS)",
    )
    p.add_argument(
        "--num-processes",
        type=int_in(1),
        metavar="N",
        help="--distributed: the number of processes (default: $JAX_NUM_PROCESSES)",
    )
    p.add_argument(
        "--process-id",
        type=int,
        metavar="I",
        help="--distributed: this process's id, 0 to N - 1 (default: $JAX_PROCESS_ID)",
    )
    p.add_argument(
        "--timeout",
        type=int_in(1),
        metavar="S",
        default=sharding.DEFAULT_TIMEOUT_S,
        help="--distributed: seconds after which a silent process counts as dead and the run "
        f"stops (default {sharding.DEFAULT_TIMEOUT_S})",
    )
    args = p.parse_args(argv)
    given = [f for f in ("coordinator", "num_processes", "process_id") if getattr(args, f) is not None]
    if given and not args.distributed:
        p.error(f"--{given[0].replace('_', '-')} applies to --distributed runs only")
    if args.resume and args.out:
        p.error("--resume DIR continues a sweep in DIR; --out cannot be given with it")
    if args.merge:
        bad = [
            f
            for f, v in (
                ("--config", args.config),
                ("--set", args.set),
                ("--resume", args.resume),
                ("--shard", args.shard),
                ("--distributed", args.distributed),
            )
            if v
        ]
        if bad or not args.out:
            p.error(f"--merge DIR ... takes --out DIR{f' and no {bad[0]}' if bad else ''}")
    if args.chunk_runs == 1:
        p.error("--chunk-runs must be >= 2")
    return args


def _options(args) -> session.Options:
    return session.Options(
        configs=tuple(args.config or ()),
        sets=tuple(args.set),
        out=args.out,
        resume=args.resume,
        devices=args.devices,
        chunk_runs=args.chunk_runs,
        memory_gb=args.memory_gb,
        max_hours=args.max_hours,
        force=args.force,
        shard=args.shard,
        distributed=args.distributed,
        coordinator=args.coordinator,
        num_processes=args.num_processes,
        process_id=args.process_id,
        timeout=args.timeout,
    )


def _figures(plots, res):
    """An experiment's figures in ``plots`` (matplotlib loaded only to draw)."""
    from dmarl_jax.report import writers  # noqa: PLC0415

    return writers.write_experiment_figures(plots, res)


#: The final files' rows and figures.
_REPORT = final.Report(rows=tables.summary_rows, figures=_figures)


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    if args.list_configs:
        print("\n".join(C.shipped_listing()))
        return 0
    where: dict = {}
    with interrupts.Interrupts() as caught:
        try:
            return _main(args, argv, where, caught.stop)
        except KeyboardInterrupt:
            print(f"\ninterrupted; {session.interrupted(where.get('out'))}", file=sys.stderr)
            return caught.exit_code


def _main(args, argv, where: dict, stop) -> int:
    """main's work; ``where["out"]`` is the results folder once it is known."""
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    command = ["python", "-m", "dmarl_jax.sweep", *argv]
    if args.merge:
        where["out"] = Path(args.out)
        return _merge(where["out"], args.merge, command, log)
    try:
        prep = session.prepare_all(_options(args), log)
    except session.SessionError as err:
        return _error(str(err))
    where["out"] = out = prep.out
    if isinstance(prep, session.MergeRepair):
        return _merge(out, prep.shards, command, log, repair=True)
    if not prep.writer:
        session.take_part(prep)
        return 0
    try:
        progress = None if args.quiet else execute.progress_bar
        results, was_complete = session.run(prep, command, _REPORT, progress, log, stop=stop)
    except folder.FolderError as err:
        return _error(str(err))
    except OSError as err:
        return _error(session.write_failure(err, out))
    if was_complete:
        log(f"{out} is complete; nothing to compute")
    tables.print_table(results)
    print(f"results {'in' if was_complete else 'written to'} {out}")
    return 0


def _merge(out: Path, folders, command, log, repair: bool = False) -> int:
    """``--merge DIR ... --out DIR`` (or ``--resume`` of a merged folder)."""
    try:
        merged, shard_names = shards.merge_into(out, folders, command, _REPORT, repair=repair, log=log)
    except (folder.FolderError, C.ConfigError) as err:
        return _error(str(err))
    except OSError as err:
        return _error(f"{err.filename or out}: {err.strerror or err}")
    tables.print_table(merged)
    print(f"merged {len(shard_names)} shards into {out}")
    return 0


def console_main() -> int:
    """The command (``python -m dmarl_jax.sweep`` and ``dmarl-sweep``): :func:`main`'s exit status."""
    code = main()
    if code in (130, 143):
        interrupts.leave(code)
    return code


if __name__ == "__main__":
    sys.exit(console_main())
