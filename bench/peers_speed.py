"""Run-steps per second of the two performance peers (bench/peers).

``python bench/peers_speed.py [--config FILE] [--batch 30 1000] [--loop-runs 3]``

For each batch size B, times ``numpy_batch`` on B runs of the config (one
lockstep program) and prints its run-steps/s (environment steps of all runs
over wall seconds). ``python_loop`` runs one run after another, so its rate
does not depend on B: it is timed on a few runs only, and the time B runs
would take is extrapolated from its run-steps/s. Keys are
``jax.random.split(jax.random.key(seed), B)``, as the library's runs use.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run as a script from anywhere in the checkout

import numpy as np  # noqa: E402


def key_data(seed: int, n: int) -> np.ndarray:
    """[n, 2] uint32 key data of the library's n run keys."""
    import jax  # noqa: PLC0415 (only the keys come from JAX)

    return np.asarray(jax.random.key_data(jax.random.split(jax.random.key(seed), n)), np.uint32)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper_planar.toml"))
    ap.add_argument("--batch", type=int, nargs="+", default=[30, 1000])
    ap.add_argument("--loop-runs", type=int, default=3, help="runs python_loop is timed on")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    from dmarl_jax import config  # noqa: PLC0415
    from bench.peers import numpy_batch, python_loop  # noqa: PLC0415

    cfg = config.load(args.config)
    name = cfg["experiment"]["name"]
    print(f"config {args.config} ({name}): {cfg['experiment']['episodes']} episodes x "
          f"max {cfg['env']['max_steps']} steps per run")

    kd = key_data(args.seed, max(args.batch + [args.loop_runs]))
    loop = python_loop.LoopPeer(cfg)
    t0 = time.perf_counter()
    out = loop.run(kd[:args.loop_runs])
    loop_s = time.perf_counter() - t0
    loop_steps = int(out.total_steps.sum())
    loop_rate = loop_steps / loop_s
    print(f"python_loop  {args.loop_runs:5d} runs  {loop_steps:10d} run-steps  {loop_s:8.2f} s  "
          f"{loop_rate:12,.0f} run-steps/s")

    batch = numpy_batch.BatchPeer(cfg)
    for B in args.batch:
        t0 = time.perf_counter()
        out = batch.run(kd[:B])
        dt = time.perf_counter() - t0
        steps = int(out.total_steps.sum())
        iters = steps + B * cfg["experiment"]["episodes"]  # + one reset iteration per episode
        print(f"numpy_batch  B={B:5d}  {steps:10d} run-steps  {dt:8.2f} s  {steps / dt:12,.0f} run-steps/s"
              f"  (loop iterations {int(out.total_steps.max()) + cfg['experiment']['episodes']}, "
              f"{iters / dt:,.0f} run-iterations/s)")
        print(f"python_loop  B={B:5d}  {steps:10d} run-steps  {steps / loop_rate:8.2f} s  "
              f"{loop_rate:12,.0f} run-steps/s  (extrapolated from {args.loop_runs} runs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
