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

import sys
from pathlib import Path

from dmarl_jax import config as C
from dmarl_jax.engine import execute, final, folder, interrupts, session, shards
from dmarl_jax.engine.session import DEFAULT_CONFIGS
from dmarl_jax.report import tables
from dmarl_jax.sweep_flags import options, parse_args

__all__ = ["DEFAULT_CONFIGS", "main", "parse_args"]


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
    """The command's exit status; Ctrl-C or SIGTERM at any moment gives 130
    or 143. With no ``argv`` (as the program) a signal after the work exits
    with its status at once (:class:`interrupts.Interrupts`' ``last``)."""
    program = argv is None
    argv = sys.argv[1:] if program else list(argv)
    where: dict = {}
    caught = interrupts.Interrupts(last=program)
    try:
        with caught:
            args = parse_args(argv)
            if args.list_configs:
                print("\n".join(C.shipped_listing()))
                return 0
            code = _main(args, argv, where, caught.stop)
    except KeyboardInterrupt:
        print(f"\ninterrupted; {session.interrupted(where.get('out'))}", file=sys.stderr)
        return caught.exit_code
    if caught.stop():  # the signal came as the work ended
        print("\ninterrupted as it ended; its work was done", file=sys.stderr)
        return caught.exit_code
    return code


def _main(args, argv, where: dict, stop) -> int:
    """main's work; ``where["out"]`` is the results folder once it is known."""
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    command = ["python", "-m", "dmarl_jax.sweep", *argv]
    if args.merge:
        where["out"] = Path(args.out)
        return _merge(where["out"], args.merge, command, log)
    try:
        prep = session.prepare_all(options(args), log)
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
