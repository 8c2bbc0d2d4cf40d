"""Pose goals on the PUMA 560 with a tool point (configs/puma560_pose.toml):
what the per-joint agents learn, and what the wrist agents contribute.

``python experiments/puma560_pose.py [--protocol puma560_pose_tuned.toml] [--restarts 1000] [--central-restarts 20]
[--seed 0] [--rows I ...] [--out experiments/results/puma560_pose.json] [--figure docs/figures/puma560_pose_trace.png]``

Runs the paper's learner (puma560_pose.toml) and a protocol (``--protocol``,
default the tuned one, puma560_pose_tuned.toml) with one of its choices
changed at a time; the protocol with the wrist frozen (the same DH table as a ``dh`` robot
whose joints 4 to 6 have lower = upper = 0: their agents still choose
increments, the joints are clipped back to 0 and never move); and the
centralized table (goal index only, on fewer restarts: one step selects
among 5^6 joint actions). Prints, per row, the fraction of runs that
converged (sustained_success) with its bootstrap 95% CI over the runs,
episodes to convergence (mean and bootstrap 95% CI over the converged
runs), the success rate over the last 10 episodes, the table entries and
run-steps/s; writes them as JSON to ``--out``, and draws the
protocol's learned reaches (the last four episodes of its best run) with
each goal frame and the tool's final frame to ``--figure``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

from dmarl_jax import config as C, train
from dmarl_jax.core import goals, robots
from dmarl_jax.core.kinematics import forward_kinematics
from dmarl_jax.engine import execute
from dmarl_jax.report import arms, metrics, tables
from dmarl_jax.train.run import episode_goals

ROOT = Path(__file__).resolve().parents[1]
#: The PUMA 560's table as a ``dh`` robot with joints 4 to 6 locked at 0
#: (clipped to lower = upper = 0; the tool of the config stays).
_LIM = np.radians(np.asarray(robots.PUMA560_LIMITS_DEG))
WRIST_FROZEN = {
    "robot.name": "dh",
    "robot.joint_types": "RRRRRR",
    "robot.a": list(robots.PUMA560_DH["a"]),
    "robot.alpha": list(robots.PUMA560_DH["alpha"]),
    "robot.d": list(robots.PUMA560_DH["d"]),
    "robot.theta": [0.0] * 6,
    "robot.lower": [float(x) for x in _LIM[:3, 0]] + [0.0, 0.0, 0.0],
    "robot.upper": [float(x) for x in _LIM[:3, 1]] + [0.0, 0.0, 0.0],
    "robot.home": [0.0] * 6,
    "robot.joints": "clipped",
}
TUNED = "puma560_pose_tuned.toml"


def rows(protocol: str) -> list[tuple[str, str, dict]]:
    """(label, config file, overrides) of every row, around ``protocol``."""
    p = Path(protocol).stem
    return [
        ("per joint, paper's learner (puma560_pose.toml)", "puma560_pose.toml", {}),
        (f"per joint, {p} ({Path(protocol).name})", protocol, {}),
        (f"per joint, {p}, wrist agents frozen (joints 4-6 never move)", protocol, WRIST_FROZEN),
        (f"per joint, {p}, 3 bins on shoulder and elbow", protocol, {"observation.joint_bins": [0, 3, 3, 0, 0, 0]}),
        (f"per joint, {p}, gamma 0.38 (puma560_tuned's)", protocol, {"agent.gamma": 0.38}),
        (f"per joint, {p}, without shaping", protocol, {"reward.shaping": False}),
        (f"per joint, {p}, 400 steps per episode", protocol, {"env.max_steps": 400}),
        (f"centralized, {p}, goal index only", protocol, {"agent.architecture": "centralized"}),
    ]


def row_stats(res, cfg, seed: int) -> dict:
    """The row's numbers: converged fraction with its bootstrap CI over the
    runs, episodes to convergence with its CI over the converged runs, final
    success, table entries, run-steps/s."""
    s = tables.summaries(res)[0]
    lo, hi = metrics.converged_ci(
        res.arrays["success"][0], res.arrays["steps"][0], cfg["metrics"]["definition"], seed=seed
    )
    return {
        "runs": int(s["runs"]),
        "converged": s["converged"],
        "converged_ci": [lo, hi],
        "episodes_mean": s["mean"],
        "episodes_ci": [s["ci_low"], s["ci_high"]],
        "final_success": s["final_success_rate"],
        "success": s["success_rate"],
        "table_entries": int(C.table_entries(cfg)),
        "run_steps_per_s": float(res.run_steps / max(res.run_s, 1e-9)),
    }


def _pct(x) -> str:
    return "-" if x != x else f"{100 * x:.0f}%"


def line(label: str, st: dict) -> str:
    agents, what = label.split(", ", 1)
    lo, hi = st["converged_ci"]
    ep = st["episodes_ci"]
    return (
        f"| {agents} | {what} | {_pct(st['converged'])} [{_pct(lo)}, {_pct(hi)}] (of {st['runs']:,}) "
        f"| {tables.fmt(st['episodes_mean'])} [{tables.fmt(ep[0])}, {tables.fmt(ep[1])}] "
        f"| {_pct(st['final_success'])} | {st['table_entries']:,} | {st['run_steps_per_s']:.2g} |"
    )


def figure(path: Path, restarts: int, seed: int, protocol: str = TUNED) -> dict:
    """The protocol's best run of ``restarts`` (:func:`metrics.best_run
    <dmarl_jax.report.metrics.best_run>` among the runs whose last four
    episodes succeeded): those episodes drawn with the arm, each goal's frame
    and the tool's final frame."""
    cfg = C.with_overrides(C.load(protocol), {"experiment.restarts": restarts})
    K = cfg["experiment"]["episodes"]
    last = tuple(range(K - 4, K))
    spec = C.train_spec(cfg, trace_episodes=last)
    params = C.params(cfg)
    keys = jax.random.split(jax.random.key(seed), restarts)
    batch = jax.tree.map(lambda x: np.broadcast_to(x, (restarts,) + np.shape(x)), params)
    out = jax.tree.map(np.asarray, jax.jit(train.make_train_batch(spec))(keys, batch))
    # The run that converged first among those whose four drawn episodes all
    # reached their goals (any run where none did).
    full = np.flatnonzero(out.success[:, list(last)].all(axis=1))
    runs = full if full.size else np.arange(restarts)
    best = int(runs[metrics.best_run(out.success[runs], out.steps[runs], cfg["metrics"]["definition"])])
    goal_all = np.asarray(episode_goals(spec, keys[best], params))[list(last)]
    robot = params.env.robot
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    arms.arm_trace(
        ax,
        robot,
        out.trace_q[best],
        out.trace_goal[best],
        success=out.success[best, list(last)],
        title=f"PUMA 560 pose goals: run {best} of {restarts} runs of {Path(protocol).stem}, episodes {K - 3}-{K}",
        legend="upper left",
        view=(25.0, -60.0),
    )
    for i, g in enumerate(goal_all):
        R, p = goals.goal_rotation(g), goals.goal_position(g)
        joints = arms.valid_rows(out.trace_q[best, i])
        T = np.asarray(forward_kinematics(robot, joints[-1]))
        for frame, pos, style, size in ((np.asarray(R), np.asarray(p), "-", 0.15), (T[:3, :3], T[:3, 3], ":", 0.1)):
            for axis, color in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
                d = frame[:, axis] * size
                ax.plot(*[[pos[k], pos[k] + d[k]] for k in range(3)], style, color=color, lw=1.6)
    fig.text(0.01, 0.01, "goal frames solid, the tool's final frames dotted (x red, y green, z blue)", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {
        "best_run": int(best),
        "episodes": [int(e) for e in last],
        "success": out.success[best, list(last)].tolist(),
    }


def _plain(x):
    """``x`` with NaN as None (JSON's null) and NumPy numbers as Python's."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return None if np.isnan(x) else float(x)
    return x


def write(out: str, record: dict) -> None:
    """The record as JSON at ``out`` (nothing where ``out`` is empty)."""
    if out:
        Path(out).write_text(json.dumps(_plain(record), indent=1) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default=TUNED, help="the protocol the rows change (a config file or name)")
    ap.add_argument("--restarts", type=int, default=1000)
    ap.add_argument("--central-restarts", type=int, default=20, help="restarts of the centralized row")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rows", nargs="+", type=int, default=None, help="row indices to run (default: all)")
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "puma560_pose.json"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "puma560_pose_trace.png"))
    ap.add_argument("--figure-restarts", type=int, default=64, help="runs the figure's best run is drawn from")
    args = ap.parse_args(argv)
    run = {"experiment.restarts": args.restarts, "experiment.seed": args.seed}
    print(f"# PUMA 560 pose goals, {args.restarts} restarts x 100 episodes per row, seed {args.seed}")
    print(
        "| agents | protocol | converged [95% CI] | episodes to conv. mean [95% CI] | final success "
        "| table entries | run-steps/s |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    record: dict = {
        "protocol": args.protocol,
        "restarts": args.restarts,
        "seed": args.seed,
        "definition": "sustained_success",
        "rows": [],
    }
    for i, (label, file, over) in enumerate(rows(args.protocol)):
        if args.rows is not None and i not in args.rows:
            continue
        if over.get("agent.architecture") == "centralized":
            over = {**over, "experiment.restarts": args.central_restarts}
        try:
            cfg = C.with_overrides(C.with_overrides(C.load(file), run), over)
        except C.ConfigError as err:
            print(f"| {label.split(', ', 1)[0]} | {label.split(', ', 1)[1]} | refused: {err} | | | | |", flush=True)
            record["rows"].append({"label": label, "config": file, "overrides": over, "refused": str(err)})
            continue
        t0 = time.perf_counter()
        res = execute.run_experiment(cfg, trace_episodes=())
        st = row_stats(res, cfg, args.seed)
        wall = time.perf_counter() - t0
        print(line(label, st), flush=True)
        print(f"#   ({wall:.0f} s)", flush=True)
        record["rows"].append({"label": label, "config": file, "overrides": over, **st, "wall_s": wall})
        write(args.out, record)
    if args.figure:
        t0 = time.perf_counter()
        record["figure"] = {
            "path": Path(args.figure).name,
            **figure(Path(args.figure), args.figure_restarts, args.seed, args.protocol),
        }
        print(f"# figure {args.figure} ({time.perf_counter() - t0:.0f} s)", flush=True)
    write(args.out, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
