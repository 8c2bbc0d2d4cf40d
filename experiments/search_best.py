"""Search for a protocol that solves the paper's task in half its episodes.

``python experiments/search_best.py --robot planar|scara|puma560_pose [--samples 96] [--restarts 50] [--top 12]
[--recheck 400] [--confirm 1000] [--seed 101] [--confirm-seed 202] [--out DIR] [--devices N]``

The task stays the paper protocol's (``configs/paper_<robot>.toml``): the
same robot, goal region and distribution, tolerance, step limit, start pose,
action increments and 100 episodes; for the SCARA the authors' reward kind,
whose elbow condition is part of what counts as reaching the goal. Free:
the learner, the tie-break, alpha, gamma, epsilon and their decays, Q's
initial value, the reward's beta and n and potential-based shaping, joint
bins, the dead zone of the goal index, and the step size up to 0.05 rad per
step per joint. ``--robot puma560_pose`` searches the pose task of
``configs/puma560_pose_tuned.toml`` (its robot, tool, goals, both
tolerances, step limit and 100 episodes stay) with the same free keys, the
dead zone up to the position tolerance (0.02 m), and rho
(``env.angle_scale``: the combined distance's weight on the angle, and the
rotation's dead zone dead_zone / rho); its target is at least 95% of runs
converged within the 100 episodes.

Three stages, all through the sweep engine:

1. every static group (learner x tie-break x shaping x joint bins, x
   angle mode with ``--angles``) is one random sweep over the float keys
   (one compiled program each), ``--samples`` settings x ``--restarts``
   restarts, seed ``--seed``;
2. the ``--top`` settings by censored mean (never-converged runs count as
   100 episodes; ``--rank converged``: by converged fraction, ties by
   censored mean) run again with ``--recheck`` restarts, same seed;
3. the best of those runs ``--confirm`` restarts on ``--confirm-seed``, a
   seed the search never used.

A second, focused search: ``--around FILE`` (a ``best.toml`` of a first
search) narrows every float range to ``[v / (1 + s), v * (1 + s)]`` around
the file's value ``v`` (``--spread s``, clipped to the full range), and
``--learners``, ``--tie-breaks``, ``--shaping`` and ``--joint-bins`` choose
the static groups, e.g. the multi-agent learners (hysteretic, lenient) with
their own rates searched in full. ``--center`` adds the file's own float
values to every static group's draws in stage 1 (marked ``center`` in
``search.json``).

``--joint-bins`` takes one count for every agent (``0``, ``2``) or one
count per joint, comma-separated (``3,3,0,0``: the shoulder and the elbow
agents also see 3 bins of their own joint's angle); ``--angles relative
absolute`` makes the binned feature's mode (``observation.angle``) a static
choice too. A group whose bins read no joint after the first (all 0 or 1
there) is run with the first angle mode only: the modes bin the same
values there. Each bins choice and each angle mode compiles its own
program (the table sizes follow the largest count).

It prints each stage's leaders and, last, the confirmed statistics against
the target (mean episodes to convergence at most half the paper's, at least
95% of runs converged; the converged fraction with its bootstrap 95% CI),
and writes ``search.json`` (every setting of every stage with its
statistics) and ``best.toml`` (the confirmed protocol) to
``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

from dmarl_jax import config as C
from dmarl_jax.engine import execute, sharding
from dmarl_jax.report import metrics, tables
from dmarl_jax.report.tables import PAPER

#: The task of each ``--robot``: the config whose task is kept.
TASKS = {"planar": "paper_planar", "scara": "paper_scara", "puma560_pose": "puma560_pose_tuned"}
#: The paper's mean episodes to convergence, halved: the target (the pose
#: task's: convergence within its 100 episodes).
TARGET = {"planar": PAPER["planar_3link"]["mean"] / 2, "scara": PAPER["scara"]["mean"] / 2, "puma560_pose": 100.0}
MIN_CONVERGED = 0.95
MAX_RAD_PER_STEP = 0.05

#: Static choices: one compiled program per combination.
STATIC = {
    "agent.learner": ["sarsa", "q_learning", "expected_sarsa"],
    "agent.tie_break": ["random", "first"],
    "reward.shaping": [False, True],
    "observation.joint_bins": [0, 2],
}
#: Float keys and their ranges (the step's upper end keeps the largest
#: increment, 2 units, within MAX_RAD_PER_STEP).
FLOATS = {
    "agent.alpha": [0.05, 1.0],
    "agent.gamma": [0.0, 0.99],
    "agent.epsilon": [0.0, 0.05],
    "agent.epsilon_decay": [0.9, 1.0],
    "agent.alpha_decay": [0.95, 1.0],
    "agent.q_init": [-2.0, 2.0],
    "reward.shaping_beta": [0.1, 5.0],
    "reward.shaping_n": [0.5, 2.0],
    "observation.dead_zone": [0.0, 1.0],
    "actions.step": [0.008, MAX_RAD_PER_STEP / 2],
}
REWARD_FLOATS = {
    "planar": {"reward.beta": [0.05, 5.0], "reward.n": [0.5, 3.0]},
    # The authors' kind: the step punishment's scale and exponent; the goal
    # reward and the elbow penalty as the authors'.
    "scara": {"reward.step_beta": [1e-5, 1e-2], "reward.step_n": [1.0, 5.0]},
    # The continuous kind of the combined distance (m), its weight on the
    # angle, and a dead zone within the 0.02 m tolerance.
    "puma560_pose": {
        "reward.beta": [0.05, 5.0],
        "reward.n": [0.5, 3.0],
        "env.angle_scale": [0.02, 0.5],
        "observation.dead_zone": [0.0, 0.02],
    },
}
#: The float keys of the learners that have their own (``--learners``).
LEARNER_FLOATS = {
    "hysteretic": {"agent.alpha_neg": [0.005, 0.2]},
    "hysteretic_q": {"agent.alpha_neg": [0.005, 0.2]},
    "lenient": {"agent.lenient_k": [0.5, 5.0], "agent.lenient_decay": [0.9, 0.999]},
}


def narrowed(floats: dict, around: dict, spread: float) -> dict:
    """Every range narrowed to [v / (1 + spread), v * (1 + spread)] around
    ``around``'s value v, within the full range (an interval around 0 for
    a value of 0 or below: [v - spread, v + spread])."""
    out = {}
    for key, (lo, hi) in floats.items():
        section, name = key.split(".")
        v = float(around[section][name])
        a, b = (v / (1 + spread), v * (1 + spread)) if v > 0 else (v - spread, v + spread)
        out[key] = [max(lo, a), min(hi, b)]
    return out


def joint_bins_arg(text: str) -> int | list[int]:
    """One ``--joint-bins`` value: ``2`` (every agent) or ``3,3,0,0`` (one
    count per joint)."""
    if "," in text:
        return [int(v) for v in text.split(",")]
    return int(text)


def angle_matters(bins: int | list[int]) -> bool:
    """Whether the angle mode changes what ``bins`` bins: the relative and
    the absolute feature are equal on the first joint, and with no bins
    (0 or 1) nothing is binned."""
    if isinstance(bins, list):
        return any(b > 1 for b in bins[1:])
    return bins > 1


def static_groups(static: dict) -> list[dict]:
    """Every combination of the static choices, with the groups that only
    differ in an angle mode that bins the same values left out (the first
    mode kept)."""
    keys = list(static)
    groups = []
    for combo in itertools.product(*static.values()):
        fixed = dict(zip(keys, combo))
        if "observation.angle" in fixed and not angle_matters(fixed["observation.joint_bins"]):
            if fixed["observation.angle"] != static["observation.angle"][0]:
                continue
        groups.append(fixed)
    return groups


def rank_key(rank: str):
    """The sort key of a stage's rows: censored mean, or converged fraction
    first (highest first) with the censored mean breaking ties."""
    if rank == "converged":
        return lambda r: (-r["converged"], r["mean_censored"])
    return lambda r: r["mean_censored"]


def base_config(robot: str, restarts: int, seed: int, name: str) -> dict:
    cfg = C.load(TASKS[robot])
    return C.with_overrides(cfg, {"experiment.restarts": restarts, "experiment.seed": seed, "experiment.name": name})


def converged_ci(res, i: int) -> tuple[float, float]:
    """Bootstrap 95% CI of setting i's converged fraction: the library's
    percentile bootstrap of the mean, over the runs' converged (1) or not (0)."""
    return metrics.converged_ci(res.arrays["success"][i], res.arrays["steps"][i], res.cfg["metrics"]["definition"])


