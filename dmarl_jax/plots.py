"""``python -m dmarl_jax.plots RESULTS_DIR [--out DIR] [--dpi N]``: every
figure of a results folder (the paper's Figs. 7 to 10 for an experiment of
one setting, a sweep's heatmap and curves), drawn again without rerunning
it."""

from __future__ import annotations

import argparse
import sys

from dmarl_jax.engine import folder, store
from dmarl_jax.report import figures


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m dmarl_jax.plots",
                                description="Write the figures of a results folder.")
    p.add_argument("results", metavar="RESULTS_DIR", help="a folder written by python -m dmarl_jax.sweep")
    p.add_argument("--out", metavar="DIR", help="where to write the PNGs (default: RESULTS_DIR/plots)")
    p.add_argument("--dpi", type=int, default=100)
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        experiments = folder.load_experiments(args.results)
    except store.IncompleteResultsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (OSError, KeyError, ValueError) as err:
        print(f"error: {args.results}: cannot read it as a results folder ({err})", file=sys.stderr)
        return 2
    out = args.out or f"{args.results}/plots"
    for res in experiments:
        for path in figures.write_experiment_figures(out, res, dpi=args.dpi):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
