"""Per-joint agents on a six-axis arm in 3D: the PUMA 560 (configs/puma560.toml).

``python experiments/puma560.py [--restarts 200] [--central-restarts 10] [--seed 0] [--rows I ...]``

Runs the paper's learner (per-joint SARSA, one agent per joint) with the
goal reaching index alone and with joint bins on some or all joints; the
tuned protocol (configs/puma560_tuned.toml) with one of its choices undone
at a time; and the centralized table over the product state and the joint
action (refused where its table would exceed the per-run limit, with its
size; run on fewer restarts, as each step selects among 5^6 joint actions). Prints
episodes to convergence (sustained_success), the converged fraction, the
success rate over the last 10 episodes, the table entries and run-steps/s.
"""

from __future__ import annotations

import argparse
import sys
import time

from dmarl_jax import config as C
from dmarl_jax.engine import execute
from dmarl_jax.report import tables

#: (label, config file, overrides): puma560.toml is the paper's learner;
#: puma560_tuned.toml the SCARA's best learning protocol with progress
#: shaping and 3 bins on the shoulder and the elbow.
SHOULDER_ELBOW = [0, 3, 3, 0, 0, 0]
ROWS = [
    ("per joint, goal index only", "puma560.toml", {}),
    ("per joint, 3 bins on every joint", "puma560.toml", {"observation.joint_bins": 3}),
    ("per joint, 3 bins on waist, shoulder, elbow", "puma560.toml", {"observation.joint_bins": [3, 3, 3, 0, 0, 0]}),
    ("per joint, 3 bins on shoulder and elbow", "puma560.toml", {"observation.joint_bins": SHOULDER_ELBOW}),
    ("per joint, 2 bins on shoulder and elbow", "puma560.toml", {"observation.joint_bins": [0, 2, 2, 0, 0, 0]}),
    ("per joint, 4 bins on shoulder and elbow", "puma560.toml", {"observation.joint_bins": [0, 4, 4, 0, 0, 0]}),
    ("per joint, tuned (puma560_tuned.toml)", "puma560_tuned.toml", {}),
    ("per joint, tuned, goal index only", "puma560_tuned.toml", {"observation.joint_bins": 0}),
    ("per joint, tuned, 3 bins on every joint", "puma560_tuned.toml", {"observation.joint_bins": 3}),
    ("per joint, tuned, without shaping", "puma560_tuned.toml", {"reward.shaping": False}),
    ("per joint, tuned, shaping 100 times the reward", "puma560_tuned.toml", {"reward.shaping_beta": 100.0}),
    (
        "per joint, tuned, with the paper's rates and step",
        "puma560_tuned.toml",
        {
            "agent.alpha": 0.3,
            "agent.alpha_decay": 1.0,
            "agent.gamma": 0.9,
            "agent.epsilon": 0.01,
            "agent.epsilon_decay": 0.99,
            "actions.step": 0.01,
        },
    ),
    ("per joint, tuned, with SARSA", "puma560_tuned.toml", {"agent.learner": "sarsa"}),
    ("centralized, goal index only", "puma560.toml", {"agent.architecture": "centralized"}),
    (
        "centralized, tuned, goal index only",
        "puma560_tuned.toml",
        {"agent.architecture": "centralized", "observation.joint_bins": 0},
    ),
    (
        "centralized, 3 bins on shoulder and elbow",
        "puma560.toml",
        {"agent.architecture": "centralized", "observation.joint_bins": SHOULDER_ELBOW},
    ),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--central-restarts",
        type=int,
        default=10,
        help="restarts of the centralized rows (one step selects among 5^6 joint actions)",
    )
    ap.add_argument("--rows", nargs="+", type=int, default=None, help="row indices to run (default: all)")
    args = ap.parse_args(argv)
    run = {"experiment.restarts": args.restarts, "experiment.seed": args.seed}
    print(
        f"# PUMA 560, {args.restarts} restarts x 100 episodes per row, seed {args.seed}; convergence = "
        f"sustained_success"
    )
    print(
        "| agents | observation | episodes to conv. mean [95% CI] | converged | final success | table entries "
        "| run-steps/s |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for i, (label, file, over) in enumerate(ROWS):
        if args.rows is not None and i not in args.rows:
            continue
        agents, obs = label.split(", ", 1)
        if over.get("agent.architecture") == "centralized":
            over = {**over, "experiment.restarts": args.central_restarts}
            obs = f"{obs} ({args.central_restarts} restarts)"
        try:
            cfg = C.with_overrides(C.with_overrides(C.load(file), run), over)
        except C.ConfigError as err:
            print(f"| {agents} | {obs} | refused: {err} | | | | |", flush=True)
            continue
        t0 = time.perf_counter()
        res = execute.run_experiment(cfg, trace_episodes=())
        s = tables.summaries(res)[0]
        print(
            f"| {agents} | {obs} | {tables.fmt(s['mean'])} [{tables.fmt(s['ci_low'])}, {tables.fmt(s['ci_high'])}] "
            f"| {s['converged']:.0%} | {s['final_success_rate']:.0%} | {C.table_entries(cfg):,} "
            f"| {res.run_steps / max(res.run_s, 1e-9):.3g} |",
            flush=True,
        )
        print(f"#   ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
