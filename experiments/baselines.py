"""Per-joint tabular agents against PPO, IPPO and MAPPO on the same arms:
environment steps and wall-clock to convergence, the converged fraction and
the final success.

``python experiments/baselines.py [--restarts 1000] [--ppo-dir experiments/results]
[--learners tabular,ppo,ippo,mappo] [--arms ARM ...] [--alone-steps T]``

The tabular rows run each config (the paper's and the best protocol) on
``--restarts`` restarts; the PPO rows read what ``experiments/ppo_search.py``
wrote (``ppo_<config>.json``: the searched hyperparameters confirmed on 64
fresh seeds), the IPPO and MAPPO rows ``ippo_<config>.json`` and
``mappo_<config>.json`` (``ppo_search.py --learner ippo``, ``mappo``). All
are scored by :func:`dmarl_jax.baselines.scoring.score`:
environment steps up to the end of the first converged episode
(sustained_success), over the runs that converged. Wall-clock to
convergence is that median divided by one run's throughput alone on this
CPU, measured here (one restart, or one PPO seed with the searched
hyperparameters, compiled and run by itself), with its compile time added
in the second figure (``--alone-steps``: a deep learner's seed timed on T
steps instead of its whole budget). ``--arms`` runs the named arms' rows
only (``planar``, ``scara``, ``puma560``, ``puma560_pose``). Prints a
markdown table.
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
from ppo_search import trainer

from dmarl_jax import config as C
from dmarl_jax.baselines import ppo, scoring
from dmarl_jax.baselines.ippo.tuned import TUNED as IPPO_TUNED
from dmarl_jax.baselines.mappo.tuned import TUNED as MAPPO_TUNED
from dmarl_jax.baselines.ppo.tuned import TUNED as PPO_TUNED
from dmarl_jax.engine import execute

#: Each learner's searched hyperparameters, by config.
TUNED = {"ppo": PPO_TUNED, "ippo": IPPO_TUNED, "mappo": MAPPO_TUNED}
TITLES = {"ppo": "PPO", "ippo": "IPPO", "mappo": "MAPPO"}

#: arm key: (arm, tabular configs, the deep learners' config whose env they share).
ROWS = {
    "planar": ("planar 3-link", ("paper_planar", "best_planar"), "paper_planar"),
    "scara": ("SCARA", ("paper_scara", "best_scara"), "paper_scara"),
    "puma560": ("PUMA 560", ("puma560_tuned",), "puma560_tuned"),
    "puma560_pose": ("PUMA 560, pose goals", ("puma560_pose_tuned", "best_puma560_pose"), "puma560_pose_tuned"),
}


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


def alone(learner: str, name: str, steps: int | None = None) -> tuple[float, float]:
    """One seed of a deep learner with its searched hyperparameters
    (``steps`` env steps, default its budget), compiled and run alone:
    (env steps per second, compile seconds)."""
    cfg = ppo.PPOConfig().replace(**TUNED[learner].get(name, {}))
    if steps is not None:
        cfg = cfg.replace(total_steps=steps)
    train = jax.jit(trainer(learner, name)(cfg))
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
    ap.add_argument("--learners", default="tabular,ppo,ippo,mappo", help="the rows to print, comma-separated")
    ap.add_argument("--arms", nargs="+", choices=list(ROWS), default=list(ROWS))
    ap.add_argument("--alone-steps", type=int, default=None, help="time one deep learner's seed on this many steps")
    args = ap.parse_args(argv)
    learners = args.learners.split(",")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores; convergence = sustained_success")
    print(
        "| arm | learner | runs | converged | env steps to convergence: median | mean [95% CI] "
        "| wall-clock to convergence, one run alone (run / with compile) | final success [95% CI] |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for arm, names, ppo_name in (ROWS[a] for a in args.arms):
        for name in names if "tabular" in learners else ():
            s, sps, compile_s = tabular(name, args.restarts)
            print(_row(arm, f"per-joint tabular ({name})", s, sps, compile_s), flush=True)
        for learner in [x for x in TITLES if x in learners]:
            title, path = TITLES[learner], Path(args.ppo_dir) / f"{learner}_{ppo_name}.json"
            if path.is_file():
                rec = json.loads(path.read_text())
                sps, compile_s = alone(learner, ppo_name, args.alone_steps)
                print(
                    _row(arm, f"{title} ({rec['total_steps']:,} steps)", rec["confirmed"], sps, compile_s), flush=True
                )
            elif learner == "ppo":
                print(f"| {arm} | PPO | not run: {path.name} missing | | | | | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
