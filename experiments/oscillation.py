"""The zigzag near the goal (paper Sec. 5.1): how much it costs, and whether
the dead zone of the goal reaching index removes it without slowing
learning.

``python experiments/oscillation.py [--restarts 200] [--goals 100] [--dead-zones 0 0.5 1 2]
[--configs configs/paper_planar.toml ...]``

For each protocol (and each dead zone, on top of it) it trains the
restarts, reports episodes to convergence, then sends every restart's
greedy policy (first-action ties) to the same fresh goals from the home pose
and reports, over the successful attempts, the end-effector path length over
the shortest path into the tolerance ball (:func:`dmarl_jax.report.metrics.path_ratio`)
and the sign flips of the goal error per attempt
(:func:`dmarl_jax.report.metrics.sign_flips`).
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np

from dmarl_jax import config as C
from dmarl_jax.core.kinematics import end_effector_position
from dmarl_jax.engine import controller, execute
from dmarl_jax.report import metrics, tables

DEFAULT = ["paper_planar", "best_planar", "paper_scara", "best_scara"]


def study(cfg: dict, goals_n: int, seed: int) -> dict:
    res = execute.run_experiment(cfg, trace_episodes=(), return_q=True)
    s = tables.summaries(res)[0]
    q = res.arrays["q_tables"][0]
    goals = controller.sample_goals(cfg, jax.random.key(seed), goals_n)
    reach = controller.evaluate_tables(cfg, q, goals, record=True)
    pos = np.asarray(end_effector_position(C.make_robot(cfg), reach.path))  # [R, G, L, 3] (NaN padded)
    g = np.broadcast_to(np.asarray(goals), pos.shape[:2] + (3,))
    ok = reach.success
    ratio = metrics.path_ratio(pos, g, cfg["env"]["tolerance"])
    flips = metrics.sign_flips(pos, g)
    return {
        "mean": s["mean"],
        "ci": (s["ci_low"], s["ci_high"]),
        "converged": s["converged"],
        "final": s["final_success_rate"],
        "greedy_success": float(ok.mean()),
        "ratio": float(np.median(ratio[ok])) if ok.any() else float("nan"),
        "flips": float(flips[ok].mean()) if ok.any() else float("nan"),
        "steps": float(reach.steps[ok].mean()) if ok.any() else float("nan"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+", default=DEFAULT)
    ap.add_argument("--restarts", type=int, default=200)
    ap.add_argument("--goals", type=int, default=100)
    ap.add_argument("--dead-zones", nargs="+", type=float, default=[0.0, 0.5, 1.0, 2.0])
    ap.add_argument("--seed", type=int, default=7, help="seed of the test goals")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(
        f"# {args.restarts} restarts per row; greedy policies of every restart on {args.goals} fresh goals "
        f"from home; ratio = median path length / shortest path into the tolerance ball, flips = mean "
        f"sign flips of the goal error per attempt (both over successful attempts)"
    )
    print(
        "| protocol | dead zone | episodes to conv. mean [95% CI] | converged | final success | greedy success "
        "| path ratio | sign flips | steps |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for path in args.configs:
        base = C.load(path)
        base = C.set_value(base, "experiment.restarts", args.restarts)
        zones = sorted(set([base["observation"]["dead_zone"]] + args.dead_zones))
        for dz in zones:
            cfg = C.set_value(base, "observation.dead_zone", dz)
            r = study(cfg, args.goals, args.seed)
            own = " (protocol)" if dz == base["observation"]["dead_zone"] else ""
            print(
                f"| {base['experiment']['name']} | {dz:g}{own} | {tables.fmt(r['mean'])} "
                f"[{tables.fmt(r['ci'][0])}, {tables.fmt(r['ci'][1])}] | {r['converged']:.0%} | {r['final']:.0%} "
                f"| {r['greedy_success']:.0%} | {r['ratio']:.2f} | {r['flips']:.1f} | {r['steps']:.0f} |",
                flush=True,
            )
    print(f"# {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