def stats_of(res) -> list[dict]:
    """Every setting's overrides with its statistics and the CI of its
    converged fraction (``conv_ci_low``, ``conv_ci_high``)."""
    rows = []
    for i, (ov, s) in enumerate(zip(res.overrides, tables.summaries(res))):
        lo, hi = converged_ci(res, i)
        rows.append(dict(ov, **s, conv_ci_low=lo, conv_ci_high=hi))
    return rows


def run_settings(base: dict, settings: list[dict], name: str) -> list[dict]:
    """Every setting (a dict of overrides) as one sweep of explicit settings."""
    cfg = C.validate(
        {
            **{k: v for k, v in base.items() if k != "sweep"},
            "experiment": {**base["experiment"], "name": name},
            "sweep": {"settings": settings, "trace": False},
        },
        name,
    )
    return stats_of(execute.run_experiment(cfg, trace_episodes=()))


def show(rows: list[dict], keys: list[str], n: int = 8, file=sys.stdout):
    for r in rows[:n]:
        vals = " ".join(f"{k.split('.')[1]}={tables.value_text(r.get(k, '-'))}" for k in keys)
        print(
            f"  cens. {r['mean_censored']:5.1f}  mean {tables.fmt(r['mean']):>5}  conv. {r['converged']:.2f}  "
            f"final {r['final_success_rate']:.2f}  {vals}",
            file=file,
            flush=True,
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=list(TASKS), required=True)
    ap.add_argument("--samples", type=int, default=96, help="random settings per static group")
    ap.add_argument("--restarts", type=int, default=50)
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--recheck", type=int, default=400)
    ap.add_argument("--confirm", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--confirm-seed", type=int, default=202)
    ap.add_argument("--out", default=None)
    ap.add_argument("--learners", nargs="+", default=STATIC["agent.learner"])
    ap.add_argument("--tie-breaks", nargs="+", default=STATIC["agent.tie_break"])
    ap.add_argument(
        "--shaping", nargs="+", type=lambda v: v == "true", default=STATIC["reward.shaping"], metavar="true|false"
    )
    ap.add_argument(
        "--joint-bins",
        nargs="+",
        type=joint_bins_arg,
        default=STATIC["observation.joint_bins"],
        metavar="N|N,N,...",
        help="bin counts: one for every agent, or one per joint comma-separated",
    )
    ap.add_argument(
        "--angles",
        nargs="+",
        default=None,
        choices=["relative", "absolute"],
        help="search the binned feature's angle mode too (default: the paper config's)",
    )
    ap.add_argument(
        "--rank",
        choices=["censored", "converged"],
        default="censored",
        help="order of stages 1 and 2: censored mean, or converged fraction first",
    )
    ap.add_argument("--devices", type=int, default=None, help="virtual CPU devices (default: one per core, at most 8)")
    ap.add_argument(
        "--around", default=None, metavar="FILE", help="narrow the float ranges around this config's values"
    )
    ap.add_argument("--spread", type=float, default=0.5)
    ap.add_argument(
        "--center",
        action="store_true",
        help="stage 1 also runs the --around file's own values in every static group",
    )
    args = ap.parse_args(argv)
    if args.center and not args.around:
        ap.error("--center needs --around")
    sharding.configure_cpu_devices(args.devices or min(os.cpu_count() or 1, 8))
    out = Path(args.out or f"runs/search-{args.robot}")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    static = {
        "agent.learner": args.learners,
        "agent.tie_break": args.tie_breaks,
        "reward.shaping": args.shaping,
        "observation.joint_bins": args.joint_bins,
    }
    if args.angles:
        static["observation.angle"] = args.angles
    floats = {**FLOATS, **REWARD_FLOATS[args.robot]}
    if args.around:
        floats = narrowed(floats, C.load(args.around), args.spread)
    static_keys = list(static)
    extra = {k: r for ln in args.learners for k, r in LEARNER_FLOATS.get(ln, {}).items()}
    keys = static_keys + list(floats) + list(extra)
    record = {"robot": args.robot, "args": vars(args), "floats": {**floats, **extra}, "static": static}

    # 1. Random search, one compiled program per static group.
    base = base_config(args.robot, args.restarts, args.seed, "search")
    stage1 = []
    for g, fixed in enumerate(static_groups(static)):
        cfg = C.with_overrides(base, fixed)
        group_floats = {**floats, **LEARNER_FLOATS.get(fixed["agent.learner"], {})}
        cfg = C.validate(
            {
                **cfg,
                "experiment": {**cfg["experiment"], "name": f"search-{g}"},
                "sweep": {"random": group_floats, "samples": args.samples, "sample_seed": g, "trace": False},
            },
            f"group {g}",
        )
        res = execute.run_experiment(cfg, trace_episodes=())
        stage1 += [dict(fixed, **r) for r in stats_of(res)]
        print(f"[group {g}: {fixed}] {len(stage1)} settings, {time.perf_counter() - t0:.0f} s", flush=True)
    if args.center:
        # The --around file's own values in every static group (one sweep
        # of explicit settings), ranked with the random draws.
        around = C.load(args.around)
        point = {k: around[k.split(".")[0]][k.split(".")[1]] for k in floats}
        centers = [dict(fixed, **point) for fixed in static_groups(static)]
        stage1 += [dict(r, center=True) for r in run_settings(base, centers, "search-center")]
        print(f"[centers] {len(stage1)} settings, {time.perf_counter() - t0:.0f} s", flush=True)
    stage1.sort(key=rank_key(args.rank))
    print(f"stage 1: {len(stage1)} settings x {args.restarts} restarts, seed {args.seed}; best:")
    show(stage1, keys)
    record["stage1"] = stage1

    # 2. The leaders again, with more restarts.
    def filled(r):  # a learner's own keys at the base value where its group has none
        return {k: r[k] if k in r else base[k.split(".")[0]][k.split(".")[1]] for k in keys}

    lead = [filled(r) for r in stage1[: args.top]]
    stage2 = run_settings(base_config(args.robot, args.recheck, args.seed, "recheck"), lead, "recheck")
    stage2.sort(key=rank_key(args.rank))
    print(f"stage 2: {len(lead)} settings x {args.recheck} restarts, seed {args.seed}:")
    show(stage2, keys, n=args.top)
    record["stage2"] = stage2

    # 3. The best on a seed the search never used.
    best = filled(stage2[0])
    final = run_settings(base_config(args.robot, args.confirm, args.confirm_seed, "confirm"), [best], "confirm")[0]
    record["confirm"] = final
    ok = final["mean"] <= TARGET[args.robot] and final["converged"] >= MIN_CONVERGED
    print(
        f"confirmed on {args.confirm} restarts, seed {args.confirm_seed}: mean {final['mean']:.1f} "
        f"[{final['ci_low']:.1f}, {final['ci_high']:.1f}], converged {final['converged']:.1%} "
        f"[{final['conv_ci_low']:.1%}, {final['conv_ci_high']:.1%}], final success "
        f"{final['final_success_rate']:.1%}; target mean <= {TARGET[args.robot]:g} with >= "
        f"{MIN_CONVERGED:.0%} converged: {'met' if ok else 'NOT met'}"
    )
    (out / "search.json").write_text(json.dumps(record, indent=1, default=str))
    cfg = C.with_overrides(base_config(args.robot, args.confirm, args.confirm_seed, f"best_{args.robot}"), best)
    (out / "best.toml").write_text(C.dumps(cfg))
    print(f"wrote {out / 'search.json'} and {out / 'best.toml'} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
