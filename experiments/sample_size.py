"""How much a 30-restart mean moves: the paper's sample size, read off 1,000 restarts.

``python experiments/sample_size.py RESULTS_DIR [--block 30]``

For every experiment of a results folder (``python -m dmarl_jax.sweep``
writes one) it splits the restarts into disjoint blocks of ``--block``
(33 blocks of 30 from 1,000 restarts: 33 independent 30-restart
experiments) and prints, under the headline definition, the mean episodes
to convergence and the converged fraction of all restarts beside the
spread of the blocks' figures (lowest, 10th and 90th percentile, highest).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from dmarl_jax.engine import folder
from dmarl_jax.report import metrics


def blocks(success: np.ndarray, steps: np.ndarray, block: int) -> dict:
    """Whole-sample and per-block statistics of one setting's restarts
    (``success`` and ``steps`` [R, K]; the last R mod block restarts are
    left out of the blocks)."""
    ep = metrics.episodes_to_convergence(success, steps)
    conv = ep >= 0
    n = len(ep) // block
    b_ep, b_conv = ep[: n * block].reshape(n, block), conv[: n * block].reshape(n, block)
    means = np.array([e[c].mean() if c.any() else np.nan for e, c in zip(b_ep, b_conv)])
    return {
        "runs": len(ep),
        "mean": float(ep[conv].mean()),
        "converged": float(conv.mean()),
        "blocks": n,
        "block_means": means,
        "block_converged": b_conv.mean(axis=1),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="a results folder")
    ap.add_argument("--block", type=int, default=30, help="restarts per block (default 30)")
    args = ap.parse_args(argv)
    print(
        f"{'experiment':22} {'runs':>5} {'mean':>6} {'conv.':>6}   "
        f"{args.block}-restart blocks: mean (min p10 p90 max), conv. (min max)"
    )
    for res in folder.load_experiments(args.results):
        success, steps = res.arrays["success"], res.arrays["steps"]
        for s in range(success.shape[0]):
            b = blocks(success[s], steps[s], args.block)
            m, c = b["block_means"], b["block_converged"]
            q = np.nanpercentile(m, [0, 10, 90, 100])
            exp = res.cfg["experiment"]["name"]
            name = exp if success.shape[0] == 1 else f"{exp}[{s}]"
            print(
                f"{name:22} {b['runs']:5d} {b['mean']:6.1f} {b['converged']:6.2f}   {b['blocks']} blocks: "
                f"{q[0]:5.1f} {q[1]:5.1f} {q[2]:5.1f} {q[3]:5.1f},  {c.min():.2f} {c.max():.2f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
