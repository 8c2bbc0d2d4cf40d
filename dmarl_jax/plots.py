"""``python -m dmarl_jax.plots RESULTS_DIR [--out DIR] [--dpi N]``: every
figure of a results folder (the paper's Figs. 7 to 10 for an experiment of
one setting, a sweep's heatmap and curves), drawn again without rerunning
it. The figures go into a new or empty folder or one the library wrote,
and replace only figures it wrote there (:mod:`dmarl_jax.engine.owned`)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from dmarl_jax import config as C
from dmarl_jax.cli_common import OneLineParser, command, int_in
from dmarl_jax.engine import folder, owned, store
from dmarl_jax.engine.paths import PathError

#: The highest --dpi (a sweep's curves at 1,000 dpi are a 9,600 x 3,600 image).
MAX_DPI = 1000


class PlotsError(ValueError):
    """A results folder's arrays cannot be drawn (one line)."""


def parse_args(argv):
    p = OneLineParser(prog="python -m dmarl_jax.plots", description="Write the figures of a results folder.")
    p.add_argument("results", metavar="RESULTS_DIR", help="a folder written by python -m dmarl_jax.sweep")
    p.add_argument("--out", metavar="DIR", help="where to write the PNGs (default: RESULTS_DIR/plots)")
    p.add_argument(
        "--dpi",
        type=int_in(1, MAX_DPI),
        default=100,
        metavar="N",
        help=f"resolution of the PNGs, 1 to {MAX_DPI} (default 100)",
    )
    return p.parse_args(argv)


def check_arrays(res, results) -> None:
    """Refuses an experiment whose arrays the figures cannot be drawn from:
    ``steps`` and ``success`` [settings, restarts, episodes] of one shape,
    one row per setting of its config, and ``trace_goal`` beside any
    ``trace_q``.

    Raises:
      PlotsError: naming the folder's results.npz, the experiment and the array.
    """
    name = res.cfg["experiment"]["name"]
    where = f"{Path(results) / 'results.npz'}: experiment {name}"
    a = res.arrays
    for k in ("steps", "success"):
        if k not in a:
            raise PlotsError(
                f"{where} has no {name}.{k} array; rewrite it with python -m dmarl_jax.sweep --resume {results}"
            )
    want = (len(res.overrides),)
    if a["steps"].ndim != 3 or a["steps"].shape != a["success"].shape or a["steps"].shape[:1] != want:
        raise PlotsError(
            f"{where}: steps {a['steps'].shape} and success {a['success'].shape} must both be "
            f"[{want[0]} settings, restarts, episodes]"
        )
    if min(a["steps"].shape) < 1:
        raise PlotsError(f"{where}: steps {a['steps'].shape} holds no episode")
    numeric = [a[k].dtype == bool or np.issubdtype(a[k].dtype, np.number) for k in ("steps", "success")]
    if not all(numeric):
        raise PlotsError(f"{where}: steps ({a['steps'].dtype}) and success ({a['success'].dtype}) must be numbers")
    if "trace_q" in a and "trace_goal" not in a:
        raise PlotsError(f"{where} has {name}.trace_q but no {name}.trace_goal")


def _run(args) -> int:
    out = Path(args.out) if args.out else Path(args.results) / "plots"
    flag = "--out" if args.out else None
    try:
        experiments = folder.load_experiments(args.results)
        for res in experiments:
            check_arrays(res, args.results)
        if not args.out:
            folder.adopt_plots(Path(args.results))
        owner = owned.hold(out, flag, new=True)
    except (store.ResultsError, C.ConfigError, folder.FolderError, PlotsError, PathError, owned.NotOwnedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (OSError, KeyError, ValueError, TypeError) as err:
        print(
            f"error: {args.results}: cannot read it as a results folder ({type(err).__name__}: {err})", file=sys.stderr
        )
        return 2
    try:
        from dmarl_jax.report import writers  # noqa: PLC0415 (matplotlib only once there is something to draw)

        owner.check([n for res in experiments for n in writers.figure_names(res)], flag)
        for res in experiments:
            for path in writers.write_experiment_figures(out, res, dpi=args.dpi):
                print(path)
    except owned.NotOwnedError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: cannot write {err.filename or out}: {err.strerror or err}", file=sys.stderr)
        return 2
    finally:
        owner.release()
    return 0


main = command(parse_args, _run, "every figure written is whole")


if __name__ == "__main__":
    sys.exit(main())
