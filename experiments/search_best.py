"""Search for a protocol that solves the paper's task in half its episodes.

``python experiments/search_best.py --robot planar|scara [--samples 96] [--restarts 50] [--top 12]
[--recheck 400] [--confirm 1000] [--seed 101] [--confirm-seed 202] [--out DIR]``

The task stays the paper protocol's (``configs/paper_<robot>.toml``): the
same robot, goal region and distribution, tolerance, step limit, start pose,
action increments and 100 episodes; for the SCARA the authors' reward kind,
whose elbow condition is part of what counts as reaching the goal. Free:
the learner, the tie-break, alpha, gamma, epsilon and their decays, Q's
initial value, the reward's beta and n and potential-based shaping, joint
bins, the dead zone of the goal index, and the step size up to 0.05 rad per
step per joint.

Three stages, all through the sweep engine:

1. every static group (learner x tie-break x shaping x joint bins) is one
   random sweep over the float keys (one compiled program each),
   ``--samples`` settings x ``--restarts`` restarts, seed ``--seed``;
2. the ``--top`` settings by censored mean (never-converged runs count as
   100 episodes) run again with ``--recheck`` restarts, same seed;
3. the best of those runs ``--confirm`` restarts on ``--confirm-seed``, a
   seed the search never used.

A second, focused search: ``--around FILE`` (a ``best.toml`` of a first
search) narrows every float range to ``[v / (1 + s), v * (1 + s)]`` around
the file's value ``v`` (``--spread s``, clipped to the full range), and
``--learners``, ``--tie-breaks``, ``--shaping`` and ``--joint-bins`` choose
the static groups, e.g. the multi-agent learners (hysteretic, lenient) with
their own rates searched in full.

It prints each stage's leaders and, last, the confirmed statistics against
the target (mean episodes to convergence at most half the paper's, at least
95% of runs converged), and writes ``search.json`` (every setting of every
stage with its statistics) and ``best.toml`` (the confirmed protocol) to
``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

from dmarl_jax import config as C
from dmarl_jax.engine import execute
from dmarl_jax.report import tables
from dmarl_jax.report.tables import PAPER

#: The paper's mean episodes to convergence, halved: the target.
TARGET = {"planar": PAPER["planar_3link"]["mean"] / 2, "scara": PAPER["scara"]["mean"] / 2}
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


def base_config(robot: str, restarts: int, seed: int, name: str) -> dict:
    cfg = C.load(f"paper_{robot}")
    return C.with_overrides(cfg, {"experiment.restarts": restarts, "experiment.seed": seed, "experiment.name": name})


def stats_of(res) -> list[dict]:
    return [dict(ov, **s) for ov, s in zip(res.overrides, tables.summaries(res))]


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
    ap.add_argument("--robot", choices=["planar", "scara"], required=True)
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
    ap.add_argument("--joint-bins", nargs="+", type=int, default=STATIC["observation.joint_bins"])
    ap.add_argument(
        "--around", default=None, metavar="FILE", help="narrow the float ranges around this config's values"
    )
    ap.add_argument("--spread", type=float, default=0.5)
    args = ap.parse_args(argv)
    out = Path(args.out or f"runs/search-{args.robot}")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    static = {
        "agent.learner": args.learners,
        "agent.tie_break": args.tie_breaks,
        "reward.shaping": args.shaping,
        "observation.joint_bins": args.joint_bins,
    }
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
    for g, combo in enumerate(itertools.product(*static.values())):
        fixed = dict(zip(static_keys, combo))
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
    stage1.sort(key=lambda r: r["mean_censored"])
    print(f"stage 1: {len(stage1)} settings x {args.restarts} restarts, seed {args.seed}; best:")
    show(stage1, keys)
    record["stage1"] = stage1

    # 2. The leaders again, with more restarts.
    def filled(r):  # a learner's own keys at the base value where its group has none
        return {k: r[k] if k in r else base[k.split(".")[0]][k.split(".")[1]] for k in keys}

    lead = [filled(r) for r in stage1[: args.top]]
    stage2 = run_settings(base_config(args.robot, args.recheck, args.seed, "recheck"), lead, "recheck")
    stage2.sort(key=lambda r: r["mean_censored"])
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
        f"[{final['ci_low']:.1f}, {final['ci_high']:.1f}], converged {final['converged']:.1%}, final success "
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
