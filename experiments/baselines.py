"""Per-joint tabular agents against PPO on the same arms: environment steps and
wall-clock to convergence, the converged fraction and the final success.

``python experiments/baselines.py [--restarts 1000] [--ppo-dir experiments/results]``

The tabular rows run each config (the paper's and the best protocol) on
``--restarts`` restarts; the PPO rows read what ``experiments/ppo_search.py``
wrote (``ppo_<config>.json``: the searched hyperparameters confirmed on 64
fresh seeds). Both are scored by :func:`dmarl_jax.baselines.scoring.score`:
environment steps up to the end of the first converged episode
(sustained_success), over the runs that converged. Wall-clock to
convergence is that median divided by one run's throughput alone on this
CPU, measured here (one restart, or one PPO seed with the searched
hyperparameters, compiled and run by itself), with its compile time added
in the second figure. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import jax

import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.baselines import ppo, scoring
from dmarl_jax.baselines.ppo.tuned import TUNED
from dmarl_jax.engine import execute

#: (arm, tabular configs, the PPO config whose env they share).
ROWS = [
    ("planar 3-link", ("paper_planar", "best_planar"), "paper_planar"),
    ("SCARA", ("paper_scara", "best_scara"), "paper_scara"),
    ("PUMA 560", ("puma560_tuned",), "puma560_tuned"),
]


def _fmt_steps(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:,.0f}"


def _row(arm, learner, s, alone_sps, compile_s) -> str:
    med = s["env_steps_median"]
    wall = med / alone_sps
    run_text = f"{wall * 1000:.0f} ms" if wall < 1 else f"{wall:.1f} s"
    wall_text = "-" if math.isnan(wall) else f"{run_text} / {wall + compile_s:.1f} s"
    return (
        f"| {arm} | {learner} | {s['runs']} | {s['converged']:.0%} | {_fmt_steps(med)} "
        f"| {_fmt_steps(s['env_steps_mean'])} [{_fmt_steps(s['env_steps_ci_low'])}, "
        f"{_fmt_steps(s['env_steps_ci_high'])}] | {wall_text} "
        f"| {s['final_success_rate']:.0%} [{s['final_ci_low']:.0%}, {s['final_ci_high']:.0%}] |"
    )


def tabular(name: str, restarts: int):
    cfg = C.with_overrides(C.load(name), {"experiment.restarts": restarts})
    res = execute.run_experiment(cfg, trace_episodes=())
    score = scoring.score(
        scoring.tabular_runs(res.arrays["success"][0], res.arrays["steps"][0]), cfg["metrics"]["definition"]
    )
    one = execute.run_experiment(C.with_overrides(cfg, {"experiment.restarts": 1}), trace_episodes=())
    return score, one.run_steps / one.run_s, one.compile_s


def ppo_alone(name: str) -> tuple[float, float]:
    """One PPO seed with the searched hyperparameters, compiled and run
    alone: (env steps per second, compile seconds)."""
    env, params = dmarl_jax.make(name, observation={"kind": "continuous"})
    cfg = ppo.PPOConfig().replace(**TUNED.get(name, {}))
    train = jax.jit(ppo.make_train(env, params, cfg))
    key = jax.random.key(0)
    t = time.perf_counter()
    compiled = train.lower(key).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    jax.block_until_ready(compiled(key))
    return cfg.steps_run / (time.perf_counter() - t), compile_s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--restarts", type=int, default=1000)
    ap.add_argument("--ppo-dir", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores; convergence = sustained_success")
    print(
        "| arm | learner | runs | converged | env steps to convergence: median | mean [95% CI] "
        "| wall-clock to convergence, one run alone (run / with compile) | final success [95% CI] |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for arm, names, ppo_name in ROWS:
        for name in names:
            s, sps, compile_s = tabular(name, args.restarts)
            print(_row(arm, f"per-joint tabular ({name})", s, sps, compile_s), flush=True)
        path = Path(args.ppo_dir) / f"ppo_{ppo_name}.json"
        if path.is_file():
            rec = json.loads(path.read_text())
            sps, compile_s = ppo_alone(ppo_name)
            print(_row(arm, f"PPO ({rec['total_steps']:,} steps)", rec["confirmed"], sps, compile_s), flush=True)
        else:
            print(f"| {arm} | PPO | not run: {path.name} missing | | | | | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
