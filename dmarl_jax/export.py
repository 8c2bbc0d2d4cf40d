"""``python -m dmarl_jax.export RESULTS_DIR [--out FILE] [--format csv|parquet]``:
a results folder's per-episode results as one long table, a row per
setting x restart x episode (:func:`dmarl_jax.report.long_table.episode_table`).

Without ``--out`` the table goes to stdout as CSV (``... > episodes.csv``).
With ``--out`` it is written atomically, as CSV or parquet (``--format``,
else the file's suffix), and an existing file is replaced only when its
folder's ledger records it as the library wrote it
(:mod:`dmarl_jax.engine.owned`); the folder's lock is held meanwhile. Every file of the folder is checked as it is
read; a folder that is damaged or not finished is one line on stderr, exit
status 2.
"""

from __future__ import annotations

import os
import sys

from dmarl_jax import config as C
from dmarl_jax.cli_common import OneLineParser, command
from dmarl_jax.engine import folder, owned, store
from dmarl_jax.engine.paths import PathError
from dmarl_jax.report import episodes


def parse_args(argv):
    p = OneLineParser(
        prog="python -m dmarl_jax.export",
        description="Write a results folder's per-episode results as one long table (a row per "
        "setting x restart x episode).",
    )
    p.add_argument("results", metavar="RESULTS_DIR", help="a folder written by python -m dmarl_jax.sweep")
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write the table here (.csv or .parquet; replaces only a file the library wrote); default: CSV on stdout",
    )
    p.add_argument(
        "--format", choices=episodes.FORMATS, help="csv or parquet (default: from the --out suffix; CSV on stdout)"
    )
    args = p.parse_args(argv)
    if args.out is None and args.format == "parquet":
        p.error("--format parquet is written to a file: give --out FILE.parquet (stdout takes CSV)")
    return args


def _stdout(table) -> int:
    try:
        for piece in episodes.csv_chunks(table):
            sys.stdout.write(piece)
        sys.stdout.flush()
    except BrokenPipeError:
        # The reader left (``| head``): no traceback, and none at shutdown either.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return 1
    return 0


def _run(args) -> int:
    owner = None
    try:
        if args.out is not None:
            target = episodes.check_target(args.out, "--out")
            fmt = episodes.table_format(args.out, args.format, "--out")
            episodes.require(fmt)
            # Held until the table is written: no other writer of its folder meanwhile.
            owner = owned.hold(target.parent, "--out")
        return _export(args, owner)
    except (
        store.ResultsError,
        C.ConfigError,
        folder.FolderError,
        episodes.EpisodeTableError,
        PathError,
        owned.NotOwnedError,
    ) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    finally:
        if owner is not None:
            owner.release()


def _export(args, owner) -> int:
    try:
        table = episodes.episode_table(folder.load_experiments(args.results))
    except (store.ResultsError, C.ConfigError, folder.FolderError, episodes.EpisodeTableError):
        raise
    except (OSError, KeyError, ValueError, TypeError) as err:
        print(
            f"error: {args.results}: cannot read it as a results folder ({type(err).__name__}: {err})", file=sys.stderr
        )
        return 2
    if args.out is None:
        return _stdout(table)
    try:
        print(episodes.write_episode_table(args.out, table, args.format))
    except OSError as err:
        print(f"error: --out {err.filename or args.out}: cannot write it: {err.strerror or err}", file=sys.stderr)
        return 2
    return 0


main = command(parse_args, _run, "an --out file is written whole or not at all")


if __name__ == "__main__":
    sys.exit(main())
