"""The flags of ``python -m dmarl_jax.sweep`` (``dmarl-sweep``): the
parser, the checks between flags, and the session options they give."""

from __future__ import annotations

from dmarl_jax.cli_common import OneLineParser, int_in, positive_float
from dmarl_jax.engine import session, sharding
from dmarl_jax.engine.session import MAX_AUTO_CPU_DEVICES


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


def options(args) -> session.Options:
    """The session's options from the parsed flags."""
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
